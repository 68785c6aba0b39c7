"""The corridor MPC in the aisle's closed loop (examples/aisle_90.toml): the run's compute time,
the median step of the corridor MPC, the median DAQP call inside it and the median number of
QP rows, all timed in the same run.

    python benchmarks/corridor_step.py
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from trailersim.control.corridor import CorridorQP
from trailersim.files import load_scenario
from trailersim.sim import simulate


def main() -> dict:
    sc = load_scenario(Path(__file__).resolve().parents[1] / "examples" / "aisle_90.toml")
    simulate(sc)  # compiled (or loaded from the cache)
    times: dict = {"daqp": [], "step": [], "rows": []}
    step = CorridorQP._step_compiled

    def timed(self, *args):
        if not getattr(self, "_timed", False):
            solve = self._daqp_solve

            def daqp_timed(*a, **k):
                t0 = time.perf_counter()
                out = solve(*a, **k)
                times["daqp"].append(time.perf_counter() - t0)
                times["rows"].append(a[2].shape[0])
                return out
            self._daqp_solve, self._timed = daqp_timed, True
        t0 = time.perf_counter()
        out = step(self, *args)
        times["step"].append(time.perf_counter() - t0)
        return out

    CorridorQP._step_compiled = timed
    try:
        res = simulate(sc)
    finally:
        CorridorQP._step_compiled = step
    return {"status": res.status, "run_compute_s": res.compute_time,
            "step_us_median": float(np.median(times["step"]) * 1e6),
            "daqp_us_median": float(np.median(times["daqp"]) * 1e6),
            "rows_median": float(np.median(times["rows"]))}


if __name__ == "__main__":
    print(main())
