"""The nonlinear MPC (docs/nmpc.md): its NLP against the paper's QP where the linearisation is
near-exact, its bounds and hitch limit, the warm start, a closed loop, and the failure handling."""

from __future__ import annotations

import dataclasses
import sys

import numpy as np
import pytest

pytest.importorskip("casadi")

import trailersim as ts  # noqa: E402
from trailersim.control.mpc import LTVMPC, MPCSettings  # noqa: E402
from trailersim.control.nmpc import NMPCSettings, NonlinearMPC  # noqa: E402
from trailersim.control.nmpc_ocp import NMPCProblem, casadi_module  # noqa: E402
from trailersim.errors import SettingsError  # noqa: E402

ACTIVE = ts.Scenario.paper().make_vehicle()


def _refs(N, v=0.12, w1=0.0, w2=0.0, beta=0.0):
    """A constant reference preview (rows [vr, w1r, w2r, θr − φr] at the 2N + 1 half samples)."""
    return np.tile([v, w1, w2, beta], (2 * N + 1, 1))


def _hitch(res, refs):
    """Predicted hitch angle φ − θ = eφ − eθ − β at the knots 0 … N."""
    return res.e[:, 2] - res.e[:, 3] - refs[0::2, 3]


def test_nlp_agrees_with_the_papers_qp_where_the_linearisation_is_near_exact():
    """On a straight path (w1r = 0) with errors of 1e-4, the NLP with the paper's Euler step,
    weights and free moves at every stage equals the QP of eq. 27 with Nc = Np = 15 up to the
    second-order terms (v sin eφ − vr eφ, v cos eφ − v): 1e-3 relative to the plan, and the
    difference shrinks like the square of the error (the NLP solved to tol = 1e-10)."""
    N = 15
    nl = NMPCSettings(N=N, Q=100.0, q_trailer=0.0, R=1.0, integrator="euler",
                      hitch_angle_limit=None, tol=1e-10)
    prob = NMPCProblem(nl, ACTIVE)
    qp = LTVMPC(MPCSettings(Np=N, Nc=N), model="active")
    base = np.array([1.0, -1.0, 1.0, 0.5])
    diffs = []
    for scale in (1e-4, 5e-5):
        e0 = base * scale
        prob.reset()
        res = prob.solve(e0, np.zeros(3), _refs(N))
        assert res.ok, res.status
        qp.reset()
        step = qp.step(e0, np.zeros(3), vr=0.12, w1r=0.0)
        assert step.ok
        plan_qp = np.cumsum(qp._plan, axis=0)  # ū(t+k) = ū(t−1) + Σ Δū, ū(t−1) = 0
        size = np.max(np.abs(plan_qp))
        assert size > 0.1 * scale  # the plan is not trivially zero
        diff = np.max(np.abs(res.ubar - plan_qp))
        assert diff <= 1e-3 * size, (diff, size)
        diffs.append(diff / size)
    assert diffs[1] < 0.7 * diffs[0]  # relative gap ~ error: halves with the error


def test_input_and_rate_bounds_hold_when_active():
    """A large error drives ū and its moves to their bounds; the solution stays within them
    (and within the absolute velocity limits when they are set)."""
    s = NMPCSettings(u_min=(-0.3, -1.0, -1.0), u_max=(0.3, 1.0, 1.0), hitch_angle_limit=None)
    prob = NMPCProblem(s, ACTIVE)
    refs = _refs(s.N, v=0.12, w1=0.2, w2=0.2)
    ur = refs[0::2][: s.N, :3]
    lo, hi = np.array(s.u_min) - ur, np.array(s.u_max) - ur
    res = prob.solve([-0.8, 0.6, 1.0, -0.8], np.zeros(3), refs, u_bounds=(lo, hi))
    assert res.ok, res.status
    tol = 1e-6
    ub = res.ubar
    moves = np.diff(np.vstack([np.zeros(3), ub]), axis=0)
    assert np.all(ub >= np.array(s.ubar_min) - tol) and np.all(ub <= np.array(s.ubar_max) + tol)
    assert np.all(moves >= np.array(s.dubar_min) - tol)
    assert np.all(moves <= np.array(s.dubar_max) + tol)
    u = ur + ub
    assert np.all(u >= np.array(s.u_min) - tol) and np.all(u <= np.array(s.u_max) + tol)
    # the bounds are what shapes the plan: some of each kind is active
    active_move = np.isclose(moves, s.dubar_max, atol=1e-4) | np.isclose(moves, s.dubar_min,
                                                                           atol=1e-4)
    active_u = np.isclose(u, s.u_max, atol=1e-4) | np.isclose(u, s.u_min, atol=1e-4)
    assert active_move.any() and active_u.any()


