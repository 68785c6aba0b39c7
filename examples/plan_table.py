"""Every ``examples/plan_*.toml`` planned and executed for the active and the passive vehicle:
the measured tables of docs/planning.md.

    python examples/plan_table.py                 # two to three minutes on the 2-core machine
    python examples/plan_table.py --smooth        # with the smoothing step (CasADi)
    python examples/plan_table.py --time-limit 5

Each plan runs in this one process, so the first pays the one-off costs (the compiled kernels
loaded from numba's cache, the corner shapes); the table gives every call's own wall time. The
lattice column is the plan's ``mode`` (docs/planning.md §2); a plan that is not ``ok`` says how
many states its search expanded, and ``no_path`` means that every state the lattice reaches
was expanded.
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import statistics
from pathlib import Path

import trailersim as ts
from trailersim.files.plan import load_plan_file
from trailersim.model import with_trailers

EXAMPLES = Path(__file__).resolve().parent


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--time-limit", type=float, default=None,
                    help="override the files' time_limit [s]")
    ap.add_argument("--smooth", action="store_true", help="plan with the smoothing step")
    args = ap.parse_args()
    files = sorted(EXAMPLES.glob("plan_*.toml"))
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"load average {os.getloadavg()[0]:.2f} at the start")
    length = "length [m] (found → smoothed)" if args.smooth else "length [m]"
    print(f"| problem | vehicle | lattice | plan | time [s] | {length} | cusps | planned "
          "clearance [m] | executed | final error [mm, deg] | executed clearance [m] |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    times: dict[str, list] = {"active": [], "passive": []}
    ok: dict[str, int] = {"active": 0, "passive": 0}
    for path in files:
        scenario, request = load_plan_file(path)
        if args.time_limit is not None:
            request["time_limit"] = args.time_limit
        n = scenario.model.n_trailers
        for vehicle in ("active", "passive"):
            kind = with_trailers(vehicle, n) if n > 1 else vehicle
            plan = ts.plan(scenario.replace(vehicle=kind), **request, smooth=args.smooth)
            times[vehicle].append(plan.planning_time_s)
            cells = [path.stem.removeprefix("plan_"), vehicle + (f" ×{n}" if n > 1 else ""),
                     plan.mode, plan.status, f"{plan.planning_time_s:.2f}"]
            if plan.status == "ok":
                ok[vehicle] += 1
                ran = plan.execute()
                found = plan.stats.get("unsmoothed_length_m")
                size = (f"{found:.2f} → {plan.length_m:.2f}" if found is not None
                        else f"{plan.length_m:.2f}")
                cells += [size, str(plan.cusps), f"{plan.min_clearance_m:.3f}",
                          ran.status, f"{1000 * ran.final_position_error_m:.1f}, "
                          f"{math.degrees(ran.final_heading_error_rad):.2f}",
                          f"{ran.min_clearance_m:.3f}"]
            else:
                cells += [f"– ({plan.stats.get('expanded', 0)} states)"] + ["–"] * 5
            print("| " + " | ".join(cells) + " |", flush=True)
    for vehicle in ("active", "passive"):
        print(f"{vehicle}: {ok[vehicle]} of {len(files)} planned; median planning time "
              f"{statistics.median(times[vehicle]):.2f} s")
    print(f"load average {os.getloadavg()[0]:.2f} at the end")


if __name__ == "__main__":
    main()
