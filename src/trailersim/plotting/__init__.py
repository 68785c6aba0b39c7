"""Everything trailersim draws — the only package importing matplotlib, and only inside its
functions, so importing trailersim never pulls it in.

- :mod:`trailersim.plotting.figures`: figures of a run, of the paper's experiment (Figs. 5–12), of
  a study and of the robustness grid; sites and swept-path envelopes;
- :mod:`trailersim.plotting.animation`: animations of runs (MP4 and GIF).

Every figure function takes an optional ``ax`` (or creates its own figure), returns the figure,
and never calls ``plt.show()``.
"""

from __future__ import annotations

from trailersim.plotting.figures import (
    PAPER_FIGURES,
    paper_figures,
    plot_errors,
    plot_hitch_angle,
    plot_result,
    plot_site,
    plot_study,
    plot_summary,
    plot_swept,
    plot_torques,
    plot_trajectory,
    plot_velocity_errors,
    run_figures,
)

__all__ = [
    "plot_trajectory",
    "plot_site",
    "plot_swept",
    "plot_errors",
    "plot_velocity_errors",
    "plot_hitch_angle",
    "plot_torques",
    "plot_result",
    "paper_figures",
    "run_figures",
    "plot_study",
    "plot_summary",
    "PAPER_FIGURES",
]
