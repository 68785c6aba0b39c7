"""The narrow aisle with a 90° turn of docs/corridors.md as a scenario of any width: what
examples/aisle_90.toml holds at 0.36 m, the narrowest-aisle study sweeps and ``trailersim bench``
times the corridor-aware MPC on.

The route runs 1.5 m along x, turns left on a 0.5 m arc and runs 1.5 m along y; the site is an
outer L-shaped wall (0.1 m thick) and an inner rack whose square corner the route passes
``0.5 − √2 (0.5 − width/2)`` m inside the aisle's centre line.
"""

from __future__ import annotations

import math

__all__ = ["aisle_90", "REQUIRED_CLEARANCE"]

R, L1, L2, WALL = 0.5, 1.5, 1.5, 0.1  # turn radius of the route, leg lengths, wall thickness [m]
REQUIRED_CLEARANCE = 0.02  # the site's conflict margin: the clearance a pass needs [m]


def aisle_90(width: float, vehicle: str = "active", controller: str = "corridor"):
    """The 90° aisle ``width`` [m] wide (0 < width < 1) as a :class:`~trailersim.Scenario` with
    ``vehicle`` and the registered ``controller`` kind (the layout of examples/aisle_90.toml)."""
    from trailersim.errors import SettingsError
    from trailersim.files.scenario import scenario_from_dict

    if not (isinstance(width, (int, float)) and 0 < width < 1):
        raise SettingsError(f"aisle_90 width = {width!r} is invalid: give a width in (0, 1) m")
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
        "site": {"margin": REQUIRED_CLEARANCE, "obstacles": [
            {"name": "outer wall", "kind": "wall", "polygon": outer},
            {"name": "inner rack", "kind": "rack", "polygon": inner}]},
    })


