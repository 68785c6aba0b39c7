"""The corridor MPC's step in one compiled call (DAQP's C entry) against its readable NumPy form,
and its screened solve against the whole QP (docs/corridors.md §2, §6)."""

from __future__ import annotations

import daqp
import numpy as np
import pytest

import trailersim as ts
from trailersim.bench.peers import mpc_inputs_from_result
from trailersim.control import _daqp_native as dn
from trailersim.control.corridor import CorridorQP
from trailersim.experiments.aisles import aisle_90
from trailersim.geometry import VehicleLayout

pytestmark = pytest.mark.skipif(not dn.native(), reason="DAQP's C entry is not usable here")


@pytest.fixture(scope="module")
def aisle_run():
    """The 0.36 m aisle's closed loop (the bench's case), its MPC inputs and reference."""
    sc = aisle_90(0.36, "active", "corridor")
    res = ts.simulate(sc)
    assert res.status == "ok"
    inputs = mpc_inputs_from_result(res, check=False)
    s = sc.controller.mpc
    ref_q = np.asarray(res.scenario.make_reference().at(
        np.arange(len(inputs) + s.Np + 1) * s.T).q, dtype=float)
    return sc, res, inputs, ref_q


def _qp(sc, fast, rounds=None, **mpc_changes):
    qp = CorridorQP(sc.controller.mpc.replace(**mpc_changes) if mpc_changes
                    else sc.controller.mpc, model=sc.make_vehicle(), fast=fast)
    qp.configure(VehicleLayout.for_scenario(sc), sc.site, sc.controller.settings)
    if rounds is not None:
        qp.screen_rounds = rounds
    return qp


def _replay(qp, sc, inputs, ref_q, fails=()):
    """Each step's (move, ok, flag, iterations, fallback, rows, solved rows, slack, εc, gap)."""
    Np = sc.controller.mpc.Np
    out = []
    for k, (qe, up, vr, w1r) in enumerate(inputs):
        qp.future = ref_q[k + 1: k + Np + 1]
        st = qp.step(qe, up, vr, w1r, force_failure=k in fails)
        out.append((st.dubar, st.ok, st.status, st.iterations, st.fallback, qp.last_rows,
                    qp.last_solved_rows, st.slack, qp.last_slack, qp.last_clearance))
    return out


def _same_steps(a, b, atol):
    assert len(a) == len(b)
    for k, (x, y) in enumerate(zip(a, b)):
        np.testing.assert_allclose(x[0], y[0], atol=atol, rtol=0, err_msg=f"step {k}")
        assert x[1:7] == y[1:7], k
        np.testing.assert_allclose(x[7:], y[7:], atol=atol, rtol=0, err_msg=f"step {k}")


def test_first_rows_of_a_native_qp_are_daqp_solve_on_those_rows():
    """A NativeQP built for more rows, solved on its first ones: daqp.solve's bits on the
    truncated problem (flag, iterations, solution), and its own again with every row."""
    rng = np.random.default_rng(11)
    n, cap = 6, 9
    for trial in range(30):
        L = rng.normal(size=(n, n))
        H = np.ascontiguousarray(L @ L.T + 0.1 * np.eye(n))
        f = rng.normal(size=n) * 3.0
        A = np.ascontiguousarray(rng.normal(size=(cap, n)))
        bu = np.concatenate([np.full(n, 0.4), rng.uniform(-0.5, 1.0, cap)])
        bl = np.concatenate([np.full(n, -0.4), np.full(cap, -1e30)])
        qp = dn.NativeQP(H, f, A, bu, bl, 10_000)
        for rows in (int(rng.integers(0, cap)), cap):
            dn.quadprog_rows(qp.ptrs, qp.problem, qp.sense, n + rows)
            x, _fval, flag, info = daqp.solve(H, f, A[:rows], bu[:n + rows], bl[:n + rows])
            ri = qp.result.view(np.int32)
            assert ri[dn.RES_FLAG] == flag and ri[dn.RES_ITER] == info["iterations"], trial
            assert flag != 1 or np.array_equal(qp.x, x), trial


def test_the_compiled_step_is_the_readable_step_on_the_aisle(aisle_run):
    """Every step of the aisle run, replayed through both forms: the same moves (1e-9), flags,
    iterations (DAQP's, summed over the screening's solves), rows and solved rows."""
    sc, res, inputs, ref_q = aisle_run
    fast = _replay(_qp(sc, True), sc, inputs, ref_q)
    _same_steps(fast, _replay(_qp(sc, False), sc, inputs, ref_q), 1e-9)
    np.testing.assert_allclose([s[0] for s in fast], res.info["dubar"], atol=1e-9, rtol=0)
    solved = [s[6] for s in fast]
    assert max(solved) > 0 and np.median(solved) < np.median([s[5] for s in fast]) / 4


