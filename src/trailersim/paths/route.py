"""A route the way drivers and swept-path tools describe it: straight legs between waypoints,
each corner rounded by an arc of at least a minimum radius entered and left through smooth
curvature blends, per-leg driving directions with cusps where the direction changes, and a speed
profile that stops at every cusp (and at the ends) within an acceleration limit.

:class:`Route`; the construction, what is continuous and the corridor guarantee are in
``docs/routes.md``.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike

from trailersim._validate import real_array as _real_array
from trailersim.errors import PathError
from trailersim.paths._speed import SpeedProfile, smooth_step
from trailersim.paths.base import N_DERIVATIVES, Path, _nonnegative, _positive, _set

__all__ = ["Route"]

_GL_NODES, _GL_WEIGHTS = np.polynomial.legendre.leggauss(8)
_GL_UNIT = (_GL_NODES + 1.0) / 2.0
_GL_W_UNIT = _GL_WEIGHTS / 2.0
#: Sub-intervals of each section of a corner in its position table: the heading turns by less
#: than pi/8 across one, where 8-point Gauss-Legendre is exact to rounding (positions agree to
#: 4e-15 m with 64 sub-intervals, and with 4).
_NODES_PER_SECTION = 8
_DIRECTIONS = ("forward", "reverse")


class _Pieces:
    """The route's geometry as pieces along its arc length ``S``: straight lines and corners.

    Piece arrays (one entry per piece): start ``S0`` [m], start point ``p0``, start heading of the
    motion ``psi0`` [rad], signed plateau curvature ``kp`` [1/m] (0 on lines), blend length
    ``lt`` and plateau length ``la`` [m] (a line: ``lt = 0``, ``la`` = its length). The curvature
    along a corner is ``kp S(u / lt)`` on the entry blend, ``kp`` on the plateau and
    ``kp S((L - u) / lt)`` on the exit blend (``S`` the smooth step of :mod:`._speed`).
    """

    def __init__(self, pieces: list[tuple], runs: list[int] | None = None) -> None:
        arr = np.array([(p[0], p[1][0], p[1][1], p[2], p[3], p[4], p[5]) for p in pieces])
        runs = np.zeros(len(pieces), dtype=int) if runs is None else np.asarray(runs)
        self.S0, self.psi0, self.kp, self.lt, self.la = arr[:, 0], *arr[:, 3:].T
        self.p0 = arr[:, 1:3]
        # position table: nodes at each section's sub-intervals (lines: their start only)
        node_piece, node_u = [], []
        for k in range(arr.shape[0]):
            if self.kp[k] == 0.0:
                node_piece.append(k)
                node_u.append(0.0)
                continue
            bounds = [0.0, self.lt[k], self.lt[k] + self.la[k], 2 * self.lt[k] + self.la[k]]
            for a, b in zip(bounds[:-1], bounds[1:], strict=True):
                if b > a:
                    node_u += list(np.linspace(a, b, _NODES_PER_SECTION + 1)[:-1])
                    node_piece += [k] * _NODES_PER_SECTION
        node_piece, node_u = np.array(node_piece), np.array(node_u)
        # each node: its piece's start plus the integrals over the sub-intervals before it
        first = np.ones(node_u.size, dtype=bool)
        first[1:] = node_piece[1:] != node_piece[:-1]
        steps = np.zeros((node_u.size, 2))
        inner = np.flatnonzero(~first)
        if inner.size:
            steps[inner] = self._integral(node_piece[inner], node_u[inner - 1],
                                          node_u[inner]).reshape(-1, 2)
        group = np.cumsum(first) - 1
        csum = np.cumsum(steps, axis=0)
        pos = self.p0[node_piece] + csum - csum[np.flatnonzero(first)][group]
        self.node_piece, self.node_u, self.node_pos = node_piece, node_u, pos
        self.node_S = self.S0[node_piece] + node_u
        # the nodes of each run (the stretch between two cusps), to keep a lookup in its run
        node_run = runs[node_piece]
        self.run_lo = np.searchsorted(node_run, np.arange(runs[-1] + 1), side="left")
        self.run_hi = np.searchsorted(node_run, np.arange(runs[-1] + 1), side="right") - 1

    def _integral(self, k, a, b) -> np.ndarray:
        """``integral_a^b (cos psi, sin psi) du`` on piece(s) ``k`` (8-point Gauss-Legendre)."""
        k, a, b = np.broadcast_arrays(np.atleast_1d(k), np.atleast_1d(a), np.atleast_1d(b))
        u = a[:, None] + (b - a)[:, None] * _GL_UNIT
        psi = self.psi(np.repeat(k[:, None], u.shape[1], axis=1), u)[0]
        w = (b - a)[:, None] * _GL_W_UNIT
        return np.stack([(np.cos(psi) * w).sum(1), (np.sin(psi) * w).sum(1)], axis=-1).squeeze()

    def psi(self, k: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, ...]:
        """Heading of the motion ``psi`` and the curvature ``kappa``, ``kappa'``, ``kappa''``
        (arc-length derivatives) at local arc length ``u`` of pieces ``k``."""
        kp, lt, la, psi0 = self.kp[k], self.lt[k], self.la[k], self.psi0[k]
        length = 2 * lt + la
        blend = lt > 0.0
        lt_safe = np.where(blend, lt, 1.0)
        rise = blend & (u < lt)
        fall = blend & (u > lt + la)
        x = np.where(rise, u, np.where(fall, length - u, 0.0)) / lt_safe
        x = np.clip(x, 0.0, 1.0)
        s0, s1, s2 = (smooth_step(x, n) for n in range(3))
        si = smooth_step(x, -1)
        plateau_psi = psi0 + kp * (0.5 * lt + (u - lt))
        psi = np.where(rise, psi0 + kp * lt * si, plateau_psi)
        psi = np.where(fall, psi0 + kp * (lt + la) - kp * lt * si, psi)
        ramp = rise | fall
        kappa = np.where(ramp, kp * s0, kp)
        sign = np.where(fall, -1.0, 1.0)
        dkappa = np.where(ramp, sign * kp * s1 / lt_safe, 0.0)
        d2kappa = np.where(ramp, kp * s2 / lt_safe**2, 0.0)
        return psi, kappa, dkappa, d2kappa

    def ends(self) -> np.ndarray:
        """End point of every piece, shape (pieces, 2)."""
        k = np.arange(self.S0.size)
        last = np.searchsorted(self.node_piece, k, side="right") - 1
        length = 2 * self.lt + self.la
        return self.node_pos[last] + self._integral(k, self.node_u[last], length).reshape(-1, 2)

    def evaluate(self, S: np.ndarray, run: np.ndarray | int = 0) -> tuple[np.ndarray, ...]:
        """Position ``g``, heading of the motion ``psi`` and ``kappa, kappa', kappa''`` at route
        arc lengths ``S`` (1-D; beyond the ends the end lines continue) on runs ``run`` (at a
        cusp, S alone does not say which side: the run does)."""
        j = np.searchsorted(self.node_S, S, side="right") - 1
        j = np.clip(j, self.run_lo[run], self.run_hi[run])
        k = self.node_piece[j]
        g = self.node_pos[j] + self._integral(k, self.node_u[j], S - self.S0[k]).reshape(-1, 2)
        return (g, *self.psi(k, S - self.S0[k]))


@dataclasses.dataclass(frozen=True)
class Route(Path):
    """Straight legs between waypoints, corners rounded within a minimum radius, per-leg
    directions, and a speed profile that stops at cusps and ends within an acceleration limit.

    Construction (details and figures: ``docs/routes.md``):

    1. **Corners.** At each waypoint between two legs driven in the same direction, the heading
       of the motion turns by the legs' angle ``delta`` (``|delta| < pi``) along a corner curve
       whose curvature rises from 0 to ``1 / min_radius`` over ``transition_length`` of arc length
       (the septic smooth step of :mod:`trailersim.paths._speed`), holds (a circular arc) and falls
       back symmetrically; a corner too gentle for a plateau is a pure blend of peak curvature
       ``|delta| / transition_length < 1 / min_radius``. The corner is symmetric about the
       bisector: it leaves and rejoins the legs tangentially at the same distance ``e`` from the
       waypoint (:attr:`corner_setbacks`).
    2. **Cusps.** Where the direction changes (``directions[i] != directions[i + 1]``) the route
       stops at the waypoint and drives back along the line it came on: the two legs must be
       collinear and opposite (the vehicle's heading is continuous at a stop, so the motion
       reverses along the same tangent); put the waypoint where the reverse leg turns next.
    3. **Speed.** The arc length in time follows :class:`~trailersim.paths._speed.SpeedProfile`:
       ramps ``v = V S(tau / T)`` with ``|dv/dt| <= accel_limit``, cruising at ``speed``, to rest
       at every cusp and (``stop_at_ends``) at both ends.

    **Continuity.** Curvature ``kappa(s)`` is C3 in arc length (``transition_length > 0``), so
    the geometry is C5 in arc length; the speed is C3 in time; hence P(t) is C4 wherever it
    moves, and at a cusp too (there P = W - f(|t - tc|) u with f ~ |t - tc|^5). With
    ``transition_length = 0`` the corners are pure arcs: the classic line-arc route, whose
    curvature jumps at every tangent point (and with it w1r of eq. 11).

    **Corridor.** Each corner curve turns monotonically by less than pi between two points on
    its legs, so it lies in the triangle of the waypoint and its two tangent points, inside the
    convex hull of the corner's legs; lines lie on the legs. The route never leaves the polygon
    of its waypoint segments' corners (``tests/test_route.py`` measures it).

    **Direction.** :meth:`direction` is +1 on forward legs and -1 on reverse ones (the vehicle's
    heading points against the motion of P); :meth:`heading` is the vehicle's heading,
    continuous through cusps. Beyond the ends P rests at the end points (``stop_at_ends``) or
    continues straight at ``speed``.

    Parameters
    ----------
    points : array_like, shape (N, 2)
        Waypoints [m], ``2 <= N <= MAX_POINTS``; finite, within ``+-MAX_COORDINATE`` m;
        consecutive points distinct.
    speed : float
        Cruising speed [m/s], ``> 0``.
    min_radius : float
        Smallest turning radius of P [m], ``> 0`` (that it exceeds d/2 is the reference
        planner's check).
    accel_limit : float
        Bound on the along-path acceleration ``|dv/dt|`` [m/s^2], ``> 0``; default 0.1.
    directions : sequence of {"forward", "reverse"}, optional
        One per leg (``N - 1``); default all forward.
    gear : {"forward", "reverse"}
        The direction of the route as a whole: ``"reverse"`` flips every leg's direction (the
        same route driven backwards, :meth:`backwards`). (Not called ``direction``: that name is
        the method of the direction contract, ``direction(t)``.)
    transition_length : float, optional
        Arc length of each curvature blend [m], ``>= 0``; default ``min_radius``.
    stop_at_ends : bool
        Start from rest and stop at the end (default); otherwise start and end at ``speed``.

    Raises
    ------
    trailersim.errors.PathError
        One line naming the field, the value and the fix: bad shapes or numbers, repeated
        consecutive points, legs too short for their corners, a fold-back without a change of
        direction, a cusp whose legs are not collinear, a stretch too short to stop in.
    """

    points: tuple[tuple[float, float], ...]
    speed: float
    min_radius: float
    accel_limit: float = 0.1
    directions: tuple[Literal["forward", "reverse"], ...] | None = None
    gear: Literal["forward", "reverse"] = "forward"
    transition_length: float | None = None
    stop_at_ends: bool = True
    _pts: np.ndarray = dataclasses.field(init=False, repr=False, compare=False)
    _geo: _Pieces = dataclasses.field(init=False, repr=False, compare=False)
    _last: tuple | None = dataclasses.field(init=False, repr=False, compare=False, default=None)
    _profile: SpeedProfile = dataclasses.field(init=False, repr=False, compare=False)
    _leg_sign: np.ndarray = dataclasses.field(init=False, repr=False, compare=False)
    _setbacks: np.ndarray = dataclasses.field(init=False, repr=False, compare=False)
    _leg_S: np.ndarray = dataclasses.field(init=False, repr=False, compare=False)
    _run_sign: np.ndarray = dataclasses.field(init=False, repr=False, compare=False)

    #: Most waypoints of one route (the set-up takes about 1 s for 10,000 on one core).
    MAX_POINTS = 10_000
    #: [m/s], [m/s^2]: bounds of speed and accel_limit (far beyond any vehicle's).
    MAX_SPEED = 1e3
    MAX_COORDINATE = 1e9  # [m]
    #: A cusp's legs must be opposite to within this angle [rad].
    CUSP_TOLERANCE = 1e-9

    def __post_init__(self) -> None:
        for name, unit, top in (("speed", "m/s", self.MAX_SPEED), ("min_radius", "m", 1e9),
                                ("accel_limit", "m/s^2", self.MAX_SPEED)):
            value = _positive("Route", name, getattr(self, name), unit)
            if value > top:
                raise PathError(f"Route.{name} = {value!r} {unit} is out of range: at most {top:g}")
            _set(self, name, value)
        if self.min_radius < 1e-6:
            raise PathError(f"Route.min_radius = {self.min_radius!r} m is below a micron (1e-6 m)")
        if self.transition_length is not None:
            lt = _nonnegative("Route", "transition_length", self.transition_length, "m")
            if lt != 0.0 and not 1e-6 * self.min_radius <= lt <= 1e9:
                raise PathError(
                    f"Route.transition_length = {lt!r} m is out of range: 0 (pure arcs) or "
                    f"between 1e-6 min_radius ({1e-6 * self.min_radius:.3g} m) and 1e9 m")
            _set(self, "transition_length", lt)
        if not isinstance(self.stop_at_ends, (bool, np.bool_)):
            raise PathError(f"Route.stop_at_ends must be true or false, got {self.stop_at_ends!r}")
        _set(self, "stop_at_ends", bool(self.stop_at_ends))
        pts = self._check_points()
        n = pts.shape[0]
        if self.gear not in _DIRECTIONS:
            raise PathError(f"Route.gear must be \"forward\" or \"reverse\", got {self.gear!r}")
        dirs = self.directions
        if dirs is not None:
            if isinstance(dirs, str) or not hasattr(dirs, "__len__"):
                raise PathError(
                    f"Route.directions must be a list of \"forward\"/\"reverse\", one per leg "
                    f"({n - 1}), got {dirs!r}; for the whole route use gear = {dirs!r}")
            dirs = tuple(dirs)
            if len(dirs) != n - 1:
                raise PathError(
                    f"Route.directions has {len(dirs)} entries but the {n} points make {n - 1} "
                    "legs: give one direction per leg")
            for i, d in enumerate(dirs):
                if d not in _DIRECTIONS:
                    raise PathError(
                        f"Route.directions[{i}] must be \"forward\" or \"reverse\", got {d!r}")
            _set(self, "directions", tuple(str(d) for d in dirs))
        flip = -1.0 if self.gear == "reverse" else 1.0
        sign = np.array([1.0 if d == "forward" else -1.0 for d in (dirs or ["forward"] * (n - 1))])
        _set(self, "_leg_sign", flip * sign)
        _set(self, "_pts", pts)
        self._build()

    # -- validation ---------------------------------------------------------------------------

    def _check_points(self) -> np.ndarray:
        pts = _real_array(self.points)
        if pts is None or pts.ndim != 2 or pts.shape[1] != 2:
            shown = f"shape {pts.shape}" if pts is not None else repr(self.points)[:60]
            raise PathError(f"Route.points must be a list of (x, y) points [m], shape (N, 2), "
                            f"got {shown}")
        n = pts.shape[0]
        if not 2 <= n <= self.MAX_POINTS:
            raise PathError(f"Route.points: {n} points, expected 2 to {self.MAX_POINTS}")
        bad = np.flatnonzero(~np.all(np.isfinite(pts), axis=1)
                             | (np.max(np.abs(pts), axis=1) > self.MAX_COORDINATE))
        if bad.size:
            i = int(bad[0])
            raise PathError(f"Route.points[{i}] = {pts[i].tolist()} must be finite, every "
                            f"coordinate within +-{self.MAX_COORDINATE:g} m")
        chords = np.hypot(*np.diff(pts, axis=0).T)
        rep = np.flatnonzero(chords <= 1e-12 * max(float(np.ptp(pts, axis=0).max()), 1.0))
        if rep.size:
            i = int(rep[0])
            raise PathError(f"Route.points[{i}] and points[{i + 1}] coincide ({pts[i].tolist()}): "
                            "consecutive points must be distinct; remove the repeated point")
        pts.setflags(write=False)
        _set(self, "points", tuple((float(x), float(y)) for x, y in pts))
        return pts

    # -- construction -------------------------------------------------------------------------

    def _build(self) -> None:
        pts, sign = self._pts, self._leg_sign
        n = pts.shape[0]
        legs = np.diff(pts, axis=0)
        lengths = np.hypot(*legs.T)
        units = legs / lengths[:, None]
        lt = self.min_radius if self.transition_length is None else self.transition_length
        # corner at each inner point i: (delta, e, kp, la) or a cusp / straight pass
        setback = np.zeros(n)
        corner: dict[int, tuple] = {}
        turn = np.zeros(n)  # change of the motion heading at each point (a cusp: +-pi)
        for i in range(1, n - 1):
            a, b = units[i - 1], units[i]
            delta = math.atan2(a[0] * b[1] - a[1] * b[0], float(a @ b))
            if sign[i - 1] != sign[i]:
                if math.pi - abs(delta) > self.CUSP_TOLERANCE:
                    raise PathError(
                        f"Route.points[{i}] = {pts[i].tolist()} is a cusp (the direction "
                        f"changes) but its legs turn by {math.degrees(delta):.4g} deg: the "
                        "heading is continuous at a stop, so the reverse leg must start back "
                        "along the line it came on (180 deg); add the point where it turns")
                turn[i] = math.pi if sign[i] < 0 else -math.pi
                continue
            if math.pi - abs(delta) <= self.CUSP_TOLERANCE:
                raise PathError(
                    f"Route.points[{i}] = {pts[i].tolist()}: the route folds back (a 180 deg "
                    "turn) without a change of direction; make it a cusp (directions differing "
                    "on its two legs) or add a point")
            turn[i] = delta
            if abs(delta) < 1e-12:
                continue
            corner[i] = delta
        if corner:
            shapes = _corner_shapes(np.array(list(corner.values())), self.min_radius, lt)
            for i, e, kp, la in zip(corner, *shapes, strict=True):
                corner[i] = (float(e), float(kp), float(la))
                setback[i] = e
        for i in range(n - 1):
            need = setback[i] + setback[i + 1]
            if need > lengths[i] * (1 + 1e-12):
                raise PathError(
                    f"Route: the leg from points[{i}] to points[{i + 1}] is {lengths[i]:.4g} m "
                    f"long but its corners need {setback[i]:.4g} m + {setback[i + 1]:.4g} m of "
                    f"it at min_radius {self.min_radius:g} m (transition_length {lt:g} m); "
                    "lengthen the leg or lower min_radius or transition_length")
        # pieces along S: (S0, p0, psi0, kp, lt, la)
        psi = math.atan2(units[0, 1], units[0, 0])
        pieces, S, leg_S, cusps, runs = [], 0.0, np.zeros(n), [], []
        for i in range(n - 1):
            if i > 0:
                if i in corner:
                    e, kp, la = corner[i]
                    start = pts[i] - e * units[i - 1]
                    pieces.append((S, start, psi, math.copysign(kp, turn[i]), lt, la))
                    runs.append(len(cusps))
                    leg_S[i] = S + lt + 0.5 * la  # the corner's midpoint, on the bisector
                    S += 2 * lt + la
                else:
                    leg_S[i] = S
                if turn[i] in (math.pi, -math.pi):
                    cusps.append(S)
                psi += turn[i]
            straight = max(lengths[i] - setback[i] - setback[i + 1], 0.0)
            pieces.append((S, pts[i] + setback[i] * units[i], psi, 0.0, 0.0, straight))
            runs.append(len(cusps))
            S += straight
        leg_S[n - 1] = S
        _set(self, "_geo", _Pieces(pieces, runs))
        first_leg_of_run = np.concatenate([[0], np.flatnonzero(np.abs(turn) == math.pi) ])
        _set(self, "_run_sign", sign[first_leg_of_run])
        _set(self, "_setbacks", setback)
        _set(self, "_leg_S", leg_S)
        if not math.isfinite(float(S) / self.speed + self.speed / self.accel_limit):
            raise PathError(
                f"Route.speed = {self.speed!r} m/s (accel_limit {self.accel_limit!r} m/s^2) is too "
                f"small for a route of {S:.4g} m: its duration overflows")
        _set(self, "_profile", SpeedProfile(S, cusps, self.speed, self.accel_limit,
                                            self.stop_at_ends))

    # -- attributes ---------------------------------------------------------------------------

    @property
    def length(self) -> float:
        """Arc length of the route [m]."""
        return self._profile.length

    @property
    def duration(self) -> float:
        """Time from the start to the end, stops included [s]."""
        return self._profile.duration

    @property
    def stop_times(self) -> np.ndarray:
        """Times at which P is at rest: the cusps, and 0 and :attr:`duration` when
        ``stop_at_ends`` [s]."""
        return self._profile.stop_times.copy()

    @property
    def corner_setbacks(self) -> np.ndarray:
        """Distance from each waypoint at which its corner curve leaves and rejoins the legs
        [m], shape (N,) (0 at the ends, at cusps and at straight passes)."""
        return self._setbacks.copy()

    @property
    def segment_starts(self) -> np.ndarray:
        """Route arc length [m] from which leg i is driven (:meth:`direction` changes there):
        the midpoint of the corner at its first point, the point itself at a cusp or a straight
        pass; shape (N,), the last entry the length."""
        return self._leg_S.copy()

    # -- evaluation ---------------------------------------------------------------------------

    def _run(self, t: np.ndarray) -> np.ndarray:
        """Run (stretch between cusps) driven at times ``t``; at a cusp's instant, the next."""
        return np.searchsorted(self._profile.cusp_times, t, side="right")

    def _at(self, t: ArrayLike):
        t = np.asarray(t, dtype=float)
        if t.ndim == 0:  # a controller asks evaluate, heading and curvature at one instant in
            # turn: the last instant's geometry is kept (the arrays are never written to)
            last = self._last
            if last is not None and last[0] == float(t):
                return last[1]
        s = self._profile.evaluate(t.ravel())
        run = self._run(t.ravel())
        out = t.shape, s, run, self._geo.evaluate(s[0], run)
        if t.ndim == 0:
            _set(self, "_last", (float(t), out))
        return out

    def evaluate(self, t: ArrayLike) -> np.ndarray:
        """Position and time derivatives of orders 0..4, shape ``np.shape(t) + (5, 2)``.

        With the arc-length derivatives ``g' = T``, ``g'' = kappa N``,
        ``g''' = kappa' N - kappa^2 T``, ``g'''' = (kappa'' - kappa^3) N - 3 kappa kappa' T`` and
        the time derivatives ``s1..s4`` of the arc length, by Faa di Bruno:
        ``P' = g' s1``, ``P'' = g'' s1^2 + g' s2``, ``P''' = g''' s1^3 + 3 g'' s1 s2 + g' s3``,
        ``P'''' = g'''' s1^4 + 6 g''' s1^2 s2 + g'' (3 s2^2 + 4 s1 s3) + g' s4``.
        """
        shape, (_, s1, s2, s3, s4), _, (g, psi, k, k1, k2) = self._at(t)
        tan = np.stack([np.cos(psi), np.sin(psi)], axis=-1)
        nor = np.stack([-tan[:, 1], tan[:, 0]], axis=-1)
        c = [x[:, None] for x in (s1, s2, s3, s4, k, k1, k2)]
        s1, s2, s3, s4, k, k1, k2 = c
        g1, g2 = tan, k * nor
        g3 = k1 * nor - k**2 * tan
        g4 = (k2 - k**3) * nor - 3 * k * k1 * tan
        out = np.empty((g.shape[0], N_DERIVATIVES, 2))
        out[:, 0] = g
        out[:, 1] = g1 * s1
        out[:, 2] = g2 * s1**2 + g1 * s2
        out[:, 3] = g3 * s1**3 + 3 * g2 * s1 * s2 + g1 * s3
        out[:, 4] = g4 * s1**4 + 6 * g3 * s1**2 * s2 + g2 * (3 * s2**2 + 4 * s1 * s3) + g1 * s4
        return out.reshape(shape + (N_DERIVATIVES, 2))

    def direction(self, t: ArrayLike) -> np.ndarray:
        """+1.0 where the vehicle drives forwards along the route at ``t``, -1.0 where it
        reverses (heading against the motion of P); same shape as ``t``. At a cusp's instant,
        the direction of the leg that leaves it; before the start and after the end, the first
        and the last leg's."""
        t = np.asarray(t, dtype=float)
        return self._run_sign[self._run(t.ravel())].reshape(t.shape)

    def arc_length(self, t: ArrayLike) -> np.ndarray:
        """Route arc length run by P at ``t`` [m] (monotone, through cusps); same shape as t."""
        t = np.asarray(t, dtype=float)
        return self._profile.evaluate(t.ravel())[0].reshape(t.shape)

    def heading(self, t: ArrayLike) -> np.ndarray:
        """The vehicle's (tractor's) heading at ``t`` [rad], continuous, also through cusps and
        stops: the motion's heading on forward legs, it plus pi on reverse ones."""
        t = np.asarray(t, dtype=float)
        shape, _, run, (_, psi, *_) = self._at(t)
        return (psi - np.pi * (self._run_sign[run] < 0)).reshape(shape)

    def curvature(self, t: ArrayLike) -> np.ndarray:
        """Signed curvature of the route at ``t`` [1/m] (d heading / d arc length, positive
        turning left in the direction of motion); same shape as ``t``."""
        t = np.asarray(t, dtype=float)
        shape, _, _, (_, _, k, _, _) = self._at(t)
        return k.reshape(shape)

    def backwards(self) -> Route:
        """The same route driven in the other gear (every leg's direction flipped)."""
        return dataclasses.replace(self, gear="forward" if self.gear == "reverse" else "reverse")

    def __repr__(self) -> str:
        fields = ", ".join(f"{f.name}={getattr(self, f.name)!r}" for f in dataclasses.fields(self)
                           if f.init and f.name != "points")
        return f"Route(points=<{len(self.points)} x 2>, {fields})"

    def describe(self) -> str:
        n_rev = int(np.sum(self._leg_sign < 0))
        n_cusp = self._profile.stop_times.size - (2 if self.stop_at_ends else 0)
        return (f"Route: {len(self.points)} points, {self.length:.4g} m, min radius "
                f"{self.min_radius:g} m, {n_rev} of {len(self.points) - 1} legs reversed, "
                f"{n_cusp} cusps, {self.speed:g} m/s, {self.duration:.4g} s")


