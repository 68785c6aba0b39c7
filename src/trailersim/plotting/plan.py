"""The figure of a plan: the site, P's route with its gears, the bodies at intervals, the start
and the goal. Data in (nothing of the planner is imported), figure out."""

from __future__ import annotations

import numpy as np

from trailersim.plotting.figures import plot_site

__all__ = ["plot_plan", "write_plan_figure"]


def plot_plan(site, route_xy, gears, outlines, start, goal, title: str = "", ax=None,
              executed_xy=None):
    """Draw a plan.

    Parameters
    ----------
    site : Site or None
    route_xy : ndarray, shape (n, 2)
        P along the route [m].
    gears : ndarray, shape (n,)
        +1 forwards, −1 reverse, at those points (forward legs solid, reverse dashed).
    outlines : dict of str to ndarray, shape (k, 4, 2)
        The outlines placed at k configurations along the route (world frame) [m].
    start, goal : array_like, shape (3,)
        ``[x, y, phi]`` [m, m, rad], drawn as arrows.
    executed_xy : ndarray, shape (m, 2), optional
        P of a closed-loop run of the plan, drawn over the route.

    Returns
    -------
    matplotlib.figure.Figure
    """
    import matplotlib.pyplot as plt
    from matplotlib.collections import PolyCollection

    if ax is None:
        fig, ax = plt.subplots(figsize=(8, 5))
    else:
        fig = ax.figure
    if site is not None:
        plot_site(ax, site)
    polys = [p for arr in outlines.values() for p in np.asarray(arr)]
    if polys:
        ax.add_collection(PolyCollection(polys, facecolor="none", edgecolor="tab:gray", lw=0.5,
                                         alpha=0.8, zorder=2))
    xy, g = np.asarray(route_xy), np.asarray(gears)
    for sign, style, label in ((1.0, "-", "route, forwards"), (-1.0, "--", "route, reverse")):
        y = np.where(g[:, None] == sign, xy, np.nan)
        if np.isfinite(y).any():
            ax.plot(y[:, 0], y[:, 1], style, color="tab:red", lw=1.3, label=label, zorder=3)
    if executed_xy is not None:
        e = np.asarray(executed_xy)
        ax.plot(e[:, 0], e[:, 1], ":", color="k", lw=1.0, label="executed (P)", zorder=4)
    for pose, color, label in ((start, "tab:green", "start"), (goal, "tab:blue", "goal")):
        x, y, phi = (float(v) for v in pose[:3])
        ax.annotate("", xy=(x + 0.2 * np.cos(phi), y + 0.2 * np.sin(phi)), xytext=(x, y),
                    arrowprops={"arrowstyle": "->", "color": color, "lw": 1.5}, zorder=5)
        ax.plot([x], [y], "o", color=color, ms=4, label=label, zorder=5)
    ax.set_aspect("equal")
    ax.autoscale_view()
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    if title:
        ax.set_title(title)
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7, borderaxespad=0.0)
    fig.tight_layout()
    return fig


def write_plan_figure(path, *args, dpi: int = 110, **kwargs):
    """:func:`plot_plan` written to the PNG file ``path`` (atomically) and closed; returns the
    path."""
    import io

    import matplotlib.pyplot as plt

    from trailersim._atomic import atomic_write_bytes

    fig = plot_plan(*args, **kwargs)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    plt.close(fig)
    return atomic_write_bytes(path, buf.getvalue())
