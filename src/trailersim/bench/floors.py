"""The floors the benchmark holds the product's figures to, measured in the same run:

- ``qp_solve_us``: DAQP alone, through its C entry, on the QPs of the paper's 800 MPC steps,
  every matrix built beforehand — what no MPC step on this solver can go below;
- ``plant_floor_ms``: the compiled plant alone over the paper's two 80-s runs, the runs' own
  torques replayed (no controller, no measurement, no records) — what no closed loop of this
  plant can go below.

The MPC step of the product is timed where it runs: inside the compiled closed loop, around the
measurement, the QP's build, the solve and the fallback (the run's ``qp_solve_time`` records).
"""

from __future__ import annotations

import time

import numpy as np
from numba import njit

from trailersim.control._daqp_native import quadprog
from trailersim.model.compiled import project_one, rk4_one, workspace
from trailersim.sim.compiled._clock import monotonic

__all__ = ["qp_solve_floor", "plant_floor", "in_loop_mpc_step"]


@njit(cache=True)
def _time_solves(Hs, fs, bls, bus, H, f, bl, bu, ptrs, sense, clock_id, ts, out):
    for k in range(Hs.shape[0]):
        H[:, :] = Hs[k]
        f[:] = fs[k]
        bl[:] = bls[k]
        bu[:] = bus[k]
        t0 = monotonic(clock_id, ts)
        quadprog(ptrs, sense)
        out[k] = monotonic(clock_id, ts) - t0


def qp_solve_floor(inputs, kind="active", repeats: int = 5) -> dict:
    """DAQP's C entry alone on the QPs of the MPC steps ``inputs`` (``(qe, ū(t−1), vr, w1r)``
    each, :func:`trailersim.bench.peers.mpc_inputs_from_result`): the median and p99 over the
    steps of each step's median over ``repeats`` passes [µs]."""
    from trailersim.control.mpc import LTVMPC, MPCSettings

    mpc = LTVMPC(MPCSettings(), model=kind, fast=True)
    qp = mpc.native_qp()
    if qp is None:
        return {"available": False, "reason": "DAQP's C entry is not usable here"}
    ws = mpc.workspace()
    H, f, bl, bu = ws["H"], ws["f"], ws["bl"], ws["bu"]
    built = []
    for qe, up, vr, w1r in inputs:  # each step's QP, as the MPC builds it
        mpc.step(np.asarray(qe, float), np.asarray(up, float), vr, w1r)
        built.append((H.copy(), f.copy(), bl.copy(), bu.copy()))
    Hs, fs, bls, bus = (np.ascontiguousarray(np.stack(a)) for a in zip(*built))
    per = np.empty((repeats, len(built)))
    ts = np.zeros(2, np.int64)
    for r in range(repeats):
        _time_solves(Hs, fs, bls, bus, H, f, bl, bu, qp.ptrs, qp.sense, time.CLOCK_MONOTONIC, ts,
                     per[r])
    steps = np.median(per, axis=0) * 1e6
    return {"available": True, "median": float(np.median(steps)),
            "p99": float(np.percentile(steps, 99)), "n_qps": len(built),
            "variables": int(f.size), "constraints": int(qp.sense.size)}


def in_loop_mpc_step(result) -> dict:
    """The MPC step as the compiled closed loop ran it (measurement, eq. 17, the QP's build,
    DAQP, the fallback), from the run's ``qp_solve_time`` records [µs]."""
    t = np.asarray(result.info.get("qp_solve_time", []), dtype=float) * 1e6
    t = t[np.isfinite(t)]
    if t.size == 0:
        return {"available": False, "reason": "the run recorded no MPC step"}
    return {"available": True, "median": float(np.median(t)), "p99": float(np.percentile(t, 99)),
            "n_steps": int(t.size), "engine": result.engine}


@njit(cache=True, error_model="numpy")
def _replay(fam, k, Nbar, x, nq, TAU, taud, h, ws):
    k1, k2, k3, k4, tmp, Mb, cu, rhs, W = ws
    td = np.zeros(max(TAU.shape[1], 3))
    tau = np.zeros(max(TAU.shape[1], 3))
    for j in range(TAU.shape[0] - 1):
        for i in range(TAU.shape[1]):
            tau[i] = TAU[j, i]
        project_one(fam, k, x, taud, j, td)
        rk4_one(fam, k, Nbar, x, nq, tau, td, h, k1, k2, k3, k4, tmp, Mb, cu, rhs, W)


def plant_floor(repeats: int = 7) -> dict:
    """The compiled plant alone over the paper's 80-s runs (active and passive), each run's
    torques replayed from sample 0: the median over ``repeats`` of both replays [ms], and how far
    the replayed final state is from the run's (it is the same plant and the same torques)."""
    from trailersim.sim import Scenario, simulate
    from trailersim.sim.setup import prepare

    cases = []
    for vehicle in ("active", "passive"):
        sc = Scenario.paper(vehicle=vehicle)
        res = simulate(sc)
        rs = prepare(sc)
        cp = rs.plant.compiled_plant()
        if cp is None or cp.group != "closed_form":
            return {"available": False, "reason": f"{vehicle}: no one-trailer compiled plant"}
        nq = cp.n_q
        final = np.concatenate([res.q[-1], res.u[-1]])
        cases.append((cp, rs.x0.copy(), nq, np.ascontiguousarray(res.tau),
                      np.ascontiguousarray(rs.tau_d_all), rs.h, workspace(cp), final))
    times, gap = [], 0.0
    for r in range(repeats + 1):  # the first pass compiles
        t0 = time.perf_counter()
        for cp, x0, nq, TAU, taud, h, ws, _final in cases:
            x = x0.copy()
            _replay(cp.family, cp.k, cp.Nbar, x, nq, TAU, taud, h, ws)
        if r:
            times.append(time.perf_counter() - t0)
        else:
            for cp, x0, nq, TAU, taud, h, ws, final in cases:
                x = x0.copy()
                _replay(cp.family, cp.k, cp.Nbar, x, nq, TAU, taud, h, ws)
                gap = max(gap, float(np.max(np.abs(x - final))))
    return {"available": True, "ms": float(np.median(times) * 1e3),
            "ms_all": [float(t * 1e3) for t in times], "replay_final_state_gap": gap,
            "plant_steps": int(sum(c[3].shape[0] - 1 for c in cases))}
