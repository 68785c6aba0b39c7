"""Analytic paths of the tractor point P: the paper's lotus (eq. 46), circle, straight line,
figure eight and lane change.

The harmonic paths (Lotus, Circle, StraightLine, FigureEight) share one evaluator: each
coordinate is written as ``c0 + c1 t + sum_i A_i cos(w_i t + psi_i)``, whose k-th derivative is
``sum_i A_i w_i^k cos(w_i t + psi_i + k pi/2)`` (plus ``c1`` for k = 1): no hand-derived
derivative formulas, exact to rounding. :class:`LaneChange` is a degree-9 polynomial transition
between two straight runs (C4).

References
----------
.. [1] Liu, Yue, Guo, Zhang, "Trajectory planning and robust tracking control for a class of active
   articulated tractor-trailer vehicle with on-axle structure", European Journal of Control (2020),
   doi:10.1016/j.ejcon.2019.12.003. Eq. 46 (the lotus path).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from numpy.typing import ArrayLike

from trailersim.errors import PathError
from trailersim.paths.base import (
    N_DERIVATIVES,
    Path,
    _nonnegative,
    _point,
    _positive,
    _real,
    _set,
)

__all__ = ["Circle", "FigureEight", "LaneChange", "Lotus", "StraightLine"]


# --------------------------------------------------------------------------------------------
# sums of sinusoids plus a linear part, with exact derivatives


@dataclasses.dataclass(frozen=True)
class _Harmonic:
    """One coordinate ``c0 + c1 t + sum_i A_i cos(w_i t + psi_i)``.

    The k-th derivative of ``A cos(w t + psi)`` is ``A w^k cos(w t + psi + k pi/2)``, for any real
    ``w`` (negative frequencies included), so all orders come from one cos and one sin per term.
    """

    c0: float = 0.0
    c1: float = 0.0
    terms: tuple[tuple[float, float, float], ...] = ()  # (A, w, psi)

    def jet(self, t: np.ndarray, cache: dict | None = None) -> np.ndarray:
        """Derivatives of orders 0..4, shape ``t.shape + (5,)``.

        ``cache`` maps ω to ``(cos ωt, sin ωt)``, shared between the two coordinates of a path
        (the phase enters by the angle-addition formula), which halves the trigonometry.
        """
        # one contiguous row per order (strided writes into the last axis are slow)
        rows = np.zeros((N_DERIVATIVES,) + t.shape)
        rows[0] = self.c0 + self.c1 * t
        rows[1] = self.c1
        # Term by term, elementwise (no reductions), so that a value does not depend on the
        # shape of the array it is computed in.
        for amp, omega, psi in self.terms:
            if cache is None:
                arg = omega * t + psi
                c = np.cos(arg)
                s = np.sin(arg)
            else:
                if omega not in cache:
                    cache[omega] = (np.cos(omega * t), np.sin(omega * t))
                cw, sw = cache[omega]
                if psi == 0.0:
                    c, s = cw, sw
                else:
                    cp, sp = math.cos(psi), math.sin(psi)
                    c = cw * cp - sw * sp
                    s = sw * cp + cw * sp
            # cos(x + k pi/2) for k = 0..4: cos, -sin, -cos, sin, cos
            rows[0] += amp * c
            rows[1] -= (amp * omega) * s
            rows[2] -= (amp * omega**2) * c
            rows[3] += (amp * omega**3) * s
            rows[4] += (amp * omega**4) * c
        return np.moveaxis(rows, 0, -1)


def _evaluate_harmonic(x: _Harmonic, y: _Harmonic, t: ArrayLike) -> np.ndarray:
    t = np.asarray(t, dtype=float)
    cache: dict = {}
    return np.stack([x.jet(t, cache), y.jet(t, cache)], axis=-1)


# --------------------------------------------------------------------------------------------
# analytic paths


@dataclasses.dataclass(frozen=True)
class Lotus(Path):
    """The paper's "lotus" reference path (eq. 46).

    ``x = scale (base + cos(petal_rate t)) cos(turn_rate t)``,
    ``y = scale (base + cos(petal_rate t)) sin(turn_rate t)``.
    The defaults are the paper's: ``0.15 (10 + cos(16t/50)) (cos(4t/50), sin(4t/50))``,
    ``t`` in [0, 80] s. The curve closes after ``2 pi / turn_rate`` = 78.54 s (four petals).

    Parameters
    ----------
    scale : float
        Overall scale [m]. ``> 0``. Paper: 0.15.
    base : float
        Mean radius in units of ``scale`` [-]. Finite. Paper: 10.
    petal_rate : float
        Angular rate of the radius modulation [rad/s]. Finite. Paper: 16/50.
    turn_rate : float
        Angular rate of the polar angle [rad/s]. Finite. Paper: 4/50.
    duration : float
        Natural time span [s]. ``> 0``. Paper: 80.

    Notes
    -----
    Expanded into harmonics (product-to-sum), with a = petal_rate, b = turn_rate, A = scale,
    c = base::

        x = A c cos(b t) + A/2 cos((a + b) t) + A/2 cos((a - b) t)
        y = A c sin(b t) + A/2 sin((a + b) t) - A/2 sin((a - b) t)

    and differentiated term by term (exact; checked against SymPy in the tests).

    References
    ----------
    .. [1] Liu et al. (2020), eq. 46.

    Examples
    --------
    >>> import numpy as np
    >>> Lotus().position(0.0).round(12)  # P(0) = 0.15 * 11 * (1, 0)
    array([1.65, 0.  ])
    >>> Lotus().evaluate(np.zeros((3, 4))).shape
    (3, 4, 5, 2)
    """

    scale: float = 0.15
    base: float = 10.0
    petal_rate: float = 16.0 / 50.0
    turn_rate: float = 4.0 / 50.0
    duration: float = 80.0
    _xy: tuple[_Harmonic, _Harmonic] = dataclasses.field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        _set(self, "scale", _positive("Lotus", "scale", self.scale, "m"))
        _set(self, "base", _real("Lotus", "base", self.base))
        _set(self, "petal_rate", _real("Lotus", "petal_rate", self.petal_rate))
        _set(self, "turn_rate", _real("Lotus", "turn_rate", self.turn_rate))
        _set(self, "duration", _positive("Lotus", "duration", self.duration, "s"))
        amp, a, b, c = self.scale, self.petal_rate, self.turn_rate, self.base
        half = math.pi / 2.0
        # sin(w t) = cos(w t - pi/2)
        x = _Harmonic(terms=((amp * c, b, 0.0), (amp / 2, a + b, 0.0), (amp / 2, a - b, 0.0)))
        y = _Harmonic(
            terms=((amp * c, b, -half), (amp / 2, a + b, -half), (-amp / 2, a - b, -half))
        )
        _set(self, "_xy", (x, y))

    def evaluate(self, t: ArrayLike) -> np.ndarray:
        """Position and derivatives of orders 0..4, shape ``np.shape(t) + (5, 2)``."""
        return _evaluate_harmonic(*self._xy, t)

    def describe(self) -> str:
        return (
            f"Lotus (eq. 46): {self.scale:g} ({self.base:g} + cos({self.petal_rate:g} t)) "
            f"(cos({self.turn_rate:g} t), sin({self.turn_rate:g} t)) m, {self.duration:g} s"
        )


@dataclasses.dataclass(frozen=True)
class Circle(Path):
    """A circle run at constant speed.

    ``P(t) = center + radius (cos(phase + s w t), sin(phase + s w t))`` with ``w = speed/radius``
    and ``s = -1`` if ``clockwise`` else ``+1``.

    Parameters
    ----------
    radius : float
        Radius [m]. ``> 0``. (Whether the trailer can follow it is the reference's question:
        eq. 14 needs ``radius > d/2``.)
    speed : float
        Speed of P along the circle [m/s]. ``> 0``.
    center : (float, float)
        Centre [m].
    phase : float
        Polar angle of P about the centre at ``t = 0`` [rad].
    clockwise : bool
        Direction of travel.

    Attributes
    ----------
    duration : float
        One lap, ``2 pi radius / speed`` [s].
    """

    radius: float
    speed: float
    center: tuple[float, float] = (0.0, 0.0)
    phase: float = 0.0
    clockwise: bool = False
    _xy: tuple[_Harmonic, _Harmonic] = dataclasses.field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        _set(self, "radius", _positive("Circle", "radius", self.radius, "m"))
        _set(self, "speed", _positive("Circle", "speed", self.speed, "m/s"))
        _set(self, "center", _point("Circle", "center", self.center))
        _set(self, "phase", _real("Circle", "phase", self.phase))
        if not isinstance(self.clockwise, (bool, np.bool_)):
            raise PathError(f"Circle.clockwise must be True or False, got {self.clockwise!r}")
        _set(self, "clockwise", bool(self.clockwise))
        omega = (-1.0 if self.clockwise else 1.0) * self.speed / self.radius
        r, (cx, cy) = self.radius, self.center
        x = _Harmonic(c0=cx, terms=((r, omega, self.phase),))
        y = _Harmonic(c0=cy, terms=((r, omega, self.phase - math.pi / 2),))
        _set(self, "_xy", (x, y))

    @property
    def duration(self) -> float:
        """One lap [s]."""
        return 2.0 * math.pi * self.radius / self.speed

    def evaluate(self, t: ArrayLike) -> np.ndarray:
        """Position and derivatives of orders 0..4, shape ``np.shape(t) + (5, 2)``."""
        return _evaluate_harmonic(*self._xy, t)

    def describe(self) -> str:
        sense = "clockwise" if self.clockwise else "counter-clockwise"
        return (
            f"Circle: radius {self.radius:g} m about ({self.center[0]:g}, {self.center[1]:g}), "
            f"{sense} at {self.speed:g} m/s, one lap {self.duration:.4g} s"
        )


@dataclasses.dataclass(frozen=True)
class StraightLine(Path):
    """A straight line at constant speed: ``P(t) = start + speed t (cos heading, sin heading)``.

    Parameters
    ----------
    speed : float
        Speed [m/s]. ``> 0``.
    heading : float
        Direction of travel [rad].
    start : (float, float)
        Position at ``t = 0`` [m].

    Attributes
    ----------
    duration : None
        Unbounded: the reference needs an explicit duration.
    """

    speed: float
    heading: float = 0.0
    start: tuple[float, float] = (0.0, 0.0)
    _xy: tuple[_Harmonic, _Harmonic] = dataclasses.field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        _set(self, "speed", _positive("StraightLine", "speed", self.speed, "m/s"))
        _set(self, "heading", _real("StraightLine", "heading", self.heading))
        _set(self, "start", _point("StraightLine", "start", self.start))
        vx = self.speed * math.cos(self.heading)
        vy = self.speed * math.sin(self.heading)
        _set(self, "_xy", (_Harmonic(self.start[0], vx), _Harmonic(self.start[1], vy)))

    @property
    def duration(self) -> None:
        """Unbounded."""
        return None

    def evaluate(self, t: ArrayLike) -> np.ndarray:
        """Position and derivatives of orders 0..4, shape ``np.shape(t) + (5, 2)``."""
        return _evaluate_harmonic(*self._xy, t)

    def describe(self) -> str:
        return (
            f"StraightLine: from ({self.start[0]:g}, {self.start[1]:g}) m, heading "
            f"{self.heading:g} rad, {self.speed:g} m/s, unbounded"
        )


@dataclasses.dataclass(frozen=True)
class FigureEight(Path):
    """A figure eight: the lemniscate of Gerono, run once per ``period``.

    ``x = cx + size sin(w t)``, ``y = cy + (size/2) sin(2 w t)``, ``w = 2 pi / period``.
    Chosen over Bernoulli's lemniscate because it is a sum of two sinusoids (C-infinity, exact
    derivatives) and its speed never vanishes: ``dx/dt = size w cos(w t)`` and
    ``dy/dt = size w cos(2 w t)`` are never zero together. It starts at the centre, where the
    two lobes cross, heading at 45 degrees. The turning radius is ``size`` at the lobe tips
    ``x = cx +- size`` but smallest, ``0.2088 size``, on either side of them (at
    ``|x - cx| = 0.78 size``), so eq. 14 needs ``size > d / 0.4175``, about ``2.4 d``.

    Parameters
    ----------
    size : float
        Half-width of the figure (x extent ``+-size``, y extent ``+-size/2``) [m]. ``> 0``.
        (Whether the trailer can follow it is the reference's question, see above.)
    period : float
        Time for the whole figure [s]. ``> 0``.
    center : (float, float)
        Crossing point [m].

    Attributes
    ----------
    duration : float
        ``period`` [s].
    """

    size: float
    period: float
    center: tuple[float, float] = (0.0, 0.0)
    _xy: tuple[_Harmonic, _Harmonic] = dataclasses.field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        _set(self, "size", _positive("FigureEight", "size", self.size, "m"))
        _set(self, "period", _positive("FigureEight", "period", self.period, "s"))
        _set(self, "center", _point("FigureEight", "center", self.center))
        w = 2.0 * math.pi / self.period
        h = -math.pi / 2  # sin(x) = cos(x - pi/2)
        x = _Harmonic(c0=self.center[0], terms=((self.size, w, h),))
        y = _Harmonic(c0=self.center[1], terms=((self.size / 2, 2 * w, h),))
        _set(self, "_xy", (x, y))

    @property
    def duration(self) -> float:
        """``period`` [s]."""
        return self.period

    def evaluate(self, t: ArrayLike) -> np.ndarray:
        """Position and derivatives of orders 0..4, shape ``np.shape(t) + (5, 2)``."""
        return _evaluate_harmonic(*self._xy, t)

    def describe(self) -> str:
        return (
            f"FigureEight (lemniscate of Gerono): half-width {self.size:g} m about "
            f"({self.center[0]:g}, {self.center[1]:g}), period {self.period:g} s"
        )


# Degree-9 "smoothstep": S(0) = 0, S(1) = 1, derivatives 1..4 zero at both ends,
# S'(u) = 630 u^4 (1 - u)^4. Coefficients of u^0..u^9.
_SMOOTHSTEP9 = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 126.0, -420.0, 540.0, -315.0, 70.0])
_SMOOTHSTEP9_DERIVS = tuple(
    np.polynomial.polynomial.polyder(_SMOOTHSTEP9, k) for k in range(N_DERIVATIVES)
)


@dataclasses.dataclass(frozen=True)
class LaneChange(Path):
    """A lane change: straight along +x, a smooth lateral shift, straight again.

    ``x = speed t``, ``y = offset S((x - start_x) / length)`` with ``S`` the degree-9 smoothstep
    ``126u^5 - 420u^6 + 540u^7 - 315u^8 + 70u^9`` on [0, 1] (``S = 0`` before, ``1`` after).
    ``S'(u) = 630 u^4 (1 - u)^4``: its derivatives of orders 1..4 vanish at both ends, so the
    path is C4 (the fifth derivative jumps where the shift begins and ends), enough for every
    quantity of the reference, ``w2_dot`` included.

    Parameters
    ----------
    speed : float
        Longitudinal speed ``dx/dt`` [m/s]. ``> 0``. The speed along the path is
        ``speed sqrt(1 + (dy/dx)^2)``, above it during the shift (the maximum slope is
        ``dy/dx = 2.46 offset / length``).
    offset : float
        Lateral shift, positive to the left (+y) [m]. Finite.
    length : float
        Longitudinal length of the shift [m]. ``> 0``.
    start_x : float
        Where the shift begins (P starts at the origin) [m]. ``>= 0``.

    Attributes
    ----------
    duration : float
        ``(2 start_x + length) / speed`` [s]: the straight run after the shift equals the one
        before it.
    """

    speed: float
    offset: float
    length: float
    start_x: float = 1.0

    def __post_init__(self) -> None:
        _set(self, "speed", _positive("LaneChange", "speed", self.speed, "m/s"))
        _set(self, "offset", _real("LaneChange", "offset", self.offset))
        _set(self, "length", _positive("LaneChange", "length", self.length, "m"))
        _set(self, "start_x", _nonnegative("LaneChange", "start_x", self.start_x, "m"))

    @property
    def duration(self) -> float:
        """``(2 start_x + length) / speed`` [s]."""
        return (2.0 * self.start_x + self.length) / self.speed

    def evaluate(self, t: ArrayLike) -> np.ndarray:
        """Position and derivatives of orders 0..4, shape ``np.shape(t) + (5, 2)``."""
        t = np.asarray(t, dtype=float)
        out = np.zeros(t.shape + (N_DERIVATIVES, 2))
        out[..., 0, 0] = self.speed * t
        out[..., 1, 0] = self.speed
        # Outside [0, 1] the clipped argument gives S = 0 or 1 and, since S^(k)(0) = S^(k)(1) = 0
        # for k = 1..4, zero derivatives: no masks needed.
        u = np.clip((self.speed * t - self.start_x) / self.length, 0.0, 1.0)
        rate = self.speed / self.length  # du/dt
        for k, coef in enumerate(_SMOOTHSTEP9_DERIVS):
            out[..., k, 1] = self.offset * rate**k * np.polynomial.polynomial.polyval(u, coef)
        return out

    def describe(self) -> str:
        return (
            f"LaneChange: {self.offset:g} m over {self.length:g} m starting at x = "
            f"{self.start_x:g} m, {self.speed:g} m/s along x, {self.duration:.4g} s"
        )
