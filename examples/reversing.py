"""Forwards and backwards, active and passive: the comparison table of docs/reversing.md.

The paper's experiment (the lotus of eq. 46, 80 s, the initial error of Section 6, eq. 47
unknown to the controller) driven forwards and in reverse gear (``Lotus().backwards()``), by the
active vehicle under the paper's cascade, and by the passive vehicle under the paper's cascade and
under the reversing cascade of Evestedt, Ljungqvist and Axehill (2016), ``ts.HitchCascade``.

    python examples/reversing.py            # about 40 s: the HitchCascade runs in the generic loop

Measured after the transient (20 s, ``result.metrics()``): the largest trailer offset from the
path of P and the swept-path width (both in cm); the hitch angle over the whole run.
"""

from __future__ import annotations

import math

import numpy as np

import trailersim as ts

#: The initial error of Section 6 placed on the same side of the path, relative to the motion, in
#: reverse gear: the reference frame's x axis points against the motion there, so ex and ey
#: change sign (the heading error keeps its sign: it still turns the vehicle towards the path).
MIRRORED = (0.4, 0.2, math.pi / 5, math.pi / 20)

RUNS = [
    ("active", "forward", "paper"),
    ("active", "reverse", "paper"),
    ("active", "reverse, mirrored qe(0)", "paper"),
    ("passive", "forward", "paper"),
    ("passive", "reverse", "paper"),
    ("passive", "forward", "HitchCascade"),
    ("passive", "reverse", "HitchCascade"),
]


def main() -> None:
    print(f"{'vehicle':8} {'gear':23} {'controller':13} {'status':>10} {'end [s]':>8} "
          f"{'er (IAE)':>9} {'trailer off. [cm]':>18} {'swept [cm]':>11} {'max |hitch| [deg]':>18}")
    for vehicle, gear, name in RUNS:
        path = ts.paths.Lotus() if gear == "forward" else ts.paths.Lotus().backwards()
        sc = ts.Scenario.paper(vehicle=vehicle, path=path)
        if "mirrored" in gear:
            sc = sc.replace(initial_error=MIRRORED)
        res = ts.simulate(sc, controller=ts.HitchCascade() if name == "HitchCascade" else None)
        m = res.metrics()
        hitch = np.degrees(np.abs(res.model.hitch_angle(res.q))).max()
        print(f"{vehicle:8} {gear:23} {name:13} {res.status:>10} {res.t[-1]:8.2f} "
              f"{m['iae']['er']:9.2f} {100 * m['max_trailer_offset_m']:18.2f} "
              f"{100 * m['swept_path_width_m']:11.2f} {hitch:18.1f}")


if __name__ == "__main__":
    main()
