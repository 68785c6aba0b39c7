"""The narrowest aisle with a 90° turn that each vehicle/controller passes (docs/corridors.md §5).

The aisle of examples/aisle_90.toml (a straight leg, a left turn of the route on a 0.5 m arc, a
straight leg; an outer wall and an inner rack with a square corner) is rebuilt for every width
of a sweep; a width is *passed* when the run completes (no collision) with clearance >= 2 cm at
every recorded step (``site.min_clearance_m``, the conflict margin). Run::

    python examples/narrowest_aisle.py            # widths 0.30 ... 0.64 m
    python examples/narrowest_aisle.py 0.30 0.64 0.02
"""

from __future__ import annotations

import sys

import trailersim as ts
from trailersim.analysis.clearance import site_clearance
from trailersim.experiments.aisles import REQUIRED_CLEARANCE, aisle_90

REQUIRED = REQUIRED_CLEARANCE
CASES = (("passive", "paper"), ("active", "paper"), ("active", "corridor"))


def run(width: float, vehicle: str, controller: str) -> tuple[bool, str, float]:
    """(passed, status, minimum clearance [m]) of one width."""
    sc = aisle_90(width, vehicle, controller)
    res = ts.simulate(sc)  # the controller scenario.controller names
    clear = site_clearance(res, sc.site).min_clearance
    return res.status == "ok" and clear >= REQUIRED, res.status, clear


def main(lo: float = 0.30, hi: float = 0.64, step: float = 0.02) -> None:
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
