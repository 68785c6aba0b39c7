"""A path driven in reverse gear: :class:`Reversed` (``path.backwards()``).

P moves along the same points, in the same order and at the same times as on the wrapped path;
only the vehicle's heading is turned round, so that it points against the motion of P
(``direction(t) = -1``). The reference planner then gives ``v_r = -|dP/dt|`` and
``phi_r = atan2(dP/dt) + pi``, and the trailer leads along the motion (docs/reversing.md,
docs/model.md §4).
"""

from __future__ import annotations

import dataclasses

import numpy as np
from numpy.typing import ArrayLike

from trailersim.errors import PathError
from trailersim.paths.base import Path

__all__ = ["Reversed"]


@dataclasses.dataclass(frozen=True)
class Reversed(Path):
    """``path`` driven backwards: same points, same times, heading against the motion.

    Parameters
    ----------
    path : Path
        The path of P driven forwards (any object with ``evaluate`` and ``duration``). Reversing
        a :class:`Reversed` gives back its forward path (``path.backwards().backwards()`` is
        ``path``); a path with its own ``direction`` is refused (it is reversed where it says).

    Examples
    --------
    >>> from trailersim.paths import Circle
    >>> back = Circle(radius=1.0, speed=0.1).backwards()
    >>> float(back.direction(0.0)), back.position(0.0).tolist() == back.path.position(0.0).tolist()
    (-1.0, True)
    """

    path: Path

    def __post_init__(self) -> None:
        if not callable(getattr(self.path, "evaluate", None)):
            raise PathError(
                f"Reversed.path = {self.path!r} is invalid: give a path of trailersim.paths "
                "(an object with evaluate(t))")
        if callable(getattr(self.path, "direction", None)):
            raise PathError(
                f"Reversed.path = {self.path!r} is invalid: it has its own direction(t); "
                "set the direction on its segments instead of reversing the whole path")

    @property
    def duration(self) -> float | None:
        """The wrapped path's duration [s] (None when unbounded)."""
        return getattr(self.path, "duration", None)

    def evaluate(self, t: ArrayLike) -> np.ndarray:
        """Position of P and its time derivatives 0..4, those of the wrapped path."""
        return self.path.evaluate(t)

    def direction(self, t: ArrayLike) -> np.ndarray:
        """−1.0 at every time (reverse gear), shape ``np.shape(t)``."""
        return np.full(np.shape(t), -1.0)

    def backwards(self) -> Path:
        """The wrapped path, driven forwards again."""
        return self.path

    def describe(self) -> str:
        inner = getattr(self.path, "describe", None)
        return f"{inner() if callable(inner) else repr(self.path)}, driven in reverse"
