"""Regenerate the pictures of trains (a tractor with three carts) from the installed package.

    python docs/make_train_images.py

Runs the paper's experiment on the lotus (Section 6, docs/model.md §13 for the train) with three
actively articulated carts and with three passive ones (the exact same-path planner, 80 s each,
about a minute in all on the generic loop) and writes

- docs/images/train_lotus.png: both trains' paths, every cart's axle point K_i beside its
  reference (``plotting.plot_trajectory``);
- docs/images/train_swept.png: the envelope each body swept after the transient (20 s on,
  ``swept_path(res, start=20)``), one colour per body, with the band width of the tractor and
  its first i carts (``SweptPath.band_width``) per cart.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import trailersim as ts  # noqa: E402
from trailersim.plotting import plot_trajectory  # noqa: E402

HERE = Path(__file__).parent
TRAILERS = 3
TRANSIENT = 20.0  # [s], the metrics' transient
DPI = 100


def _runs() -> dict:
    return {v: ts.simulate(ts.Scenario.paper(vehicle=v, trailers=TRAILERS, planner="exact"))
            for v in ("passive", "active")}


def _rings(geom):
    for poly in getattr(geom, "geoms", [geom]):
        if not poly.is_empty and poly.geom_type == "Polygon":
            yield np.asarray(poly.exterior.coords)
            for hole in poly.interiors:
                yield np.asarray(hole.coords)


def lotus(runs: dict) -> Path:
    fig, axes = plt.subplots(1, 2, figsize=(11, 5.6), layout="constrained")
    for ax, (vehicle, res) in zip(axes, runs.items()):
        carts = res.metrics(swept=False)["carts"]
        off = ", ".join(f"{100 * c['off_tracking_m']:.1f}" for c in carts)
        plot_trajectory(res, ax=ax, swept=None, title=(
            f"{vehicle} train\noff-tracking of K1…K{TRAILERS} after {TRANSIENT:g} s: {off} cm"))
    fig.suptitle(f"The lotus of Section 6 with {TRAILERS} carts (planner 'exact')")
    return _save(fig, "train_lotus.png")


def swept(runs: dict) -> Path:
    fig, axes = plt.subplots(1, 2, figsize=(11, 5.6), layout="constrained")
    for ax, (vehicle, res) in zip(axes, runs.items()):
        sp = ts.swept_path(res, start=TRANSIENT)
        colors = ["tab:red", *plt.get_cmap("viridis")(np.linspace(0.0, 0.8, TRAILERS))]
        for i, (body, color) in enumerate(zip(sp.bodies, colors)):
            label = f"cart {i} ({body})" if i else body
            for r in _rings(sp.outlines[body]):
                ax.fill(r[:, 0], r[:, 1], color=color, alpha=0.35, lw=0, label=label)
                label = None
        path = sp.reference[0]
        ax.plot(path[:, 0], path[:, 1], color="k", ls="-.", lw=0.8, label="reference path of P")
        widths = [sp.band_width(sp.bodies[:i + 1]).value for i in range(len(sp.bodies))]
        ax.set_title(f"{vehicle} train\nband width with its first 1…{TRAILERS} carts: "
                     + ", ".join(f"{100 * w:.1f}" for w in widths[1:]) + " cm")
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper right", fontsize=8)
    fig.suptitle(f"Envelope each body swept after the transient ({TRANSIENT:g} s on)")
    return _save(fig, "train_swept.png")


def _save(fig, name: str) -> Path:
    out = HERE / "images" / name
    out.parent.mkdir(exist_ok=True)
    fig.savefig(out, dpi=DPI)
    plt.close(fig)
    print(out)
    return out


if __name__ == "__main__":
    runs = _runs()
    lotus(runs)
    swept(runs)
