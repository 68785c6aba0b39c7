"""The sliding-mode torque controller (eqs. 30–45) against its own closed-form claims."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from trailersim.control.smc import SlidingModeLaw, SMCSettings
from trailersim.errors import SettingsError
from trailersim.model import ActiveVehicle, PassiveVehicle, rk4_step
from trailersim.model.params import VehicleParams

P = VehicleParams.paper()


@pytest.mark.parametrize("cls", [ActiveVehicle, PassiveVehicle])
def test_torque_realises_the_commanded_acceleration(cls):
    """With the exact model and τ̂d = τd, M̄⁻¹(N̄τ − C̄u − τd) = u̇c + Φε + Σ tanh s + K s."""
    rng = np.random.default_rng(0)
    veh = cls(P)
    m = veh.n_u
    smc = SlidingModeLaw(veh, SMCSettings(known_disturbance=True))
    for _ in range(50):
        q = rng.uniform(-1, 1, 4)
        u, uc, ucdot = rng.uniform(-0.5, 0.5, (3, m))
        tau_d = rng.uniform(-0.2, 0.2, m)
        smc.integral = rng.uniform(-0.1, 0.1, m)
        integral = smc.integral.copy()
        tau, s = smc.torque(q, u, uc, ucdot, tau_d, 1e-3)
        eps = uc - u
        np.testing.assert_allclose(s, eps + 15.0 * integral)
        want = ucdot + 15.0 * eps + 10.0 * np.tanh(s) + 1.0 * s
        _, udot = veh.derivatives(q, u, tau, tau_d)
        np.testing.assert_allclose(udot, want, rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(smc.integral, integral + eps * 1e-3)


def test_sliding_surface_follows_the_reaching_law():
    """Closed loop with constant uc: s(t) solves ṡ = −σ tanh s − k s (eq. 38) per channel."""
    veh = ActiveVehicle(P)
    smc = SlidingModeLaw(veh, SMCSettings())
    q = np.array([0.0, 0.0, 0.3, 0.1])
    u = np.zeros(3)
    uc = np.array([0.2, 0.3, -0.2])
    h, n = 1e-3, 3000
    s_hist = []
    for _ in range(n):
        tau, s = smc.torque(q, u, uc, np.zeros(3), None, h)
        s_hist.append(s)
        q, u = rk4_step(veh, q, u, tau, np.zeros(3), h)
    s_hist = np.array(s_hist)
    t = np.arange(n) * h
    for i in range(3):
        sol = solve_ivp(lambda _t, x: -10.0 * np.tanh(x) - 1.0 * x, (0, t[-1]), [s_hist[0, i]],
                        t_eval=t, rtol=1e-10, atol=1e-12)
        # the torque is held over each 1 ms step: O(h) deviation from the continuous law
        np.testing.assert_allclose(s_hist[:, i], sol.y[0], atol=5e-3 * abs(s_hist[0, i]))
    # V = ½ sᵀ s decreases monotonically (Theorem 1)
    V = 0.5 * np.sum(s_hist**2, axis=1)
    assert np.all(np.diff(V) <= 1e-12)


def test_pi_surface_rejects_an_unknown_constant_disturbance():
    """τ̂d = 0 and a constant τd: s settles where σ tanh s + k s balances it, and the PI surface
    then forces ε̇ = −φ ε, so the velocity error still vanishes."""
    veh = ActiveVehicle(P)
    smc = SlidingModeLaw(veh, SMCSettings(known_disturbance=False))
    q = np.array([0.0, 0.0, 0.0, 0.0])
    uc = np.array([0.15, 0.1, 0.1])
    u = uc.copy()
    tau_d = np.array([0.3, 0.05, 0.05])
    h = 1e-3
    for _ in range(10000):
        tau, s = smc.torque(q, u, uc, np.zeros(3), tau_d, h)
        q, u = rk4_step(veh, q, u, tau, tau_d, h)
    assert np.max(np.abs(uc - u)) < 1e-4
    assert np.max(np.abs(s)) > 1e-3  # the surface is held away from zero by the disturbance


def test_known_disturbance_is_ignored_unless_enabled():
    veh = ActiveVehicle(P)
    args = (np.array([0, 0, 0.2, 0.1]), np.array([0.1, 0, 0]), np.array([0.12, 0.1, 0]),
            np.zeros(3))
    tau_d = np.array([0.2, 0.1, 0.05])
    t_unknown, _ = SlidingModeLaw(veh, SMCSettings()).torque(*args, tau_d, 1e-3)
    t_none, _ = SlidingModeLaw(veh, SMCSettings()).torque(*args, None, 1e-3)
    t_known, _ = SlidingModeLaw(veh, SMCSettings(known_disturbance=True)).torque(*args, tau_d, 1e-3)
    np.testing.assert_allclose(t_unknown, t_none)
    assert not np.allclose(t_known, t_unknown)


def test_uc_derivative_exact_matches_finite_difference_of_eq29():
    ubar0, vr0, vdot = 0.05, 0.12, 0.01
    ephi0, ephidot = 0.4, -0.3

    def vc(t):
        return (ubar0 + vr0 + vdot * t) / np.cos(ephi0 + ephidot * t)

    h = 1e-6
    fd = (vc(h) - vc(-h)) / (2 * h)
    got = SlidingModeLaw.uc_derivative("exact", ubar0, vr0, np.array([vdot, 0.2, 0.1]), ephi0,
                                      ephidot)
    assert got[0] == pytest.approx(fd, rel=1e-7)
    np.testing.assert_allclose(got[1:], [0.2, 0.1])
    ref = SlidingModeLaw.uc_derivative("reference", ubar0, vr0, np.array([vdot, 0.2, 0.1]),
                                      ephi0, ephidot)
    np.testing.assert_allclose(ref, [vdot, 0.2, 0.1])


@pytest.mark.parametrize(
    "change", [{"surface_gain": -1.0}, {"switching_gain": (1, 2)}, {"reaching_gain": np.nan},
               {"ucdot": "filtered"}, {"known_disturbance": "yes"}],
)
def test_bad_gains_are_refused(change):
    with pytest.raises(SettingsError) as err:
        SMCSettings(**change)
    assert next(iter(change)) in str(err.value)
