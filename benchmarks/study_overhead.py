"""A study's cost per run beyond the simulation: ``run_one`` (the scenario built from its dict, the
simulation, the metrics, the row) against ``simulate`` of the same scenario, paired seed by seed,
CPU time of this process (a shared machine inflates wall times more than CPU times).

    PYTHONPATH=<tree>/src python benchmarks/study_overhead.py [--runs 40] [--expand 4000]

``--expand N`` also times the expansion of an N-run seed sweep of 20-s runs (``expand``: every
run's scenario built and written back to the canonical dict its run id hashes), which a study
does before its first run.

Run it for two trees one after the other to compare them.
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=40, help="paired runs (2 to 1000)")
    parser.add_argument("--expand", type=int, default=0,
                        help="also time expanding a seed sweep of this many runs (0 to 100,000)")
    args = parser.parse_args()
    if not 2 <= args.runs <= 1000:
        parser.error(f"--runs {args.runs}: expected 2 to 1000")
    if not 0 <= args.expand <= 100_000:
        parser.error(f"--expand {args.expand}: expected 0 to 100,000")

    import trailersim
    from trailersim.batch import study_from_dict
    from trailersim.batch.engines import run_one
    from trailersim.batch.study import expand
    from trailersim.files.scenario import scenario_from_dict

    specs = expand(study_from_dict({"name": "overhead", "base": {}, "sweep": {
        "mode": "grid", "axis": [{"field": "seed", "values": list(range(args.runs + 1))}]}}))
    run_one(specs[0])  # compilation cache, reference cache
    sim, one = [], []
    for spec in specs[1:]:
        scenario = scenario_from_dict(spec.scenario)
        c0 = time.process_time()
        trailersim.simulate(scenario)
        sim.append(time.process_time() - c0)
        c0 = time.process_time()
        run_one(spec)
        one.append(time.process_time() - c0)
    sim, one = np.array(sim), np.array(one)
    print(f"{trailersim.__file__}: load {os.getloadavg()[0]:.1f}; simulate "
          f"{np.median(sim) * 1e3:.1f} ms, run_one {np.median(one) * 1e3:.1f} ms, beyond the "
          f"simulation {np.median(one - sim) * 1e3:.1f} ms ({np.median(one / sim):.2f}x), "
          f"median of {args.runs} pairs")
    if args.expand:
        study = study_from_dict({"name": "expansion", "base": {"duration": 20.0}, "sweep": {
            "mode": "grid", "axis": [{"field": "seed", "values": list(range(args.expand))}]}})
        c0 = time.process_time()
        expand(study)
        cpu = time.process_time() - c0
        print(f"expanding {args.expand} runs: {cpu:.2f} s CPU ({cpu / args.expand * 1e3:.2f} ms "
              "a run)")


if __name__ == "__main__":
    main()