def test_the_hitch_angle_limit_holds_when_feasible_and_is_softened_when_not():
    refs = _refs(15, v=0.12, w1=0.3, w2=0.3, beta=-0.45)  # reference hitch φr − θr = 0.45 rad
    e0 = [0.0, 0.0, 0.1, -0.05]  # hitch 0.6 rad now
    free = NMPCProblem(NMPCSettings(hitch_angle_limit=None), ACTIVE).solve(e0, np.zeros(3), refs)
    assert free.ok and np.max(np.abs(_hitch(free, refs)[1:])) > 0.56  # unlimited: beyond 0.55
    lim = NMPCProblem(NMPCSettings(hitch_angle_limit=0.55), ACTIVE)
    res = lim.solve(e0, np.zeros(3), refs)
    assert res.ok, res.status
    assert np.max(np.abs(_hitch(res, refs)[1:])) <= 0.55 + 1e-6
    assert res.slack < 1e-6
    # from 0.85 rad the rate bounds cannot reach 0.55 by the first knot: the slack takes it
    lim.reset()
    res = lim.solve([0.0, 0.0, 0.2, -0.2], np.zeros(3), refs)
    assert res.ok and res.slack > 0.05
    assert np.max(np.abs(_hitch(res, refs)[3:])) <= 0.55 + 1e-6  # and the limit holds again


def test_warm_start_from_the_shifted_solution_saves_iterations():
    sc = ts.Scenario.paper(duration=2.0)
    runs = {}
    for warm in (True, False):
        ctrl = ts.Cascade(NonlinearMPC(NMPCSettings(warm_start=warm)), ts.SlidingModeTorque())
        runs[warm] = ts.simulate(sc, controller=ctrl)
        assert runs[warm].ok and runs[warm].info["qp_ok"].all()
    it_warm = runs[True].info["qp_iterations"][1:].sum()  # step 0 is cold in both
    it_cold = runs[False].info["qp_iterations"][1:].sum()
    assert it_warm < 0.8 * it_cold, (it_warm, it_cold)


@pytest.mark.parametrize("vehicle", ["active", "passive"])
def test_a_short_closed_loop_converges(vehicle):
    """From the paper's initial error (0.45 m, 36°), 6 s of the lotus under the paper's SMC."""
    sc = ts.Scenario.paper(vehicle=vehicle, duration=6.0)
    res = ts.simulate(sc, controller=ts.Cascade(NonlinearMPC(), ts.SlidingModeTorque()))
    assert res.ok, res.message
    info = res.info
    assert info["qp_ok"].all() and info["qp_solve_time"].size == 60
    end = res.qe[-1]
    assert np.hypot(end[0], end[1]) < 0.02 and abs(end[2]) < 0.02
    assert res.metrics()["qp"]["failures"] == 0  # the summary reads this solver's records


def test_forced_failures_use_the_shifted_plan_then_hold_and_are_counted():
    N = 5
    s = NMPCSettings(N=N)
    fails = set(range(10, 10 + N + 5))  # N + 5 in a row: bridged, not fatal
    sc = ts.Scenario.paper(duration=3.0, faults=ts.Faults(qp_failures=(25,)))
    res = ts.simulate(sc, controller=ts.Cascade(NonlinearMPC(s, fail_at=fails),
                                                ts.SlidingModeTorque()))
    assert res.ok, res.message
    info = res.info
    bad = set(np.flatnonzero(~info["qp_ok"]).tolist())
    assert bad == fails | {25}
    fb = info["qp_fallback"]
    assert list(fb[10:14]) == ["shifted_plan"] * (N - 1)  # the plan lasts N − 1 samples
    assert set(fb[14:20]) == {"hold"} and fb[25] == "shifted_plan" and fb[9] == ""
    assert np.allclose(info["dubar"][14:20], 0.0)  # holding ū
    assert set(info["qp_status"][list(fails)]) == {"forced_failure"}
    assert res.metrics()["qp"]["failures"] == len(fails) + 1
    # one failure more in a row ends the run
    res = ts.simulate(ts.Scenario.paper(duration=3.0), controller=ts.Cascade(
        NonlinearMPC(s, fail_at=range(10, 10 + N + 6)), ts.SlidingModeTorque()))
    assert res.status == "solver_failed" and "failed 11 times in a row" in res.message


def test_a_solver_that_does_not_converge_counts_as_a_failure():
    res = ts.simulate(ts.Scenario.paper(duration=0.5), controller=ts.Cascade(
        NonlinearMPC(NMPCSettings(max_iterations=1)), ts.SlidingModeTorque()))
    assert res.ok
    info = res.info
    assert not info["qp_ok"].any() and set(info["qp_fallback"]) == {"hold"}
    assert np.allclose(info["dubar"], 0.0)


def test_ipopt_solves_the_same_problem():
    refs = _refs(15, v=0.12, w1=0.1, w2=0.1, beta=-0.2)
    e0 = [0.1, -0.05, 0.2, 0.1]
    sols = {name: NMPCProblem(NMPCSettings(solver=name, tol=1e-9), ACTIVE).solve(
        e0, np.zeros(3), refs) for name in ("fatrop", "ipopt")}
    assert all(r.ok for r in sols.values())
    assert np.max(np.abs(sols["fatrop"].ubar - sols["ipopt"].ubar)) < 1e-5