def _corner_shapes(delta: np.ndarray, radius: float, lt: float) -> tuple[np.ndarray, ...]:
    """``(setback e, plateau curvature |kp|, plateau length la)`` of corners turning by
    ``delta`` [rad] (``0 < |delta| < pi``) at ``radius`` with blends of length ``lt``.

    The turn is ``kp (lt + la)`` (each blend turns ``kp lt / 2``). The chord of the symmetric
    corner, ``D = integral (cos psi, sin psi) ds``, has length ``2 e cos(delta / 2)``.
    """
    turn = np.abs(delta)
    plateau = turn * radius >= lt
    kp = np.where(plateau, 1.0 / radius, turn / max(lt, 1e-300))
    la = np.where(plateau, turn * radius - lt, 0.0)
    length = 2 * lt + la
    starts = np.concatenate([[0.0], np.cumsum(length)[:-1]])
    geo = _Pieces([(s0, (0.0, 0.0), 0.0, k, lt, a) for s0, k, a in zip(starts, kp, la,
                                                                        strict=True)])
    chord = geo.ends()
    return np.hypot(*chord.T) / (2 * np.cos(turn / 2)), kp, la


def corner_geometry(delta, min_radius: float, transition_length: float
                    ) -> tuple[np.ndarray, np.ndarray]:
    """The setback ``e`` [m] (from the waypoint to where the corner leaves and rejoins its legs)
    and the arc length [m] of the corners :class:`Route` builds for turns ``delta`` [rad]
    (``0 < |delta| < pi``, array_like) at ``min_radius`` with blends of ``transition_length``:
    the route's own construction, vectorised (what an optimiser of a route's corners needs)."""
    d = np.atleast_1d(np.asarray(delta, dtype=float))
    e, _, la = _corner_shapes(d, float(min_radius), float(transition_length))
    return e, 2.0 * float(transition_length) + la
