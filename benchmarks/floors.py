"""The limits of the one engine, each beside its floor measured in the same process: the MPC step
inside the compiled run and through the Python API against DAQP alone on the same QPs, the paper
experiment against the plant alone on the runs' torques, the controllers' ratios, and the first
`trailersim paper --no-figures` with an empty compilation cache against a warm one.

    python benchmarks/floors.py            # prints the JSON, writes benchmarks/floors.json

The same functions serve `trailersim bench` (trailersim.bench.floors, .suite, .controllers).
"""

from __future__ import annotations

import json
import os
import tempfile

import numpy as np

from trailersim.bench.controllers import controller_runs
from trailersim.bench.floors import in_loop_mpc_step, plant_floor, qp_solve_floor
from trailersim.bench.peers import mpc_inputs_from_result
from trailersim.bench.suite import _cli_time, _machine, _mpc_steps, _paper_compute
from trailersim.sim import Scenario, simulate


def main() -> dict:
    out: dict = {"machine": _machine()}
    simulate(Scenario.paper(duration=1.0))  # compiled (or loaded from the cache)
    res = simulate(Scenario.paper())
    inputs = mpc_inputs_from_result(res, check=True, tol=1e-9)
    out["mpc_step_python_us"] = float(np.median(_mpc_steps(inputs, repeats=5)) * 1e6)
    out["qp_solve_us"] = qp_solve_floor(inputs)
    out["mpc_step_in_loop_us"] = in_loop_mpc_step(res)
    out["mpc_step_to_qp_solve"] = (out["mpc_step_in_loop_us"]["median"]
                                   / out["qp_solve_us"]["median"])
    floor = plant_floor(7)
    out["plant_floor_ms"] = floor["ms"]
    out["plant_floor_gap"] = floor["replay_final_state_gap"]
    out["paper_compute_ms"] = float(np.median(_paper_compute("fast", 7)) * 1e3)
    out["paper_to_plant_floor"] = out["paper_compute_ms"] / out["plant_floor_ms"]
    co = controller_runs(repeats=3, reference=False)
    out["controllers"] = {k: co[k] for k in ("dob_ratio", "user_law_ratio",
                                             "nmpc_solver_share", "loop_ms") if k in co}
    with tempfile.TemporaryDirectory() as tmp:
        cache = os.path.join(tmp, "numba-cache")
        cold = _cli_time(os.path.join(tmp, "cold"), cache, figures=False)
        warm = [_cli_time(os.path.join(tmp, f"warm{i}"), cache, figures=False) for i in range(3)]
    out["cold_start_s"], out["warm_start_s"] = cold, float(np.median(warm))
    out["machine_end_load"] = os.getloadavg()[0]
    return out


if __name__ == "__main__":
    result = main()
    print(json.dumps(result, indent=1))
    with open(os.path.join(os.path.dirname(os.path.abspath(__file__)), "floors.json"), "w") as f:
        json.dump(result, f, indent=1)
