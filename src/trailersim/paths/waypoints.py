"""A smooth path of the tractor point P through user points, run at constant speed.

:class:`Waypoints`: a quintic (or degree-7) interpolating spline through the points, re-parametrised
by arc length so that the speed along it is exactly the requested one; straight continuations
along the end tangents before its start and after its end.
"""

from __future__ import annotations

import dataclasses
import math
import numbers

import numpy as np
from numpy.typing import ArrayLike

from trailersim._validate import real_array as _real_array
from trailersim.errors import PathError
from trailersim.paths.base import N_DERIVATIVES, Path, _positive, _set

__all__ = ["Waypoints"]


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
        Points to pass through, in order [m]. ``2 <= N <= 100000`` (:attr:`MAX_POINTS`); finite,
        every coordinate within ``+-1e9`` m (:attr:`MAX_COORDINATE`); consecutive points
        distinct.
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
    #: Most points of one route: 10 km at AutoTURN's 100 mm placement; the spline's set-up takes
    #: about 7 s for 100,000 points on 2 cores and grows linearly.
    MAX_POINTS = 100_000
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
        if n > self.MAX_POINTS:
            raise PathError(
                f"Waypoints.points: {n} points exceed the limit of {self.MAX_POINTS} (the "
                "spline's set-up grows with them); thin the route, e.g. one point every 0.1 m"
            )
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
