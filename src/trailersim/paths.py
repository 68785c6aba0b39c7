"""Paths of the tractor point P as functions of time.

A path gives the position P = (x, y) of the tractor axle midpoint (also the hitch) and its time
derivatives up to fourth order. The reference planner (:mod:`trailersim.reference`, eqs. 10-16)
needs them all: the speed and heading use the first derivative, the yaw rate the second, its
derivative the third, and the derivative of the trailer yaw rate (the time derivative of eq. 16)
the fourth.

The contract, shared by every path (see ``docs/architecture.md``)::

    path.evaluate(t)   # ndarray, shape np.shape(t) + (5, 2): [..., k, :] = d^k/dt^k (x, y)
    path.position(t)   # ndarray, shape np.shape(t) + (2,)
    path.duration      # float (natural time span from t = 0) or None (unbounded)
    path.describe()    # one line for logs

Paths are defined for every real ``t``, also outside ``[0, duration]`` (negative times are used by
the exact planner, which looks back a distance d behind P at t ~ 0): the analytic paths by their
formulas, :class:`Waypoints` by straight continuations along its end tangents.

Concrete paths (frozen dataclasses, validated at construction; bad values raise
:class:`~trailersim.errors.PathError` naming the field, the value and the valid range):

- :class:`Lotus` -- the paper's reference path (eq. 46).
- :class:`Circle`, :class:`StraightLine`, :class:`FigureEight` (lemniscate of Gerono),
  :class:`LaneChange` (C4 polynomial transition) -- analytic.
- :class:`Waypoints` -- a quintic interpolating spline through user points, parametrised by arc
  length so that the speed along it is exactly the requested one.

The harmonic paths (Lotus, Circle, StraightLine, FigureEight) share one evaluator: each
coordinate is written as ``c0 + c1 t + sum_i A_i cos(w_i t + psi_i)``, whose k-th derivative is
``sum_i A_i w_i^k cos(w_i t + psi_i + k pi/2)`` (plus ``c1`` for k = 1): no hand-derived
derivative formulas, exact to rounding.

References
----------
.. [1] Liu, Yue, Guo, Zhang, "Trajectory planning and robust tracking control for a class of active
   articulated tractor-trailer vehicle with on-axle structure", European Journal of Control (2020),
   doi:10.1016/j.ejcon.2019.12.003. Eq. 46 (the lotus path).
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike

from trailersim._validate import real_array as _real_array
from trailersim.errors import PathError

__all__ = ["Circle", "FigureEight", "LaneChange", "Lotus", "Path", "StraightLine", "Waypoints"]

#: Number of derivative orders a path returns (0..4).
N_DERIVATIVES = 5


@runtime_checkable
class Path(Protocol):
    """What the reference planner needs from a path of the tractor point P.

    Any object with ``evaluate`` and ``duration`` qualifies for the reference planner (duck
    typing); the concrete paths of this module also subclass it to inherit :meth:`position` and
    :meth:`describe`. (``isinstance(obj, Path)`` checks all four members.)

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


# --------------------------------------------------------------------------------------------
# validation helpers


