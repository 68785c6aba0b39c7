"""Regenerate the pictures of the README and the docs from the installed package.

    python docs/make_images.py

Writes docs/images/overview.png: the paper's experiment (Section 6), passive vs active
articulation on the lotus path; and docs/images/site_bay.png: the bay of examples/site_bay.toml
with both vehicles, their swept envelopes and conflicts (docs/swept_path.md).
"""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt

from trailersim.experiments.paper import run_paper
from trailersim.plotting import plot_trajectory

HERE = Path(__file__).parent


def main() -> None:
    run = run_paper(seed=0)
    fig, axes = plt.subplots(1, 2, figsize=(11, 5.4), layout="constrained")
    ma, mp = run.metrics["active"], run.metrics["passive"]
    plot_trajectory(run.passive, ax=axes[0], title=(
        f"passive trailer: swept-path width {100 * mp['swept_path_width_m']:.1f} cm"))
    plot_trajectory(run.active, ax=axes[1], title=(
        f"active articulation: swept-path width {100 * ma['swept_path_width_m']:.1f} cm"))
    fig.suptitle("trailersim paper — the lotus path of Liu et al. (2020), Section 6")
    out = HERE / "images" / "overview.png"
    out.parent.mkdir(exist_ok=True)
    fig.savefig(out, dpi=90)
    print(out)


def site_bay() -> None:
    """Both vehicles in the bay of examples/site_bay.toml: envelope, clearance envelope,
    conflicts (docs/swept_path.md)."""
    from trailersim import simulate
    from trailersim.files import load_scenario

    sc = load_scenario(HERE.parent / "examples" / "site_bay.toml")
    fig, axes = plt.subplots(1, 2, figsize=(11, 5.6), layout="constrained")
    for ax, vehicle in zip(axes, ("passive", "active")):
        res = simulate(sc.replace(vehicle=vehicle))
        sp = res.swept_path()
        c = sp.clearance
        plot_trajectory(res, ax=ax, swept=sp, title=(
            f"{vehicle}: {len(c.conflicts)} conflicts, clearance {1000 * c.min_clearance:.0f} mm"))
        ax.set_adjustable("box")
        ax.set_xlim(1.2, 4.2)
        ax.set_ylim(-0.5, 2.7)
    fig.suptitle("examples/site_bay.toml — a left turn into a bay, margin 20 mm")
    out = HERE / "images" / "site_bay.png"
    fig.savefig(out, dpi=90)
    print(out)


if __name__ == "__main__":
    main()
    site_bay()
