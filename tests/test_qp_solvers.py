"""QP solvers by name or callable (trailersim.control.qp): every route gives the paper's moves,
a failing solver goes through the MPC's fallback, bad solvers are refused in one line."""

from __future__ import annotations

import numpy as np
import pytest
import qpsolvers

from trailersim.control.mpc import LTVMPC, MAX_NP_NC, MPCSettings
from trailersim.control.qp import (
    FLAG_NO_SOLUTION,
    FLAG_NOT_FINITE,
    FLAG_RAISED,
    INF,
    check_solver,
    solve_qp,
    solver_choices,
)
from trailersim.errors import SettingsError
from trailersim.files import ScenarioFileError, dumps_scenario, scenario_from_dict
from trailersim.sim import Scenario, simulate

DURATION = 20.0  # 200 MPC steps, the first ones on the Δū bounds


def _quadprog_through_qpsolvers(P, q, G, h, A, b, lb, ub):
    """A user solver with qpsolvers' argument list."""
    return qpsolvers.solve_qp(P, q, G, h, A, b, lb, ub, solver="quadprog")


def _run(solver):
    sc = Scenario.paper(duration=DURATION).replace(mpc=MPCSettings(solver=solver))
    res = simulate(sc, engine="reference")
    assert res.status == "ok", res.message
    return res


@pytest.fixture(scope="module")
def daqp_run():
    return _run("daqp")


@pytest.mark.parametrize(
    "solver",
    ["quadprog", "clarabel", "osqp", _quadprog_through_qpsolvers],
    ids=["quadprog-direct", "clarabel-via-qpsolvers", "osqp-via-qpsolvers", "user-callable"],
)
def test_every_route_gives_the_paper_moves(daqp_run, solver):
    """Closed loop over 20 s of the paper's run: the recorded moves Δū agree with DAQP's to 1e-6
    (the solvers' tolerances, QPSOLVERS_OPTIONS for the qpsolvers backends)."""
    if isinstance(solver, str) and solver not in solver_choices():
        pytest.fail(f"{solver} is not installed: install the test extra, pip install '.[test]'")
    res = _run(solver)
    assert res.qp_ok.all() and len(res.dubar) == len(daqp_run.dubar) == int(DURATION / 0.1)
    np.testing.assert_allclose(res.dubar, daqp_run.dubar, rtol=0, atol=1e-6)
    # the comparison covers active constraints: the first move sits on the Δū bounds
    s = MPCSettings.paper()
    first = res.dubar[0]
    assert (np.isclose(first, s.dubar_min, atol=1e-6) | np.isclose(first, s.dubar_max,
                                                                    atol=1e-6)).sum() >= 2


def test_qpsolvers_conversion_drops_infinite_bounds():
    """Two-sided rows with an infinite side, and a box with an infinite entry, reach the callable
    as finite rows of G x <= h only; the solution is DAQP's."""
    seen = {}

    def spy(P, q, G, h, A, b, lb, ub):
        seen.update(G=G, h=h, A=A, b=b, lb=lb, ub=ub)
        return _quadprog_through_qpsolvers(P, q, G, h, A, b, lb, ub)

    H = np.array([[2.0, 0.5, 0.0], [0.5, 1.0, 0.0], [0.0, 0.0, 1.0]])
    f = np.array([-4.0, 1.0, -3.0])
    lb = np.array([-1.0, -1.0, 0.0])
    ub = np.array([1.0, 1.0, INF])
    A = np.array([[1.0, 1.0, 0.0], [1.0, -1.0, 1.0]])
    bl = np.array([-INF, 0.2])
    bu = np.array([0.5, INF])
    ref = solve_qp(H, f, lb, ub, A, bl, bu)
    got = solve_qp(H, f, lb, ub, A, bl, bu, solver=spy)
    assert ref.ok and got.ok
    np.testing.assert_allclose(got.x, ref.x, atol=1e-9)
    assert seen["A"] is None and seen["b"] is None and seen["ub"] is None
    np.testing.assert_array_equal(seen["lb"], lb)
    assert np.all(np.isfinite(seen["h"])) and seen["G"].shape == (4, 3)  # 2 rows of A, 2 of ub
    np.testing.assert_allclose(solve_qp(H, f, lb, ub, A, bl, bu, solver="clarabel").x, ref.x,
                               atol=1e-6)


def _failing(kind, good_calls=0):
    """A user solver that solves the first ``good_calls`` QPs, then fails in the way ``kind``."""
    calls = {"n": 0}

    def solver(P, q, G, h, A, b, lb, ub):
        calls["n"] += 1
        if calls["n"] <= good_calls:
            return _quadprog_through_qpsolvers(P, q, G, h, A, b, lb, ub)
        if kind == "none":
            return None
        if kind == "nan":
            return np.full(P.shape[0], np.nan)
        if kind == "shape":
            return np.zeros(2)
        raise RuntimeError("the solver broke down")
    return solver


