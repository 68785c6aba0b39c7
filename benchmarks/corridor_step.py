"""The corridor MPC's step on the aisle's closed loop (the 0.36 m aisle of examples/aisle_90.toml,
the case of ``trailersim bench``), every form measured in one run:

- the step inside the closed loop (``qp_solve_time``, the bench's ``in_loop_median``);
- the run's steps replayed in order through a fresh ``CorridorQP`` (the bench's method), in its
  three forms, interleaved round by round: the compiled step screened (the default), the
  compiled step solving the whole QP (``screen_rounds = 0``) and the readable NumPy step;
- DAQP alone (C entry) on the QPs of the replay, built beforehand: the whole QPs and the last
  QP of each screened step (the floors of the two compiled forms).

The moves of every form are checked against the run's (1e-9). With ``--trees``, instead, the step
inside the closed loop of each source tree, the trees alternated in fresh processes (any tree
since the corridor MPC has ``qp_solve_time``; e.g. ``git worktree add /tmp/before <commit>``):

    python benchmarks/corridor_step.py [--repeats 3]
    python benchmarks/corridor_step.py --trees /tmp/before/src src [--rounds 2]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time

import numpy as np


def _replay(sc, inputs, ref_q, *, fast: bool, rounds: int, snapshots=None):
    """Per-step times [s] of one replay, its moves, candidate and solved rows."""
    from trailersim.control.corridor import CorridorQP
    from trailersim.geometry import VehicleLayout

    s = sc.controller.mpc
    qp = CorridorQP(s, model=sc.make_vehicle(), fast=fast)
    qp.configure(VehicleLayout.for_scenario(sc), sc.site, sc.controller.settings)
    qp.screen_rounds = rounds
    times, moves, rows, solved = [], [], [], []
    for k, (qe, up, vr, w1r) in enumerate(inputs):
        qp.future = ref_q[k + 1: k + s.Np + 1]
        t0 = time.perf_counter()
        st = qp.step(qe, up, vr, w1r)
        times.append(time.perf_counter() - t0)
        moves.append(st.dubar)
        rows.append(qp.last_rows)
        solved.append(qp.last_solved_rows)
        if snapshots is not None:  # the last QP solved, as DAQP saw it
            nvar, rows_a = qp._nz + 1, s.Nc * qp.m + qp.last_solved_rows
            snapshots.append((qp._H2.copy(), qp._f2.copy(), qp._A2[:rows_a].copy(),
                              qp._bu2[:nvar + rows_a].copy(), qp._bl2[:nvar + rows_a].copy(),
                              s.max_iterations))
    return np.array(times), np.array(moves), np.array(rows), np.array(solved)


def _daqp_alone(snapshots, repeats: int) -> np.ndarray:
    """Median per QP [s] of DAQP's C entry on each snapshot."""
    from trailersim.control import _daqp_native

    qps = [_daqp_native.NativeQP(*snap) for snap in snapshots]
    per = np.empty((repeats, len(qps)))
    for r in range(repeats):
        for i, qp in enumerate(qps):
            t0 = time.perf_counter()
            _daqp_native.quadprog(qp.ptrs, qp.sense)
            per[r, i] = time.perf_counter() - t0
    return np.median(per, axis=0)


def main(repeats: int = 3) -> dict:
    from trailersim.bench.peers import mpc_inputs_from_result
    from trailersim.control import _daqp_native
    from trailersim.control.corridor import SCREEN_ROUNDS
    from trailersim.experiments.aisles import aisle_90
    from trailersim.sim import simulate

    if not _daqp_native.native():
        raise SystemExit("DAQP's C entry is not usable here: nothing compiled to measure")
    sc = aisle_90(0.36, "active", "corridor")
    simulate(sc)  # compiled (or loaded from the cache)
    res = simulate(sc)
    inputs = mpc_inputs_from_result(res, check=False)
    s = sc.controller.mpc
    ref_q = np.asarray(res.scenario.make_reference().at(
        np.arange(len(inputs) + s.Np + 1) * s.T).q, dtype=float)
    forms = {"compiled, screened": dict(fast=True, rounds=SCREEN_ROUNDS),
             "compiled, whole QP": dict(fast=True, rounds=0),
             "readable (NumPy), screened": dict(fast=False, rounds=SCREEN_ROUNDS)}
    times = {name: [] for name in forms}
    snaps: dict = {"whole": [], "screened": []}
    for r in range(repeats):
        for name, kw in forms.items():
            snap = None
            if r == 0 and kw["fast"]:
                snap = snaps["screened" if kw["rounds"] else "whole"]
            t, moves, rows, solved = _replay(sc, inputs, ref_q, snapshots=snap, **kw)
            if not np.allclose(moves, res.info["dubar"], atol=1e-9, rtol=0):
                raise RuntimeError(f"corridor_step: the {name} step's moves differ from the run's")
            times[name].append(t)
            if name == "compiled, screened":
                cand, kept = rows, solved
    out: dict = {"status": res.status, "load_1_5_15": [round(x, 2) for x in os.getloadavg()],
                 "run_compute_s": res.compute_time,
                 "in_loop_us_median": float(np.median(res.info["qp_solve_time"]) * 1e6),
                 "candidate_rows_median": float(np.median(cand)),
                 "solved_rows_median": float(np.median(kept)),
                 "solved_rows_max": int(np.max(kept))}
    for name, ts in times.items():
        out[f"{name} us_median"] = float(np.median(np.median(ts, axis=0)) * 1e6)
    out["DAQP alone, whole QPs us_median"] = float(np.median(
        _daqp_alone(snaps["whole"], repeats)) * 1e6)
    out["DAQP alone, last QP of each screened step us_median"] = float(np.median(
        _daqp_alone(snaps["screened"], repeats)) * 1e6)
    return out


IN_LOOP = """
import os
import numpy as np
from trailersim.experiments.aisles import aisle_90
from trailersim.sim import simulate
sc = aisle_90(0.36, "active", "corridor")
simulate(sc)
runs = [simulate(sc) for _ in range({repeats})]
med = np.median([np.median(r.info["qp_solve_time"]) for r in runs]) * 1e6
print(f"in-loop step median {{med:.1f}} us ({repeats} runs, load {{os.getloadavg()[0]:.2f}})")
"""


def trees(paths: list[str], rounds: int, repeats: int) -> None:
    """The in-loop step of each tree, alternated in fresh processes (own compilation caches)."""
    with tempfile.TemporaryDirectory() as caches:
        for r in range(rounds):
            for i, tree in enumerate(paths):
                env = dict(os.environ, PYTHONPATH=os.path.abspath(tree),
                           NUMBA_CACHE_DIR=os.path.join(caches, str(i)))
                out = subprocess.run([sys.executable, "-c", IN_LOOP.format(repeats=repeats)],
                                     env=env, capture_output=True, text=True, check=True)
                print(f"round {r} {tree}: {out.stdout.strip().splitlines()[-1]}")


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--trees", nargs="+", help="src folders of the trees to compare")
    parser.add_argument("--rounds", type=int, default=2)
    args = parser.parse_args()
    if args.trees:
        trees(args.trees, args.rounds, args.repeats)
    else:
        for key, value in main(args.repeats).items():
            print(f"{key:55s} {value:.1f}" if isinstance(value, float) else f"{key:55s} {value}")