def _real(owner: str, name: str, value: object) -> float:
    """``value`` as a finite float, or PathError naming ``owner.name``."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        raise PathError(f"{owner}.{name} must be a finite real number, got {value!r}")
    try:
        out = float(value)
    except OverflowError:  # an int beyond the float range
        out = math.inf
    if not math.isfinite(out):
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


# --------------------------------------------------------------------------------------------
# interpolating spline through waypoints, parametrised by arc length

_GL_NODES, _GL_WEIGHTS = np.polynomial.legendre.leggauss(8)
_GL_UNIT = (_GL_NODES + 1.0) / 2.0  # nodes on [0, 1]
_GL_W_UNIT = _GL_WEIGHTS / 2.0  # weights on [0, 1]


def _gauss_legendre_speed(d1, a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """8-point Gauss-Legendre integrals of ``|d1(u)|`` over ``[a_i, b_i]``, and its minimum
    over the nodes."""
    h = b - a
    nodes = a[:, None] + h[:, None] * _GL_UNIT
    f = np.hypot(*d1(nodes.ravel()).T).reshape(nodes.shape)
    return (f * _GL_W_UNIT).sum(axis=1) * h, f.min(axis=1)


def _quintic_hermite(x, h, f0, f1, d0, d1, c0, c1):
    """Quintic Hermite interpolant on ``[0, 1]`` (``x``) of an interval of length ``h``: values
    ``f0, f1``, first derivatives ``d0, d1`` and second derivatives ``c0, c1`` at its ends."""
    x2 = x * x
    x3 = x2 * x
    x4 = x3 * x
    x5 = x4 * x
    return (
        (1 - 10 * x3 + 15 * x4 - 6 * x5) * f0
        + (x - 6 * x3 + 8 * x4 - 3 * x5) * h * d0
        + 0.5 * (x2 - 3 * x3 + 3 * x4 - x5) * h**2 * c0
        + (10 * x3 - 15 * x4 + 6 * x5) * f1
        + (-4 * x3 + 7 * x4 - 3 * x5) * h * d1
        + 0.5 * (x3 - 2 * x4 + x5) * h**2 * c1
    )


@dataclasses.dataclass(frozen=True, eq=False)
class Waypoints(Path):
    """A smooth curve through user points, run at constant speed.

    Construction, in three steps:

    1. **Geometry.** An interpolating B-spline ``g(u)`` of degree ``degree`` (quintic by default,
       ``scipy.interpolate.make_interp_spline``) through the points, with the chord-length
       parameter ``u`` (``u_0 = 0``, ``u_{i+1} = u_i + |p_{i+1} - p_i|``). End conditions: the
       second and third derivatives vanish at both ends (for degree 7 also the fourth), so the
       curve leaves and enters its ends straight.
    2. **Arc length.** ``s(u) = integral of |g'(u)| du``, tabulated by 8-point Gauss-Legendre
       quadrature on sub-intervals of the knot spans, halved adaptively until the quadrature
       agrees with that of the two halves to 1e-13 relative and the guess of step 3 is within
       1e-10 m (a few hundred nodes for ordinary points).
    3. **Time.** ``P(t) = g(u(t))`` with ``s(u(t)) = speed t``. ``u(t)`` is found by quintic
       Hermite interpolation of the table (values, du/ds and d2u/ds2 at its nodes) followed by
       one Newton step on ``s(u) - speed t`` (``s`` by quadrature from the nearest table node),
       a fixed number so that a value does not depend on the batch it is computed in. The
       derivatives follow exactly from ``du/dt = speed / |g'(u)|`` by the chain rule (Faa di
       Bruno to 4th order).

    Accuracy actually achieved (tests, six irregular points, ``speed`` = 0.5 m/s):
    ``| |dP/dt| - speed |`` is 1e-16 m/s from the returned derivatives (exact by construction)
    and 2e-12 m/s from fourth-order finite differences of the positions alone, i.e. the
    position is consistent with its derivatives; the arc length run at time t is ``speed t`` to
    ~1e-14 m (measured against adaptive quadrature; the tests check 1e-9 m against the length
    of a fine polyline through the positions). The path passes through ``points[i]`` at
    ``waypoint_times[i]`` (to 1e-15 m).

    **Beyond the ends** (``t < 0`` or ``t > duration``) P continues along the end tangent as a
    straight line at ``speed``. Thanks to the end conditions the joint is C3 for degree 5 (the
    curvature and its arc-length derivative are zero at the ends; the fourth time derivative
    jumps) and C4 for degree 7. Inside ``[0, duration]`` the path is C4 (degree 5) or C6.

    Parameters
    ----------
    points : array_like, shape (N, 2)
        Points to pass through, in order [m]. ``N >= 2``; finite, every coordinate within
        ``+-1e9`` m (:attr:`MAX_COORDINATE`); consecutive points distinct.
    speed : float
        Speed along the curve [m/s]. ``> 0``.
    degree : {5, 7}
        Spline degree. 7 makes the straight continuations C4 too, at the price of a stiffer
        (more overshooting) curve.

    Attributes
    ----------
    duration : float
        ``length / speed`` [s].
    length : float
        Arc length of the curve between the first and last point [m].
    waypoint_times : ndarray, shape (N,)
        Times at which P passes the points [s].

    Raises
    ------
    trailersim.errors.PathError
        Fewer than 2 points, wrong shape, entries that are not real numbers (bool, str,
        complex, None), a NaN/inf or a coordinate beyond 1e9 m (naming the point's index), two
        equal consecutive points (naming both indices), ``speed <= 0``, a degree other than 5 or 7,
        or a fitted curve that (nearly) stops (``|g'(u)|`` near zero, naming the span).
    """

    points: np.ndarray
    speed: float
    degree: int = 5
    _spline: object = dataclasses.field(init=False, repr=False)
    _d: tuple = dataclasses.field(init=False, repr=False)
    _u_tab: np.ndarray = dataclasses.field(init=False, repr=False)
    _s_tab: np.ndarray = dataclasses.field(init=False, repr=False)
    _dsdu_tab: np.ndarray = dataclasses.field(init=False, repr=False)
    _duds_tab: np.ndarray = dataclasses.field(init=False, repr=False)
    _d2uds2_tab: np.ndarray = dataclasses.field(init=False, repr=False)
    _waypoint_times: np.ndarray = dataclasses.field(init=False, repr=False)

    MIN_POINTS = 2  # the two end conditions per end make 2 points (a segment) well posed
    MAX_COORDINATE = 1e9  # [m] |x|, |y| of every point
    _NEWTON_STEPS = 1

    def __post_init__(self) -> None:
        from scipy.interpolate import make_interp_spline

        _set(self, "speed", _positive("Waypoints", "speed", self.speed, "m/s"))
        if (
            isinstance(self.degree, (bool, np.bool_))
            or not isinstance(self.degree, numbers.Real)
            or self.degree not in (5, 7)
        ):
            raise PathError(f"Waypoints.degree must be 5 or 7, got {self.degree!r}")
        _set(self, "degree", int(self.degree))
        pts = _real_array(self.points)
        if pts is None:
            raise PathError(
                "Waypoints.points must be an array of shape (N, 2) of real numbers [m], "
                f"got {self.points!r}"
            )
        if pts.ndim != 2 or pts.shape[1] != 2:
            raise PathError(f"Waypoints.points must have shape (N, 2), got shape {pts.shape}")
        n = pts.shape[0]
        if n < self.MIN_POINTS:
            raise PathError(
                f"Waypoints.points: at least {self.MIN_POINTS} points are needed for the "
                f"spline, got {n}"
            )
        bad = np.flatnonzero(~np.all(np.isfinite(pts), axis=1))
        if bad.size:
            i = int(bad[0])
            raise PathError(
                f"Waypoints.points[{i}] = {pts[i].tolist()} is not finite (NaN or inf); "
                "every point must be a finite (x, y) [m]"
            )
        far = np.flatnonzero(np.max(np.abs(pts), axis=1) > self.MAX_COORDINATE)
        if far.size:
            i = int(far[0])
            raise PathError(
                f"Waypoints.points[{i}] = {pts[i].tolist()} is out of range: every coordinate "
                f"must be within +-{self.MAX_COORDINATE:g} m (beyond, the spline and its arc "
                "length lose their precision to rounding, and eventually overflow)"
            )
        chords = np.hypot(*np.diff(pts, axis=0).T)
        scale = max(float(np.ptp(pts, axis=0).max()), 1.0)
        rep = np.flatnonzero(chords <= 1e-12 * scale)
        if rep.size:
            i = int(rep[0])
            raise PathError(
                f"Waypoints.points[{i}] and points[{i + 1}] coincide ({pts[i].tolist()}, "
                f"distance {chords[i]:.3g} m): consecutive points must be distinct; "
                f"remove the repeated point"
            )
        pts.setflags(write=False)
        _set(self, "points", pts)

        u = np.concatenate([[0.0], np.cumsum(chords)])  # chord-length parameter (step 1)
        orders = range(2, 2 + (self.degree - 1) // 2)
        bc = ([(o, np.zeros(2)) for o in orders], [(o, np.zeros(2)) for o in orders])
        spline = make_interp_spline(u, pts, k=self.degree, bc_type=bc)
        derivs = tuple(spline.derivative(k) for k in range(1, N_DERIVATIVES))
        _set(self, "_spline", spline)
        _set(self, "_d", derivs)

        # Arc-length table (step 2), adaptive.
        u_tab, s_tab = self._arc_length_table(u)
        g1_tab, g2_tab = derivs[0](u_tab), derivs[1](u_tab)
        dsdu_tab = np.hypot(*g1_tab.T)
        _set(self, "_u_tab", u_tab)
        _set(self, "_s_tab", s_tab)
        _set(self, "_dsdu_tab", dsdu_tab)
        # du/ds = h = |g'|^-1, d2u/ds2 = h dh/du = -(g'.g'') h^4
        _set(self, "_duds_tab", 1.0 / dsdu_tab)
        _set(self, "_d2uds2_tab", -np.einsum("ij,ij->i", g1_tab, g2_tab) / dsdu_tab**4)
        if not math.isfinite(self.duration):
            raise PathError(
                f"Waypoints.speed = {self.speed!r} m/s is too small for a path of length "
                f"{self.length:.4g} m: its duration length / speed overflows; give a speed "
                f"above {self.length / 1e300:.3g} m/s"
            )
        _set(self, "_waypoint_times", s_tab[np.searchsorted(u_tab, u)] / self.speed)

    def _arc_length_table(self, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Nodes ``u_tab`` (containing the knots ``u``) and arc lengths ``s_tab = s(u_tab)``.

        Every knot span starts with 8 sub-intervals; a sub-interval is halved while 8-point
        Gauss-Legendre on it and on its two halves differ by more than 1e-13 of its length, or
        while the quintic Hermite guess of :meth:`_u_of_s` at its midpoint is off by more than
        max(1e-10 m, 1e-13 L) (so that one Newton step from it reaches rounding).
        """
        d1, d2 = self._d[0], self._d[1]
        frac = np.arange(8) / 8
        u_tab = np.concatenate([(u[:-1, None] + np.diff(u)[:, None] * frac).ravel(), u[-1:]])
        guess_tol = max(1e-10, 1e-13 * float(np.sum(np.diff(u))))
        for _ in range(40):
            a, b = u_tab[:-1], u_tab[1:]
            mid = 0.5 * (a + b)
            whole, f_min = _gauss_legendre_speed(d1, a, b)
            left, f_left = _gauss_legendre_speed(d1, a, mid)
            right, f_right = _gauss_legendre_speed(d1, mid, b)
            g1_ab, g2_ab = d1(u_tab), d2(u_tab)
            speed_ab = np.hypot(*g1_ab.T)
            slow = np.minimum(np.minimum(f_min, np.minimum(f_left, f_right)), speed_ab[:-1])
            stop = np.flatnonzero(slow <= 1e-6)
            if stop.size:
                i = int(np.searchsorted(u, a[stop[0]], side="right")) - 1
                raise PathError(
                    f"Waypoints: the fitted spline nearly stops (|dP/du| = {slow[stop[0]]:.3g}) "
                    f"between points[{i}] and points[{i + 1}]; the points are too irregular "
                    "for an interpolating spline: space them more evenly"
                )
            hs = left + right
            duds = 1.0 / speed_ab
            d2uds2 = -np.einsum("ij,ij->i", g1_ab, g2_ab) * duds**4
            u_guess = _quintic_hermite(
                left / hs, hs, a, b, duds[:-1], duds[1:], d2uds2[:-1], d2uds2[1:]
            )
            guess_err = np.abs(u_guess - mid) * np.hypot(*d1(mid).T)
            split = (np.abs(whole - hs) > 1e-13 * hs) | (guess_err > guess_tol)
            if not np.any(split) or u_tab.size > 2**20:
                break
            u_tab = np.sort(np.concatenate([u_tab, mid[split]]))
        return u_tab, np.concatenate([[0.0], np.cumsum(hs)])

    # -- attributes ---------------------------------------------------------------------------

    @property
    def length(self) -> float:
        """Arc length between the first and the last point [m]."""
        return float(self._s_tab[-1])

    @property
    def duration(self) -> float:
        """``length / speed`` [s]."""
        return self.length / self.speed

    @property
    def waypoint_times(self) -> np.ndarray:
        """Times at which P passes the points [s], shape (N,)."""
        return self._waypoint_times.copy()

    # -- evaluation ---------------------------------------------------------------------------

    def _u_of_s(self, s: np.ndarray) -> np.ndarray:
        """Spline parameter at arc length ``s`` (1-D, inside ``[0, length]``)."""
        u_tab, s_tab = self._u_tab, self._s_tab
        dudsa, d2uds2 = self._duds_tab, self._d2uds2_tab
        j = np.clip(np.searchsorted(s_tab, s, side="right") - 1, 0, s_tab.size - 2)
        u0, u1 = u_tab[j], u_tab[j + 1]
        s0 = s_tab[j]
        hs = s_tab[j + 1] - s0
        # Quintic Hermite in s with du/ds = h = 1/|g'| and d2u/ds2 = h h' at the nodes (the
        # table is refined until this is within 1e-10 m; one Newton step takes it to rounding).
        u = _quintic_hermite(
            (s - s0) / hs, hs, u0, u1, dudsa[j], dudsa[j + 1], d2uds2[j], d2uds2[j + 1]
        )
        d1 = self._d[0]
        for _ in range(self._NEWTON_STEPS):
            u = np.clip(u, u0, u1)
            s_u = s0 + _gauss_legendre_speed(d1, u0, u)[0]
            u = u - (s_u - s) / np.hypot(*d1(u).T)
        return np.clip(u, u0, u1)

    def evaluate(self, t: ArrayLike) -> np.ndarray:
        """Position and derivatives of orders 0..4, shape ``np.shape(t) + (5, 2)``.

        Outside ``[0, duration]`` the straight continuations along the end tangents.
        """
        t = np.asarray(t, dtype=float)
        shape = t.shape
        s = self.speed * t.ravel()
        out = np.zeros((s.size, N_DERIVATIVES, 2))
        v, length = self.speed, self.length
        p_first, p_last = self.points[0], self.points[-1]
        tan_first = self._d[0](0.0) / self._dsdu_tab[0]
        tan_last = self._d[0](self._u_tab[-1]) / self._dsdu_tab[-1]

        before = s < 0.0
        after = s > length
        inside = ~(before | after)
        out[before, 0] = p_first + s[before, None] * tan_first
        out[before, 1] = v * tan_first
        out[after, 0] = p_last + (s[after, None] - length) * tan_last
        out[after, 1] = v * tan_last

        if np.any(inside):
            u = self._u_of_s(s[inside])
            g0 = self._spline(u)
            g1, g2, g3, g4 = (d(u) for d in self._d)
            # q = |g'|^2 and its u-derivatives
            q = np.einsum("ij,ij->i", g1, g1)
            q1 = 2 * np.einsum("ij,ij->i", g1, g2)
            q2 = 2 * (np.einsum("ij,ij->i", g2, g2) + np.einsum("ij,ij->i", g1, g3))
            q3 = 2 * (3 * np.einsum("ij,ij->i", g2, g3) + np.einsum("ij,ij->i", g1, g4))
            # h = q^(-1/2) = du/ds and its u-derivatives
            h = 1.0 / np.sqrt(q)
            h1 = -0.5 * q1 * h**3
            h2 = 0.75 * q1**2 * h**5 - 0.5 * q2 * h**3
            h3 = -1.875 * q1**3 * h**7 + 2.25 * q1 * q2 * h**5 - 0.5 * q3 * h**3
            # time derivatives of u, from du/dt = v h(u)
            u1 = v * h
            u2 = v**2 * h * h1
            u3 = v**3 * h * (h1**2 + h * h2)
            u4 = v**4 * h * (h1**3 + 4 * h * h1 * h2 + h**2 * h3)
            a1, a2, a3, a4 = (c[:, None] for c in (u1, u2, u3, u4))
            out[inside, 0] = g0
            out[inside, 1] = g1 * a1
            out[inside, 2] = g2 * a1**2 + g1 * a2
            out[inside, 3] = g3 * a1**3 + 3 * g2 * a1 * a2 + g1 * a3
            out[inside, 4] = (
                g4 * a1**4 + 6 * g3 * a1**2 * a2 + g2 * (3 * a2**2 + 4 * a1 * a3) + g1 * a4
            )
        return out.reshape(shape + (N_DERIVATIVES, 2))

    def describe(self) -> str:
        return (
            f"Waypoints: {self.points.shape[0]} points, degree-{self.degree} spline, length "
            f"{self.length:.4g} m at {self.speed:g} m/s, {self.duration:.4g} s"
        )

    def __repr__(self) -> str:
        return (
            f"Waypoints(points=<{self.points.shape[0]} x 2>, speed={self.speed!r}, "
            f"degree={self.degree!r})"
        )