@pytest.mark.parametrize(
    ("kind", "flag"),
    [("none", FLAG_NO_SOLUTION), ("nan", FLAG_NOT_FINITE), ("shape", FLAG_NOT_FINITE),
     ("raise", FLAG_RAISED)],
)
def test_a_failing_callable_goes_through_the_fallback(kind, flag):
    qp = LTVMPC(MPCSettings()).build_qp(np.array([0.1, 0.0, 0.0, 0.0]), np.zeros(3),
                                              0.12, 0.1)
    res = solve_qp(*qp, solver=_failing(kind))
    assert not res.ok and res.flag == flag and np.isnan(res.x).all() and res.message
    # in a controller: the first step leaves a plan of Nc = 5 moves; the failing steps use
    # the rest of it (4 moves), then hold ū
    mpc = LTVMPC(MPCSettings(solver=_failing(kind, good_calls=1)))
    qe, ubar = np.array([0.1, 0.0, 0.0, 0.0]), np.zeros(3)
    first = mpc.step(qe, ubar, 0.12, 0.1)
    assert first.ok and first.fallback == ""
    plan = LTVMPC(MPCSettings()).step(qe, ubar, 0.12, 0.1)
    np.testing.assert_allclose(first.dubar, plan.dubar, atol=1e-6)
    steps = [mpc.step(qe, first.ubar, 0.12, 0.1) for _ in range(6)]
    assert [s.ok for s in steps] == [False] * 6
    assert [s.status for s in steps] == [flag] * 6
    assert [s.fallback for s in steps] == ["shifted_plan"] * 4 + ["hold"] * 2
    np.testing.assert_array_equal(steps[-1].dubar, np.zeros(3))


def test_a_failing_solver_is_counted_in_a_run():
    """A solver that fails at some steps: the run goes on, the failures are counted."""
    calls = {"n": 0}

    def flaky(P, q, G, h, A, b, lb, ub):
        calls["n"] += 1
        if calls["n"] in (5, 6, 20):
            raise ArithmeticError("flaky")
        return _quadprog_through_qpsolvers(P, q, G, h, A, b, lb, ub)

    sc = Scenario.paper(duration=3.0).replace(mpc=MPCSettings(solver=flaky))
    res = simulate(sc)  # the fast engine builds the QP in Python for a non-DAQP solver
    assert res.ok
    assert np.flatnonzero(~res.qp_ok).tolist() == [4, 5, 19]
    assert set(res.qp_status[~res.qp_ok]) == {FLAG_RAISED}
    assert res.metrics()["qp"]["failures"] == 3


@pytest.mark.parametrize(
    ("value", "words"),
    [
        ("cvxopt-typo", ["'cvxopt-typo'", "daqp", "quadprog", "clarabel", "callable"]),
        ("", ["''", "choose one of"]),
        (3, ["3", "solver name"]),
        (["daqp"], ["['daqp']", "solver name"]),
        (None, ["None", "solver name"]),
        (MPCSettings, ["MPCSettings", "solver name"]),
        (lambda P, q: None, ["8 positional arguments"]),
        (np.array(["daqp", "osqp"]), ["array", "solver name"]),
    ],
)
def test_bad_solvers_are_refused_in_one_line(value, words):
    with pytest.raises(SettingsError) as err:
        MPCSettings(solver=value)
    msg = str(err.value)
    assert "\n" not in msg and msg.startswith("MPCSettings.solver = ")
    for w in words:
        assert w in msg
    with pytest.raises(SettingsError, match="solver"):
        solve_qp(np.eye(1), np.zeros(1), -np.ones(1), np.ones(1), np.zeros((0, 1)), np.zeros(0),
                 np.zeros(0), solver=value)


def test_the_choices_name_the_installed_qpsolvers_backends():
    for name in qpsolvers.available_solvers:
        check_solver(name)
    assert solver_choices()[:2] == ("daqp", "quadprog")
    with pytest.raises(SettingsError, match="clarabel"):
        check_solver("nope")


def test_scenario_files_name_their_solver():
    """A file holds a name (checked like in Python); a callable is refused when writing."""
    assert scenario_from_dict({"mpc": {"solver": "clarabel"}}).controller.mpc.solver == "clarabel"
    with pytest.raises(ScenarioFileError, match="mpc.solver: not a string"):
        scenario_from_dict({"mpc": {"solver": 1}})
    with pytest.raises(ScenarioFileError, match="mpc.solver.*'nope' is invalid"):
        scenario_from_dict({"mpc": {"solver": "nope"}})
    sc = Scenario.paper().replace(mpc=MPCSettings(solver=_quadprog_through_qpsolvers))
    with pytest.raises(ScenarioFileError, match="mpc.solver: the Python callable"):
        dumps_scenario(sc)


def test_the_dense_prediction_size_is_bounded():
    MPCSettings(Np=MAX_NP_NC // 100, Nc=100)  # at the bound
    with pytest.raises(SettingsError) as err:
        MPCSettings(Np=MAX_NP_NC // 100 + 1, Nc=100)
    msg = str(err.value)
    assert "\n" not in msg and "MPCSettings.Np * Nc" in msg and str(MAX_NP_NC) in msg
