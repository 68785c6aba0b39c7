"""The path protocol of :mod:`trailersim.paths`, any path driven in reverse gear, and the
validation helpers the paths share.

:class:`Path` is what the reference planner needs from a path of the tractor point P (the
contract is in the docstring of :mod:`trailersim.paths`); the helpers turn a constructor argument
into a float or a point, or raise :class:`~trailersim.errors.PathError` naming the field, the
value and the valid range.

:class:`Reversed` is a path driven in reverse gear (``path.backwards()``): P moves along the same
points, in the same order and at the same times as on the wrapped path; only the vehicle's heading
is turned round, so that it points against the motion of P (``direction(t) = -1``). The reference
planner then gives ``v_r = -|dP/dt|`` and ``phi_r = atan2(dP/dt) + pi``, and the trailer leads
along the motion (docs/reversing.md, docs/model.md §4).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike

from trailersim._validate import as_real
from trailersim._validate import real_array as _real_array
from trailersim.errors import PathError

__all__ = ["N_DERIVATIVES", "Path", "Reversed"]

#: Number of derivative orders a path returns (0..4).
N_DERIVATIVES = 5


@runtime_checkable
class Path(Protocol):
    """What the reference planner needs from a path of the tractor point P.

    Any object with ``evaluate`` and ``duration`` qualifies for the reference planner (duck
    typing); the concrete paths of :mod:`trailersim.paths` also subclass it to inherit
    :meth:`position`, :meth:`describe` and :meth:`backwards`. (``isinstance(obj, Path)`` checks
    all five members.)

    A path may also define ``direction(t) -> ndarray of ±1.0`` (same shape as ``t``): +1 where
    the vehicle drives forwards along the path, −1 where it reverses (its heading pointing
    against the motion of P). A path without it is driven forwards everywhere. At a cusp P stops
    (``|dP/dt| -> 0`` smoothly) and the direction flips (docs/reversing.md).

    Attributes
    ----------
    duration : float or None
        Natural time span of the path from ``t = 0`` [s], or ``None`` if the path is unbounded
        (then the reference needs an explicit duration).
    """

    @property
    def duration(self) -> float | None:  # pragma: no cover - protocol member
        """Natural time span from t = 0 [s], or None when unbounded."""
        ...

    def evaluate(self, t: ArrayLike) -> np.ndarray:  # pragma: no cover - protocol member
        """Position of P and its time derivatives of orders 0..4.

        Parameters
        ----------
        t : float or array_like
            Time(s) [s]. Any real value (the path is defined outside ``[0, duration]`` too).

        Returns
        -------
        ndarray, shape ``np.shape(t) + (5, 2)``
            ``[..., k, :]`` is the k-th time derivative of ``(x, y)`` [m/s^k].
        """
        ...

    def position(self, t: ArrayLike) -> np.ndarray:
        """Position of P, shape ``np.shape(t) + (2,)`` [m]."""
        return self.evaluate(t)[..., 0, :]

    def describe(self) -> str:
        """One line describing the path, for logs."""
        return repr(self)

    def backwards(self) -> Path:
        """The same path driven in reverse gear: P moves along the same points in the same order
        and at the same times, the vehicle's heading pointing against the motion
        (``direction(t) = -1``; :class:`Reversed`)."""
        return Reversed(self)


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


# --------------------------------------------------------------------------------------------
# validation helpers


def _real(owner: str, name: str, value: object) -> float:
    """``value`` as a finite float, or PathError naming ``owner.name``."""
    out = as_real(value)
    if out is None or not math.isfinite(out):
        raise PathError(f"{owner}.{name} must be a finite real number, got {value!r}")
    return out


def _positive(owner: str, name: str, value: object, unit: str) -> float:
    out = _real(owner, name, value)
    if out <= 0.0:
        raise PathError(f"{owner}.{name} must be > 0 {unit}, got {value!r}")
    return out


def _nonnegative(owner: str, name: str, value: object, unit: str) -> float:
    out = _real(owner, name, value)
    if out < 0.0:
        raise PathError(f"{owner}.{name} must be >= 0 {unit}, got {value!r}")
    return out


def _point(owner: str, name: str, value: object) -> tuple[float, float]:
    arr = _real_array(value)
    if arr is None:
        raise PathError(f"{owner}.{name} must be a point (x, y) [m], got {value!r}")
    if arr.shape != (2,) or not np.all(np.isfinite(arr)):
        raise PathError(f"{owner}.{name} must be a finite point (x, y) [m], got {value!r}")
    return (float(arr[0]), float(arr[1]))


def _set(obj: object, name: str, value: object) -> None:
    """Assign to a frozen dataclass field (normalisation in ``__post_init__``)."""
    object.__setattr__(obj, name, value)
