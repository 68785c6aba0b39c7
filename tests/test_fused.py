"""The paper's MPC inside the compiled run: DAQP's C entry against daqp.solve, the compiled
fallback against LTVMPC.fallback_move, and the whole-run path against the path that returns to
Python at every sample (bit for bit, records included) and against the readable loop."""

from __future__ import annotations

from pathlib import Path

import daqp
import numpy as np
import pytest

from trailersim.control import _daqp_native as dn
from trailersim.control import cascade
from trailersim.control.mpc import LTVMPC, MPCSettings
from trailersim.sim import Scenario, simulate
from trailersim.sim.faults import Faults

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"

pytestmark = pytest.mark.skipif(not dn.native(), reason="DAQP's C entry is not usable here")


def _random_qp(rng, n, mA, box):
    L = rng.normal(size=(n, n))
    H = np.ascontiguousarray(L @ L.T + 0.1 * np.eye(n))
    f = rng.normal(size=n) * 3.0
    A = np.ascontiguousarray(rng.normal(size=(mA, n)))
    bu = np.concatenate([np.full(n, box), rng.uniform(-0.5, 1.0, mA)])
    bl = np.concatenate([np.full(n, -box), bu[n:] - rng.uniform(0.0, 1.0, mA)])
    return H, f, A, bu, bl


def test_the_c_entry_gives_daqp_solves_bits():
    """Feasible, infeasible (a lower bound above its upper) and iteration-limited QPs: the same
    exit flag, iterations, solution and cost through both entries."""
    rng = np.random.default_rng(7)
    flags = set()
    for trial in range(120):
        limit = 10_000 if trial % 3 else 3
        H, f, A, bu, bl = _random_qp(rng, int(rng.integers(2, 17)), int(rng.integers(0, 12)),
                                     0.3)
        qp = dn.NativeQP(H, f, A, bu, bl, limit)
        dn._solve(qp.ptrs, qp.sense)
        x, fval, flag, info = daqp.solve(H, f, A, bu, bl, iter_limit=limit)
        ri, rf = qp.result.view(np.int32), qp.result.view(np.float64)
        assert ri[dn.RES_FLAG] == flag and ri[dn.RES_ITER] == info["iterations"], trial
        if flag == 1:
            assert np.array_equal(qp.x, x) and rf[dn.RES_FVAL] == fval
        flags.add(int(flag))
    assert {1, -4} <= flags and len(flags) > 2  # optima, the limit and infeasibility


def test_an_unchecked_daqp_falls_back_with_a_warning(monkeypatch):
    monkeypatch.setattr(dn, "_STATE", [])
    monkeypatch.setattr(dn, "LAYOUT_VERSIONS", ("0.0.1",))
    with pytest.warns(RuntimeWarning, match="struct layout is written for 0.0.1"):
        assert not dn.native()
    mpc = LTVMPC(MPCSettings(), model="active", fast=True)
    assert mpc.native_qp() is None
    step = mpc.step(np.array([0.1, -0.05, 0.02, 0.01]), np.zeros(3), 0.5, 0.1)
    assert step.ok and step.fallback == ""


def test_the_compiled_fallback_is_fallback_move(monkeypatch):
    """Steps forced to fail, in a row and apart, through the C entry's compiled fallback and
    through LTVMPC.fallback_move: the same moves, flags and fallbacks."""
    rng = np.random.default_rng(3)
    fails = {2, 3, 4, 5, 6, 7, 9, 12}
    runs = []
    for native in (True, False):
        mpc = LTVMPC(MPCSettings(), model="active", fast=True)
        if not native:
            monkeypatch.setattr(mpc, "native_qp", lambda: None)
        ubar, out = np.zeros(3), []
        for k in range(14):
            qe = rng.normal(size=4) * 0.1 if native else runs[0][k][0]
            st = mpc.step(qe, ubar, 0.5, 0.2, force_failure=k in fails)
            out.append((qe, st.ubar.copy(), st.dubar.copy(), st.ok, st.status, st.fallback))
            ubar = st.ubar
        runs.append(out)
    for k, (a, b) in enumerate(zip(*runs)):
        assert np.array_equal(a[1], b[1]) and np.array_equal(a[2], b[2]), k
        assert a[3:] == b[3:], k
    assert {r[5] for r in runs[0]} == {"", "shifted_plan", "hold"}


def _per_sample(monkeypatch):
    """Make the compiled engine return to Python at every sample (no whole-run calls)."""
    monkeypatch.setattr(cascade.MPCPosture, "fused_run", lambda self: None)


def _same(a, b, label):
    for name in ("q", "u", "tau", "qe"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), f"{label}: {name}"
    assert a.status == b.status and a.message == b.message, label
    for name in ("dubar", "qp_ok", "qp_status", "qp_iterations", "qp_slack", "qp_fallback",
                 "ubar", "uc", "surface"):
        assert np.array_equal(a.info[name], b.info[name]), f"{label}: info[{name!r}]"


@pytest.mark.parametrize("case", ["paper", "passive", "qp_failures", "solver_failed",
                                  "delay_noise", "jackknife", "train"])
def test_the_whole_run_is_the_run_sample_by_sample(case, monkeypatch):
    fl = Faults()
    vehicle, duration = "active", 20.0
    if case == "passive":
        vehicle = "passive"
    elif case == "qp_failures":
        fl = Faults(qp_failures=(3, 4, 5, 40, 41, 120), qp_failure_rate=0.05)
    elif case == "solver_failed":
        fl = Faults(qp_failures=tuple(range(30, 60)))
    elif case == "delay_noise":
        fl = Faults(measurement_delay=0.004, q_noise_std=(0.002, 0.002, 0.001, 0.001))
    elif case == "train":
        from trailersim.model import TrainVehicle

        vehicle = TrainVehicle(trailers=2)
    sc = Scenario.paper(vehicle=vehicle, duration=duration, faults=fl)
    if case == "jackknife":
        sc = sc.replace(jackknife_angle=0.05)
    whole = simulate(sc)
    with monkeypatch.context() as mp:
        _per_sample(mp)
        each = simulate(sc)
    _same(whole, each, case)
    expect = {"solver_failed": "solver_failed", "jackknife": "jackknifed"}.get(case, "ok")
    assert whole.status == expect, whole.message
    if case == "qp_failures":
        assert set(whole.info["qp_fallback"]) >= {"", "shifted_plan"}


def test_the_whole_run_stops_at_the_collision_the_readable_loop_finds():
    from trailersim.control.registry import ControllerSpec
    from trailersim.files import load_scenario

    sc = load_scenario(EXAMPLES / "aisle_90.toml").replace(controller=ControllerSpec("paper"))
    fast, ref = simulate(sc), simulate(sc, engine="reference")
    assert fast.status == ref.status == "collision"
    assert len(fast.t) == len(ref.t)
    np.testing.assert_allclose(fast.q, ref.q, rtol=0, atol=1e-9)


def test_the_in_loop_step_times_are_recorded():
    r = simulate(Scenario.paper(duration=5.0))
    t = np.asarray(r.info["qp_solve_time"])
    assert t.shape == (50,) and np.all(t > 0) and np.all(t < 0.1)
