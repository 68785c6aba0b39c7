"""Forward and reverse gear from the same start: which of the two makes the reversed circle worse.

The active vehicle under the paper's cascade (eq. 47 unknown to it, seed 0) on two paths, each
driven forwards and in reverse gear (``path.backwards()``), each from two starts:

- ``paper``: qe(0) = [−0.4, −0.2, π/5, π/20] (Section 6), in the frame of the reference heading
  (eq. 17). In reverse gear that heading points against the motion, so the same four numbers put
  the vehicle ahead of its reference along the motion, on the other side of the path and heading
  away from it;
- ``mirrored``: qe(0) = [0.4, 0.2, π/5, π/20], the mirror image (ex, ey → −ex, −ey) that puts it
  where ``paper`` puts it in the other gear (docs/model.md §10.9).

Circle: R = 1.2 m at 0.12 m/s, one lap (62.8 s); the largest distance of P and of K from the
circle over the last 15 s [mm]. Lotus: eq. 46, 80 s; ``result.metrics()``'s
``max_tractor_offset_m`` and ``max_trailer_offset_m`` (from the path of P, after 20 s) [cm].

    python examples/reverse_symmetry.py     # about 5 s

Each row's ratio is against forward gear from the paper's start on the same path. Reverse gear
from the mirrored start is within a few per cent of forward from the paper's start, and forward
from the mirrored start is as far off as reverse from the paper's start: the start, not the gear,
makes the difference (docs/reversing.md, "Forward and reverse from the same start").
"""

from __future__ import annotations

import math

import numpy as np

import trailersim as ts

PAPER = (-0.4, -0.2, math.pi / 5, math.pi / 20)
MIRRORED = (0.4, 0.2, math.pi / 5, math.pi / 20)
RUNS = [("forward", "paper"), ("reverse", "paper"), ("reverse", "mirrored"),
        ("forward", "mirrored")]
R, SPEED, LAST = 1.2, 0.12, 15.0


def circle_offsets(gear: str, start: str) -> tuple[float, float]:
    """Largest |distance from the circle| of P and K over the last 15 s of one lap [m]."""
    path = ts.paths.Circle(radius=R, speed=SPEED)
    path = path.backwards() if gear == "reverse" else path
    res = ts.simulate(ts.Scenario.paper(path=path, duration=path.duration,
                                        initial_error=PAPER if start == "paper" else MIRRORED))
    assert res.status == "ok", res.message
    late = res.t > res.t[-1] - LAST
    p = np.abs(np.hypot(*res.q[late, :2].T) - R).max()
    k = np.abs(np.hypot(*res.trailer[late].T) - R).max()
    return float(p), float(k)


def lotus_offsets(gear: str, start: str) -> tuple[float, float]:
    """``max_tractor_offset_m`` and ``max_trailer_offset_m`` of the lotus run [m]."""
    path = ts.paths.Lotus()
    path = path.backwards() if gear == "reverse" else path
    res = ts.simulate(ts.Scenario.paper(path=path,
                                        initial_error=PAPER if start == "paper" else MIRRORED))
    assert res.status == "ok", res.message
    m = res.metrics()
    return m["max_tractor_offset_m"], m["max_trailer_offset_m"]


def main() -> None:
    for name, run, unit, scale in (("circle R = 1.2 m, last 15 s", circle_offsets, "mm", 1e3),
                                   ("lotus, after 20 s", lotus_offsets, "cm", 1e2)):
        rows = [(gear, start, *run(gear, start)) for gear, start in RUNS]
        p0, k0 = rows[0][2], rows[0][3]
        print(f"\n{name}")
        print(f"{'gear':8s} {'start':9s} {'P [' + unit + ']':>8s} {'K [' + unit + ']':>8s}"
              f" {'P / fwd':>8s} {'K / fwd':>8s}")
        for gear, start, p, k in rows:
            print(f"{gear:8s} {start:9s} {scale * p:8.2f} {scale * k:8.2f} {p / p0:8.2f}"
                  f" {k / k0:8.2f}")


if __name__ == "__main__":
    main()
