"""The narrowest bay each vehicle can plan into *and* execute, active against passive.

For each vehicle and each way in (nose first, or trailer first in reverse), a sweep over bay
widths: a bay 1.2 m deep between two racks, opening on a 1.3 m aisle; the vehicle starts in the
aisle heading east, 1.5 m before the bay. A width is *passed* when the plan is ``ok`` within
the time limit and its closed-loop run (``Plan.execute``) ends ``ok`` with the bodies at least
1 cm from the site and P within 5 cm and 5 deg of the goal.

    python examples/narrowest_bay.py                       # 0.16 ... 0.60 m in 0.02 m steps
    python examples/narrowest_bay.py --widths 0.2 0.3 0.4 --time-limit 5 --csv bays.csv

The numbers of docs/planning.md come from here.
"""

from __future__ import annotations

import argparse
import csv
import math

import numpy as np

import trailersim as ts
from trailersim.errors import SettingsError
from trailersim.geometry.site import Site

DEPTH = 1.2      # [m] of bay behind its mouth at y = -0.3
MARGIN = 0.01    # [m]


def bay_site(width: float) -> Site:
    """The aisle (y from -0.3 to 1.0 m) and a bay of ``width`` centred on x = 1.5 m."""
    x0, x1, yb = 1.5 - width / 2, 1.5 + width / 2, -0.3 - DEPTH

    def box(name, kind, a, b, c, d):
        return {"name": name, "kind": kind, "polygon": [[a, b], [c, b], [c, d], [a, d]]}

    return Site(obstacles=[
        box("back wall", "wall", -1.0, yb - 0.1, 4.0, yb),
        box("aisle wall", "wall", -1.0, 1.0, 4.0, 1.1),
        box("rack A", "rack", -1.0, yb, x0, -0.3),
        box("rack B", "rack", x1, yb, 4.0, -0.3),
        box("west wall", "wall", -1.1, yb - 0.1, -1.0, 1.1),
        box("east wall", "wall", 4.0, yb - 0.1, 4.1, 1.1),
    ], margin=MARGIN)


GOALS = {"forward": [1.5, -1.0, -math.pi / 2],   # nose first: P 0.7 m in, facing in
         "reverse": [1.5, -0.7, math.pi / 2]}    # trailer first: P 0.4 m in, facing out


def attempt(vehicle: str, way: str, width: float, time_limit: float) -> dict:
    sc = ts.Scenario(vehicle=vehicle, site=bay_site(width))
    try:
        plan = ts.plan(sc, start=[0.0, 0.4, 0.0], goal=GOALS[way], time_limit=time_limit)
    except SettingsError:  # the goal itself keeps less than the margin: too narrow to stand in
        return {"vehicle": vehicle, "way": way, "width_m": width, "plan": "refused",
                "planning_time_s": 0.0, "cusps": 0, "planned_clearance_m": math.nan,
                "executed": "", "final_position_error_m": math.nan,
                "final_heading_error_deg": math.nan, "executed_clearance_m": math.nan,
                "passed": False}
    row = {"vehicle": vehicle, "way": way, "width_m": width, "plan": plan.status,
           "planning_time_s": round(plan.planning_time_s, 3), "cusps": plan.cusps,
           "planned_clearance_m": plan.min_clearance_m, "executed": "",
           "final_position_error_m": math.nan, "final_heading_error_deg": math.nan,
           "executed_clearance_m": math.nan, "passed": False}
    if plan.status == "ok":
        ran = plan.execute()
        row.update(executed=ran.status, final_position_error_m=ran.final_position_error_m,
                   final_heading_error_deg=math.degrees(ran.final_heading_error_rad),
                   executed_clearance_m=ran.min_clearance_m)
        row["passed"] = bool(ran.status == "ok" and ran.min_clearance_m >= 0.01
                             and ran.final_position_error_m <= 0.05
                             and abs(ran.final_heading_error_rad) <= math.radians(5))
    return row


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--widths", type=float, nargs="+",
                    default=[round(w, 2) for w in np.arange(0.16, 0.601, 0.02)])
    ap.add_argument("--time-limit", type=float, default=10.0)
    ap.add_argument("--csv", default=None, help="also write every row here")
    args = ap.parse_args()
    rows = []
    for vehicle in ("active", "passive"):
        for way in ("forward", "reverse"):
            for width in args.widths:
                row = attempt(vehicle, way, width, args.time_limit)
                rows.append(row)
                print(f"{vehicle:8s} {way:8s} {width:5.2f} m  plan {row['plan']:8s} "
                      f"{row['planning_time_s']:6.2f} s  executed {row['executed'] or '-':10s} "
                      f"passed {row['passed']}", flush=True)
    print("\nnarrowest bay passed (plan and execution):")
    for vehicle in ("active", "passive"):
        for way in ("forward", "reverse"):
            ok = [r["width_m"] for r in rows
                  if r["vehicle"] == vehicle and r["way"] == way and r["passed"]]
            print(f"  {vehicle:8s} {way:8s} {min(ok):.2f} m" if ok else
                  f"  {vehicle:8s} {way:8s} none of {min(args.widths):.2f}-"
                  f"{max(args.widths):.2f} m")
    if args.csv:
        with open(args.csv, "w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=list(rows[0]))
            w.writeheader()
            w.writerows(rows)


if __name__ == "__main__":
    main()
