"""Regenerate the pictures of the README and the docs from the installed package.

    python docs/make_images.py

Writes docs/images/overview.png: the paper's experiment (Section 6), passive vs active
articulation on the lotus path.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt

from trailersim.paper import run_paper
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


if __name__ == "__main__":
    main()