def test_the_screened_solve_is_the_whole_qp(aisle_run):
    """The screening (the QP without the corridor rows, then with the rows it violates) gives
    the whole QP's solution on every step of the aisle, with far fewer rows; bounded to one
    screening round, its steps that need more solve the whole QP — the same moves again."""
    sc, _res, inputs, ref_q = aisle_run
    whole = _replay(_qp(sc, True, rounds=0), sc, inputs, ref_q)
    for rounds in (None, 1):
        screened = _replay(_qp(sc, True, rounds=rounds), sc, inputs, ref_q)
        for k, (a, b) in enumerate(zip(screened, whole)):
            np.testing.assert_allclose(a[0], b[0], atol=1e-9, rtol=0, err_msg=f"step {k}")
            assert a[1:3] == b[1:3] and a[5] == b[5] == b[6], k  # same flag, all rows
            assert a[6] <= a[5]
        if rounds is None:
            assert sum(s[6] for s in screened) < 0.2 * sum(s[6] for s in whole)


def test_failures_take_the_same_fallback_in_both_forms(aisle_run):
    """Forced failures (in a row: the shifted plan, then ū held) and an iteration limit that
    fails the screening's solves: the same moves, flags, iterations and fallbacks."""
    sc, _res, inputs, ref_q = aisle_run
    some = inputs[60:100]
    fails = {3, 4, 5, 6, 7, 8, 9, 20}
    a = _replay(_qp(sc, True), sc, some, ref_q[60:], fails)
    _same_steps(a, _replay(_qp(sc, False), sc, some, ref_q[60:], fails), 1e-9)
    assert {s[4] for s in a} == {"", "shifted_plan", "hold"} and a[3][2] == -100
    a = _replay(_qp(sc, True, max_iterations=1), sc, some, ref_q[60:])
    _same_steps(a, _replay(_qp(sc, False, max_iterations=1), sc, some, ref_q[60:]), 1e-9)
    assert not all(s[1] for s in a)


def test_the_closed_loop_through_the_readable_step_is_the_compiled_one(aisle_run, monkeypatch):
    sc, res, _inputs, _ref_q = aisle_run
    monkeypatch.setattr(CorridorQP, "corridor_native", lambda self: None)
    readable = ts.simulate(sc)
    assert readable.status == res.status == "ok"
    np.testing.assert_allclose(readable.q, res.q, atol=1e-9, rtol=0)
    for name in ("dubar", "corridor_slack", "corridor_clearance"):
        np.testing.assert_allclose(readable.info[name], res.info[name], atol=1e-9, rtol=0)
    for name in ("qp_status", "qp_iterations", "corridor_rows"):
        np.testing.assert_array_equal(readable.info[name], res.info[name])


def test_the_readable_form_takes_over_the_compiled_forms_plan(aisle_run):
    """Compiled steps, then readable ones on the same controller: the readable fallback and
    nominal moves start from the plan the compiled steps kept (the same steps as all-compiled)."""
    sc, _res, inputs, ref_q = aisle_run
    some = inputs[60:90]
    fails = {12, 13, 14}
    whole = _replay(_qp(sc, True), sc, some, ref_q[60:], fails)
    qp = _qp(sc, True)
    first = _replay(qp, sc, some[:12], ref_q[60:], fails)
    qp._corridor_native = None
    qp.corridor_native = lambda: None
    rest = _replay(qp, sc, some[12:], ref_q[72:], {k - 12 for k in fails})
    _same_steps(first + rest, whole, 1e-9)
    assert [s[4] for s in rest[:3]] == ["shifted_plan"] * 3


def test_the_screened_closed_loop_is_the_whole_qps(aisle_run, monkeypatch):
    """The aisle's closed loop with every corridor row in every solve (the step before the
    screening) and screened: the same run to 1e-9, the records included."""
    sc, res, _inputs, _ref_q = aisle_run
    monkeypatch.setattr(CorridorQP, "screen_rounds", 0)
    whole = ts.simulate(sc)
    assert whole.status == res.status == "ok" and whole.t.shape == res.t.shape
    for name in ("q", "u", "tau"):
        np.testing.assert_allclose(getattr(whole, name), getattr(res, name), atol=1e-9, rtol=0)
    for name in ("dubar", "qp_slack", "corridor_slack", "corridor_clearance"):
        np.testing.assert_allclose(whole.info[name], res.info[name], atol=1e-9, rtol=0)
    for name in ("qp_ok", "qp_status", "corridor_rows"):
        np.testing.assert_array_equal(whole.info[name], res.info[name])
    assert whole.info["qp_iterations"].sum() != res.info["qp_iterations"].sum()  # other solves


@pytest.mark.parametrize("fast", [True, False])
def test_a_step_of_the_wrong_shapes_is_refused_before_any_work(aisle_run, fast):
    sc, _res, inputs, ref_q = aisle_run
    qp = _qp(sc, fast)
    qe, up, vr, w1r = inputs[0]
    with pytest.raises(ValueError, match="set future"):
        qp.step(qe, up, vr, w1r)
    qp.future = ref_q[1:10]
    with pytest.raises(ValueError, match=r"future \(15, 4\), got \(4,\), \(3,\) and \(9, 4\)"):
        qp.step(qe, up, vr, w1r)
    qp.future = ref_q[1:16].tolist()  # a list of the right shape is taken as an array
    with pytest.raises(ValueError, match=r"qe must have shape \(4,\).*got \(3,\)"):
        qp.step(qe[:3], up, vr, w1r)
    assert qp.step(qe, up, vr, w1r).ok
