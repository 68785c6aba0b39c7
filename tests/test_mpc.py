"""The MPC posture controller: prediction matrices, the QP, and its solution (eqs. 19–28)."""

from __future__ import annotations

import numpy as np
import pytest

from trailersim.control.mpc import (
    LTVMPC,
    MPCSettings,
    desired_velocities,
    error_model,
    solve_qp,
)
from trailersim.errors import SettingsError


def _random_case(rng, vehicle="active", big=False):
    n = 4 if vehicle == "active" else 3
    m = n - 1
    scale = 1.0 if big else 0.2
    qe = rng.uniform(-1, 1, n) * np.array([scale, scale, 0.5, 0.3][:n])
    ubar_prev = rng.uniform(-0.5, 0.5, m)
    vr = rng.uniform(0.05, 0.3)
    w1r = rng.uniform(-0.5, 0.5)
    return qe, ubar_prev, vr, w1r


def test_prediction_matches_simulation_of_the_augmented_model():
    """Y = Ψ ξ + Θ ΔU (eq. 24) equals stepping ξ(k+1) = Ā ξ + B̄ Δū (eq. 22) by hand."""
    rng = np.random.default_rng(1)
    for vehicle in ("active", "passive"):
        mpc = LTVMPC(MPCSettings(), model=vehicle)
        n, m, Np, Nc, T = mpc.n, mpc.m, 15, 5, 0.1
        qe, ubar_prev, vr, w1r = _random_case(rng, vehicle)
        dU = rng.normal(size=(Nc, m))
        Psi, Theta = mpc.prediction_matrices(vr, w1r)
        Y = Psi @ np.concatenate([qe, ubar_prev]) + Theta @ dU.ravel()
        A, B = error_model(vr, w1r, n)
        x, ub = qe.copy(), ubar_prev.copy()
        for i in range(Np):
            if i < Nc:
                ub = ub + dU[i]
            x = (np.eye(n) + A * T) @ x + (B * T) @ ub
            np.testing.assert_allclose(Y[i * n : (i + 1) * n], x, rtol=1e-12, atol=1e-14)


def test_error_model_is_the_jacobian_of_the_nonlinear_error_dynamics():
    """A, B of eq. 19 are the Jacobian of eq. 18 at qe = 0, ū = 0 (finite differences)."""
    vr, w1r = 0.13, -0.21

    def f(qe, ub):  # eq. 18 with v cos eφ = ū1 + vr, w1 = ū2 + w1r, w2 = ū3 + w2r
        ex, ey, ephi, eth = qe
        v = (ub[0] + vr) / np.cos(ephi)
        return np.array([v * np.cos(ephi) - vr + w1r * ey, v * np.sin(ephi) - w1r * ex,
                         ub[1], ub[2]])

    A, B = error_model(vr, w1r, 4)
    h = 1e-6
    Jx = np.column_stack([(f(h * e, np.zeros(3)) - f(-h * e, np.zeros(3))) / (2 * h)
                          for e in np.eye(4)])
    Ju = np.column_stack([(f(np.zeros(4), h * e) - f(np.zeros(4), -h * e)) / (2 * h)
                          for e in np.eye(3)])
    np.testing.assert_allclose(Jx, A, atol=1e-8)
    np.testing.assert_allclose(Ju, B, atol=1e-8)


def test_unconstrained_move_is_the_least_squares_closed_form():
    """With no constraint active, ΔU* = −H⁻¹ g, the minimiser of ‖Ψξ + ΘΔU‖²_Q + ‖ΔU‖²_R."""
    rng = np.random.default_rng(2)
    wide = MPCSettings(ubar_min=-1e6, ubar_max=1e6, dubar_min=-1e6, dubar_max=1e6)
    for vehicle in ("active", "passive"):
        mpc = LTVMPC(wide, model=vehicle)
        for _ in range(20):
            qe, ubar_prev, vr, w1r = _random_case(rng, vehicle)
            Psi, Theta = mpc.prediction_matrices(vr, w1r)
            xi = np.concatenate([qe, ubar_prev])
            # least squares: stack sqrt(Q) Θ over sqrt(R) I
            Aq = np.vstack([np.sqrt(100.0) * Theta, np.eye(Theta.shape[1])])
            bq = np.concatenate([-np.sqrt(100.0) * (Psi @ xi), np.zeros(Theta.shape[1])])
            dU_ls, *_ = np.linalg.lstsq(Aq, bq, rcond=None)
            step = mpc.step(qe, ubar_prev, vr, w1r)
            assert step.ok
            np.testing.assert_allclose(step.dubar, dU_ls[: mpc.m], rtol=1e-7, atol=1e-10)
            assert step.slack == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize("vehicle", ["active", "passive"])
def test_daqp_agrees_with_quadprog_on_random_constrained_instances(vehicle):
    """DAQP (the default) against the Goldfarb–Idnani solver quadprog, to 1e-6."""
    rng = np.random.default_rng(3)
    mpc = LTVMPC(MPCSettings(), model=vehicle)
    n_active_constraints = 0
    for _ in range(200):
        qe, ubar_prev, vr, w1r = _random_case(rng, vehicle, big=True)
        qp = mpc.build_qp(qe, ubar_prev, vr, w1r)
        a = solve_qp(*qp, solver="daqp")
        b = solve_qp(*qp, solver="quadprog")
        assert a.ok and b.ok
        np.testing.assert_allclose(a.x, b.x, atol=1e-6)
        lb, ub = qp[2], qp[3]
        n_active_constraints += int(np.sum(np.isclose(a.x[:-1], lb[:-1]) |
                                           np.isclose(a.x[:-1], ub[:-1])))
    assert n_active_constraints > 50  # the instances really exercise the constraints


