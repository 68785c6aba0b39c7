"""Everything trailersim draws — the only package importing matplotlib, and only inside its
functions, so importing trailersim never pulls it in.

- :mod:`trailersim.plotting.figures`: figures of a run, of the paper's experiment (Figs. 5–12), of
  a study and of the robustness grid; sites and swept-path envelopes;
- :mod:`trailersim.plotting.animation`: animations of runs (MP4 and GIF).

Every figure function takes an optional ``ax`` (or creates its own figure), returns the figure,
and never calls ``plt.show()``.
"""

from __future__ import annotations

from trailersim.plotting import figures as _figures

__all__ = list(_figures.__all__)


def __getattr__(name: str):
    # the figure functions live in plotting.figures; plotting.plot_trajectory is the same object
    if name in _figures.__all__:
        return getattr(_figures, name)
    raise AttributeError(f"module 'trailersim.plotting' has no attribute {name!r}")