@pytest.mark.parametrize("change, words", [
    ({"N": 0}, "NMPCSettings.N = 0 is invalid"),
    ({"N": 101}, "integer in [1, 100]"),
    ({"max_iterations": 5000}, "NMPCSettings.max_iterations = 5000"),
    ({"tol": 0.0}, "NMPCSettings.tol = 0.0 is invalid"),
    ({"T": -0.1}, "NMPCSettings.T = -0.1"),
    ({"R": 0.0}, "NMPCSettings.R"),
    ({"Q": (1.0, 2.0)}, "NMPCSettings.Q"),
    ({"hitch_angle_limit": 4.0}, "hitch_angle_limit = 4.0"),
    ({"solver": "snopt"}, "NMPCSettings.solver = 'snopt'"),
    ({"integrator": "cvodes"}, "NMPCSettings.integrator = 'cvodes'"),
    ({"u_min": (0.0, 0.0, 0.0)}, "give both or neither"),
    ({"dubar_min": (0.1, -1.0, -1.0)}, "NMPCSettings.dubar_min[0] = 0.1"),
    ({"warm_start": 1}, "NMPCSettings.warm_start = 1"),
])
def test_bad_settings_are_refused_in_one_line(change, words):
    with pytest.raises(SettingsError, match=None) as err:
        NMPCSettings(**change)
    msg = str(err.value)
    assert words in msg and "\n" not in msg
    with pytest.raises(SettingsError, match="no field 'Np'"):
        NMPCSettings().replace(Np=3)
    with pytest.raises(SettingsError, match="NonlinearMPC fail_at = 'x' is invalid"):
        NonlinearMPC(fail_at="x")
    with pytest.raises(SettingsError, match="NonlinearMPC settings = 3 is invalid"):
        NonlinearMPC(3)


def test_a_vehicle_whose_kinematics_differ_is_refused():
    @dataclasses.dataclass(frozen=True)
    class Sideways(ts.ActiveVehicle):  # a tractor that also slides: not the kinematics of §2
        def S(self, q):
            S = super().S(q)
            S[1, 1] = 0.1
            return S

    with pytest.raises(SettingsError, match="differ from its S"):
        NMPCProblem(NMPCSettings(), Sideways())


def test_missing_casadi_is_a_one_line_error(monkeypatch):
    monkeypatch.setitem(sys.modules, "casadi", None)
    with pytest.raises(SettingsError, match=r"pip install 'trailersim\[nmpc\]'"):
        casadi_module()


def test_the_bench_times_the_nlp_on_a_runs_states():
    from trailersim.bench.suite import _nmpc_steps

    res = ts.simulate(ts.Scenario.paper(duration=2.0))
    out = _nmpc_steps(res, repeats=1)
    assert out["available"] and out["n_steps"] == 20 and out["failures"] == 0
    assert out["solver"] == "fatrop" and out["N"] == 15
    assert 0 < out["median_of_best"] <= out["p99"] and out["iterations_max"] >= 1


def test_a_controller_with_a_built_solver_pickles_for_a_study():
    import pickle

    ctrl = NonlinearMPC(NMPCSettings(N=5))
    ts.simulate(ts.Scenario.paper(duration=0.3),
                controller=ts.Cascade(ctrl, ts.SlidingModeTorque()))
    assert ctrl.problem is not None
    copy = pickle.loads(pickle.dumps(ctrl))
    assert copy.problem is None and copy.settings == ctrl.settings


@pytest.mark.parametrize("vehicle", ["active", "passive"])
def test_the_nlps_model_is_the_vehicles_kinematics(vehicle):
    """15 samples of the NLP's F (RK4 of the error kinematics, ū held on top of the moving
    reference inputs) against a 1 ms RK4 of q̇ = S(q)(u_r(t) + ū) on the lotus, both read as the
    posture error of eq. 17: they agree to 1e-8."""
    sc = ts.Scenario.paper(vehicle=vehicle)
    model, ref = sc.make_vehicle(), sc.make_reference()
    s = NMPCSettings(hitch_angle_limit=None)
    F = NMPCProblem(s, model).step_function
    m, t0 = model.n_u, 3.0
    from trailersim.control.nmpc import reference_preview

    refs = reference_preview(ref, t0, s)
    e0, ubar = np.array([0.05, -0.03, 0.1, -0.05]), np.array([0.05, -0.2, 0.3])[:m]
    r0 = ref.at(t0)
    q = model.from_posture_error([r0.x, r0.y, r0.phi, r0.theta], e0)

    def qdot(qq, tt):
        r = ref.at(tt)
        return model.S(qq) @ (np.array([r.v, r.w1, r.w2])[:m] + ubar)

    h, t = 1e-3, t0
    for _ in range(round(s.N * s.T / h)):
        k1 = qdot(q, t)
        k2 = qdot(q + h / 2 * k1, t + h / 2)
        k3 = qdot(q + h / 2 * k2, t + h / 2)
        k4 = qdot(q + h * k3, t + h)
        q, t = q + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4), t + h
    rT = ref.at(t)
    plant = np.array(model.posture_error(q, [rT.x, rT.y, rT.phi, rT.theta]))
    e = e0
    for k in range(s.N):
        e = np.array(F(e, ubar, refs[2 * k], refs[2 * k + 1], refs[2 * k + 2])).ravel()
    assert np.max(np.abs(e - plant)) < 1e-8
