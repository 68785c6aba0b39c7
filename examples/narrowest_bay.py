"""The narrowest bay each vehicle can plan into *and* execute, active against passive, and the
narrowest aisle it can do so from.

For each vehicle and each way in (nose first, or trailer first in reverse), a sweep over bay
widths: a bay 1.2 m deep between two racks, opening on an aisle of 1.3 m; the vehicle starts in
the aisle heading east, 1.5 m before the bay, 0.7 m from the bay's side of the aisle. A width is
*passed* when the plan is ``ok`` within the time limit and its closed-loop run
(``Plan.execute``) ends ``ok`` with the bodies at least 1 cm from the site and P within 5 cm and
5 deg of the goal. With ``--aisle A`` the bay widths are swept off an aisle ``A`` metres wide
instead of 1.3 m; with ``--aisles`` the sweep is over the aisle's width instead, the bay
``--bay`` wide. The start is as far across the aisle as at 1.3 m, in proportion. Each row gives
the lattice that planned it (the plan's ``mode``, docs/planning.md §2: the active vehicle
searches its tractor's and its trailer's lattices side by side).

    python examples/narrowest_bay.py                       # 0.16 ... 0.60 m in 0.02 m steps
    python examples/narrowest_bay.py --widths 0.2 0.3 0.4 --time-limit 5 --csv bays.csv
    python examples/narrowest_bay.py --widths 0.16 0.17 0.18 0.20 --aisle 0.8
    python examples/narrowest_bay.py --aisles 1.3 1.1 0.9 0.8 0.7 --bay 0.25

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


def bay_site(width: float, aisle: float = 1.3) -> Site:
    """The aisle (y from -0.3 to -0.3 + ``aisle`` m) and a bay of ``width`` centred on
    x = 1.5 m."""
    x0, x1, yb = 1.5 - width / 2, 1.5 + width / 2, -0.3 - DEPTH
    top = -0.3 + aisle

    def box(name, kind, a, b, c, d):
        return {"name": name, "kind": kind, "polygon": [[a, b], [c, b], [c, d], [a, d]]}

    return Site(obstacles=[
        box("back wall", "wall", -1.0, yb - 0.1, 4.0, yb),
        box("aisle wall", "wall", -1.0, top, 4.0, top + 0.1),
        box("rack A", "rack", -1.0, yb, x0, -0.3),
        box("rack B", "rack", x1, yb, 4.0, -0.3),
        box("west wall", "wall", -1.1, yb - 0.1, -1.0, top + 0.1),
        box("east wall", "wall", 4.0, yb - 0.1, 4.1, top + 0.1),
    ], margin=MARGIN)


GOALS = {"forward": [1.5, -1.0, -math.pi / 2],   # nose first: P 0.7 m in, facing in
         "reverse": [1.5, -0.7, math.pi / 2]}    # trailer first: P 0.4 m in, facing out


def attempt(vehicle: str, way: str, width: float, time_limit: float,
            aisle: float = 1.3) -> dict:
    sc = ts.Scenario(vehicle=vehicle, site=bay_site(width, aisle))
    start = [0.0, -0.3 + 0.7 * aisle / 1.3, 0.0]  # 0.7 m from the bay side at 1.3 m
    try:
        plan = ts.plan(sc, start=start, goal=GOALS[way], time_limit=time_limit)
    except SettingsError:  # the goal itself keeps less than the margin: too narrow to stand in
        return {"vehicle": vehicle, "way": way, "width_m": width, "aisle_m": aisle,
                "plan": "refused", "lattice": "",
                "planning_time_s": 0.0, "cusps": 0, "planned_clearance_m": math.nan,
                "executed": "", "final_position_error_m": math.nan,
                "final_heading_error_deg": math.nan, "executed_clearance_m": math.nan,
                "passed": False}
    row = {"vehicle": vehicle, "way": way, "width_m": width, "aisle_m": aisle,
           "plan": plan.status, "lattice": plan.mode if plan.status == "ok" else "",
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
    ap.add_argument("--aisles", type=float, nargs="+", default=None,
                    help="sweep the aisle's width [m] instead, the bay --bay wide")
    ap.add_argument("--bay", type=float, default=0.25, help="the bay's width with --aisles [m]")
    ap.add_argument("--aisle", type=float, default=1.3,
                    help="the aisle's width while the bay widths are swept [m]")
    ap.add_argument("--time-limit", type=float, default=10.0)
    ap.add_argument("--csv", default=None, help="also write every row here")
    args = ap.parse_args()
    key = "aisle_m" if args.aisles else "width_m"
    cases = ([(args.bay, a) for a in args.aisles] if args.aisles
             else [(w, args.aisle) for w in args.widths])
    rows = []
    for vehicle in ("active", "passive"):
        for way in ("forward", "reverse"):
            for width, aisle in cases:
                row = attempt(vehicle, way, width, args.time_limit, aisle)
                rows.append(row)
                print(f"{vehicle:8s} {way:8s} bay {width:5.2f} m aisle {aisle:4.2f} m  plan "
                      f"{row['plan']:8s} {row['planning_time_s']:6.2f} s  "
                      f"{row['lattice'] or '-':8s} executed "
                      f"{row['executed'] or '-':10s} passed {row['passed']}", flush=True)
    what = "aisle" if args.aisles else "bay"
    print(f"\nnarrowest {what} passed (plan and execution):")
    values = [r[key] for r in rows]
    for vehicle in ("active", "passive"):
        for way in ("forward", "reverse"):
            ok = [r for r in rows
                  if r["vehicle"] == vehicle and r["way"] == way and r["passed"]]
            best = min(ok, key=lambda r: r[key]) if ok else None
            print(f"  {vehicle:8s} {way:8s} {best[key]:.2f} m ({best['lattice']} lattice)"
                  if ok else
                  f"  {vehicle:8s} {way:8s} none of {min(values):.2f}-{max(values):.2f} m")
    if args.csv:
        with open(args.csv, "w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=list(rows[0]))
            w.writeheader()
            w.writerows(rows)


if __name__ == "__main__":
    main()
