"""The narrowest aisle with a 90° turn that each vehicle/controller passes (docs/corridors.md §5).

The aisle of examples/aisle_90.toml (a straight leg, a left turn of the route on a 0.5 m arc, a
straight leg; an outer wall and an inner rack with a square corner) is rebuilt for every width
of a sweep; a width is *passed* when the run completes (no collision) with clearance >= 2 cm at
every recorded step (``site.min_clearance_m``, the conflict margin). Run::

    PYTHONPATH=src python examples/narrowest_aisle.py            # widths 0.30 ... 0.60 m
    PYTHONPATH=src python examples/narrowest_aisle.py 0.30 0.60 0.02
"""

from __future__ import annotations

import math
import sys

import trailersim as ts
from trailersim.clearance import site_clearance
from trailersim.files.scenario import scenario_from_dict

R, L1, L2, WALL = 0.5, 1.5, 1.5, 0.1  # turn radius of the route, leg lengths, wall thickness [m]
REQUIRED = 0.02  # clearance a pass needs at every instant [m]
CASES = (("passive", "paper"), ("active", "paper"), ("active", "corridor"))


def aisle(width: float, vehicle: str, controller: str) -> ts.Scenario:
    """The 90° aisle of ``width`` [m] as a scenario (the layout of examples/aisle_90.toml)."""
    xc, h = L1 + R, width / 2
    arc = [[L1 + R * math.cos(math.radians(a)), R + R * math.sin(math.radians(a))]
           for a in (-75, -60, -45, -30, -15)]
    points = [[0.0, 0.0], [0.75, 0.0], [L1, 0.0], *arc, [xc, R], [xc, R + 0.75], [xc, R + L2]]
    top = R + L2 + 1.0
    outer = [[-1.0, -h - WALL], [xc + h + WALL, -h - WALL], [xc + h + WALL, top], [xc + h, top],
             [xc + h, -h], [-1.0, -h]]
    inner = [[-1.0, h], [xc - h, h], [xc - h, top], [-1.0, top]]
    return scenario_from_dict({
        "vehicle": vehicle, "planner": "exact", "duration": "path",
        "initial_error": [0.0, 0.0, 0.0, 0.0],
        "path": {"kind": "waypoints", "points": points, "speed": 0.2},
        "disturbance": [{"kind": "none"}],
        "controller": {"kind": controller},
        "site": {"margin": REQUIRED, "obstacles": [
            {"name": "outer wall", "kind": "wall", "polygon": outer},
            {"name": "inner rack", "kind": "rack", "polygon": inner}]},
    })


def run(width: float, vehicle: str, controller: str) -> tuple[bool, str, float]:
    """(passed, status, minimum clearance [m]) of one width."""
    sc = aisle(width, vehicle, controller)
    res = ts.simulate(sc)  # the controller scenario.controller names
    clear = site_clearance(res, sc.site).min_clearance
    return res.status == "ok" and clear >= REQUIRED, res.status, clear


def main(lo: float = 0.30, hi: float = 0.60, step: float = 0.02) -> None:
    widths = [round(lo + i * step, 4) for i in range(int(round((hi - lo) / step)) + 1)]
    print(f"{'vehicle':8} {'controller':10} {'narrowest [m]':>13}   width: status, clearance")
    for vehicle, controller in CASES:
        rows, narrowest = [], None
        for w in widths:
            ok, status, clear = run(w, vehicle, controller)
            rows.append(f"{w:.2f}: {status} {clear * 100:.1f} cm")
            if ok and narrowest is None:
                narrowest = w
        best = f"{narrowest:.2f}" if narrowest is not None else f"> {hi:.2f}"
        print(f"{vehicle:8} {controller:10} {best:>13}   " + "; ".join(rows), flush=True)


if __name__ == "__main__":
    main(*(float(a) for a in sys.argv[1:4]))