def test_soft_constraints_use_the_slack_and_agree_across_solvers():
    rng = np.random.default_rng(4)
    s = MPCSettings(soft_ubar_bounds=True, hitch_angle_limit=0.3)
    mpc = LTVMPC(s, model="active")
    used = 0
    for _ in range(50):
        qe, ubar_prev, vr, w1r = _random_case(rng, "active", big=True)
        hitch_ref = np.full(15, 0.28)
        qp = mpc.build_qp(qe, ubar_prev, vr, w1r, hitch_ref)
        a = solve_qp(*qp, solver="daqp")
        b = solve_qp(*qp, solver="quadprog")
        assert a.ok and b.ok
        np.testing.assert_allclose(a.x, b.x, atol=1e-6)
        assert a.x[-1] >= -1e-12
        used += a.x[-1] > 1e-6
    assert used > 0


def test_hitch_limit_bounds_the_predicted_hitch_angle():
    """With a hard-ish limit (large ρ) the predicted φ − θ stays within the bound."""
    s = MPCSettings(hitch_angle_limit=0.2, rho=1e6)
    mpc = LTVMPC(s, model="active")
    qe = np.array([0.0, 0.0, 0.3, -0.1])  # hitch error 0.4 pulling the prediction outward
    hitch_ref = np.full(15, 0.1)
    step = mpc.step(qe, np.zeros(3), 0.12, 0.05, hitch_ref)
    Psi, Theta = mpc.prediction_matrices(0.12, 0.05)
    qp = mpc.build_qp(qe, np.zeros(3), 0.12, 0.05, hitch_ref)
    z = solve_qp(*qp).x
    Y = (Psi @ np.concatenate([qe, np.zeros(3)]) + Theta @ z[:-1]).reshape(15, 4)
    hitch = Y[:, 2] - Y[:, 3] + hitch_ref
    assert step.ok
    # the first predicted step cannot move far in one sample: everything later is bounded
    assert np.all(np.abs(hitch[3:]) <= 0.2 + z[-1] + 1e-6)


def test_constraints_hold_for_the_applied_moves():
    rng = np.random.default_rng(5)
    s = MPCSettings()
    mpc = LTVMPC(s, model="active")
    ubar = np.zeros(3)
    for _ in range(100):
        qe, _, vr, w1r = _random_case(rng, "active", big=True)
        step = mpc.step(qe * 3, ubar, vr, w1r)
        assert np.all(step.dubar >= np.array(s.dubar_min) - 1e-9)
        assert np.all(step.dubar <= np.array(s.dubar_max) + 1e-9)
        assert np.all(step.ubar >= np.array(s.ubar_min) - 1e-9)
        assert np.all(step.ubar <= np.array(s.ubar_max) + 1e-9)
        ubar = step.ubar


def test_fallback_shifted_plan_then_hold():
    mpc = LTVMPC(MPCSettings(), model="active")
    qe = np.array([0.3, -0.2, 0.1, 0.05])
    first = mpc.step(qe, np.zeros(3), 0.12, 0.05)
    plan = mpc._plan.copy()
    f1 = mpc.step(qe, first.ubar, 0.12, 0.05, force_failure=True)
    assert not f1.ok and f1.fallback == "shifted_plan"
    np.testing.assert_allclose(f1.dubar, np.clip(plan[1], -np.array([0.5, 1, 1]),
                                                 np.array([0.5, 1, 1])))
    fallbacks = [mpc.step(qe, first.ubar, 0.12, 0.05, force_failure=True).fallback
                 for _ in range(5)]
    assert fallbacks[-1] == "hold"


def test_desired_velocities_eq29_and_guard():
    uc = desired_velocities(np.array([0.1, 0.2, -0.1]), np.array([0.12, 0.3, 0.25]), 0.3)
    np.testing.assert_allclose(uc, [(0.1 + 0.12) / np.cos(0.3), 0.5, 0.15])
    guarded = desired_velocities(np.zeros(3), np.array([0.1, 0, 0]), np.pi / 2)
    assert np.isfinite(guarded).all() and abs(guarded[0]) <= 0.1 / 0.1 + 1e-12


@pytest.mark.parametrize(
    "change",
    [
        {"Np": 0}, {"Nc": 20}, {"T": -0.1}, {"T": float("nan")}, {"rho": 0},
        {"R": 0.0}, {"Q": (1, 2)}, {"ubar_min": (1.0, -1, -1)}, {"dubar_max": (-0.5, 1, 1)},
        {"hitch_angle_limit": 4.0}, {"solver": "osqq"}, {"Np": 2.5}, {"Np": 2000, "Nc": 100},
    ],
)
def test_bad_settings_are_refused_with_the_field_named(change):
    with pytest.raises(SettingsError) as err:
        MPCSettings(**change)
    assert next(iter(change)) in str(err.value)


def test_unknown_setting_is_refused():
    with pytest.raises(SettingsError, match="Npp"):
        MPCSettings().replace(Npp=3)
