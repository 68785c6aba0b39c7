"""Draw the pictures of docs/routes.md from the installed package (matplotlib only, no runs).

    python docs/make_route_images.py

Writes docs/images/route_corridor.png (a route of lines and arcs against the quintic spline
through the same points, and the corridor the waypoints span) and docs/images/route_docking.png
(the docking route of examples/route_docking.toml: its geometry with the heading, and its speed,
acceleration and direction in time).
"""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from trailersim.files import load_scenario
from trailersim.paths import Route, Waypoints

HERE = Path(__file__).parent
POINTS = [[0.0, 0.0], [2.0, 0.0], [3.0, 1.0], [3.0, 3.0]]


def corridor_figure(out: Path) -> None:
    route = Route(POINTS, speed=0.2, min_radius=0.5, transition_length=0.3)
    spline = Waypoints(POINTS, speed=0.2)
    fig, (ax, axk) = plt.subplots(1, 2, figsize=(11, 5), layout="constrained")
    pts = np.array(POINTS)
    for i in range(1, len(pts) - 1):
        tri = pts[[i - 1, i, i + 1, i - 1]]
        ax.fill(tri[:, 0], tri[:, 1], color="0.9", zorder=0,
                label="corridor (hull of each corner's legs)" if i == 1 else None)
    ax.plot(pts[:, 0], pts[:, 1], "k--", lw=0.8, label="waypoint legs")
    ax.plot(pts[:, 0], pts[:, 1], "ko")
    p = route.position(np.linspace(0, route.duration, 4000))
    q = spline.position(np.linspace(0, spline.duration, 4000))
    ax.plot(q[:, 0], q[:, 1], color="tab:red",
            label=f"Waypoints (quintic): x up to {q[:, 0].max():.2f}, "
                  f"y down to {q[:, 1].min():.2f}")
    ax.plot(p[:, 0], p[:, 1], color="tab:blue", lw=2,
            label=f"Route, min_radius 0.5 m: x up to {p[:, 0].max():.2f}, "
                  f"y down to {p[:, 1].min():.2f}")
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.legend(loc="upper left", fontsize=8)
    ax.set_title("the route stays in the corridor its waypoints span")
    s = np.linspace(0, route.duration, 4000)
    axk.plot(route.arc_length(s), route.curvature(s), color="tab:blue",
             label="Route (transition_length 0.3 m)")
    arcs = Route(POINTS, speed=0.2, min_radius=0.5, transition_length=0.0)
    axk.plot(arcs.arc_length(s), arcs.curvature(s), color="tab:blue", ls=":",
             label="pure line-arc (transition_length 0): jumps")
    d = spline.evaluate(np.linspace(0, spline.duration, 4000))
    k = (d[:, 1, 0] * d[:, 2, 1] - d[:, 1, 1] * d[:, 2, 0]) / np.hypot(*d[:, 1].T) ** 3
    axk.plot(np.linspace(0, spline.length, 4000), k, color="tab:red", label="Waypoints")
    axk.axhline(2.0, color="0.5", lw=0.8, ls="--")
    axk.text(0.05, 2.05, "1 / min_radius", fontsize=8, color="0.4")
    axk.set_xlabel("arc length [m]")
    axk.set_ylabel("curvature [1/m]")
    axk.legend(fontsize=8)
    axk.set_title("curvature: continuous blends into each arc")
    fig.savefig(out, dpi=90)
    plt.close(fig)


def docking_figure(out: Path) -> None:
    route = load_scenario(HERE.parent / "examples" / "route_docking.toml").path
    t = np.linspace(0, route.duration, 6000)
    d = route.evaluate(t)
    fig, (ax, axv) = plt.subplots(1, 2, figsize=(11, 4.8), layout="constrained")
    pts = np.array(route.points)
    ax.plot(pts[:, 0], pts[:, 1], "k--", lw=0.8)
    ax.plot(pts[:, 0], pts[:, 1], "ko")
    rev = route.direction(t) < 0
    ax.plot(*d[~rev, 0].T, color="tab:blue", lw=2, label="forward")
    ax.plot(*d[rev, 0].T, color="tab:orange", lw=2, label="reverse")
    for ti in np.linspace(0, route.duration, 15):
        p, h = route.position(ti), route.heading(ti)
        ax.annotate("", p + 0.5 * np.array([np.cos(h), np.sin(h)]), p,
                    arrowprops={"arrowstyle": "->", "color": "0.3"})
    ax.plot(*route.position(route.stop_times).T, "rs", label="stops (cusp, ends)")
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.legend(loc="lower left", fontsize=8)
    ax.set_title("docking: arrows are the vehicle's heading (continuous)")
    speed = np.hypot(*d[:, 1].T) * route.direction(t)
    accel = np.gradient(np.hypot(*d[:, 1].T), t)
    axv.plot(t, speed, label="signed speed [m/s]")
    axv.plot(t, accel, label="d|v|/dt [m/s²]")
    axv.axhline(route.accel_limit, color="0.5", lw=0.8, ls="--")
    axv.axhline(-route.accel_limit, color="0.5", lw=0.8, ls="--")
    axv.set_xlabel("t [s]")
    axv.legend(fontsize=8)
    axv.set_title(f"to rest at the cusp and the ends, |dv/dt| <= {route.accel_limit:g} m/s²")
    fig.savefig(out, dpi=90)
    plt.close(fig)


def main() -> None:
    (HERE / "images").mkdir(exist_ok=True)
    for name, draw in (("route_corridor", corridor_figure), ("route_docking", docking_figure)):
        out = HERE / "images" / f"{name}.png"
        draw(out)
        print(out)


if __name__ == "__main__":
    main()
