"""Cusps of the reference: where a path's direction flips and P stops (docs/reversing.md).

At a cusp ``t_c`` the vehicle stops and changes gear: ``v_r = sigma |P'|`` passes through zero
(smoothly: sigma flips where ``|P'|`` vanishes), ``phi_r = atan2(P') (+ pi in reverse)`` is
continuous (the tangent turns by pi as the gear does), and ``w1_r = kappa |P'|`` tends to zero. In
time derivatives eq. 14's ``z = d w1_r / (2 v_r)`` is 0/0 there, but in the path's geometry it is
``z = d c / 2`` with ``c = w1_r / v_r`` the curvature as the vehicle sees it (yaw per metre driven,
signed by the gear), finite on both sides.

The planner therefore evaluates the formulas of :mod:`~trailersim.reference.planners` at two
anchors ``t_c -+ delta``, where ``|P'|`` is 1e-2 of the path's largest speed (closer, the
cancellation in the time derivative of eq. 16, which divides by ``v_r^3``, grows as ``1/v_r^4``),
and interpolates every derived quantity (v_r, phi_r, w1_r and their rates, z, eq. 14's hitch
angle, w2_r and its rate) between them inside ``(t_c - delta, t_c + delta)``: by cubic Hermite
where the derivative is planned too (``phi_r`` with ``w1_r``, the hitch angle with
``w1_r - w2_r``, ...), linearly otherwise; positions are the path's own. It requires ``c``
continuous through the cusp (eq. 14's hitch angle would jump otherwise): a route that reverses
back along the curve it came on has that by construction.

The exact planner (:func:`exact_through_cusps`) puts K_r at the chord d behind the vehicle's
heading: the latest earlier time with ``|P(t) - P(s*)| = d`` in forward runs, the earliest later
one in reverse runs. Its trailer part (the chord angle, ``s*'``, ``w2_r`` and its rate) has no
0/0 at a stop; only the tractor part is interpolated through the window. It requires the path to
retrace itself within d of every cusp (both searches then give the same K_r at the cusp) and to
keep moving at its ends; otherwise PathError in one line.
"""

from __future__ import annotations

import math

import numpy as np

from trailersim.errors import PathError
from trailersim.reference.planners import (
    _fmt_where,
    _paper_trailer,
    _paper_z,
    _solve_grid,
    _solve_grid_ahead,
    _Tractor,
    _tractor,
    _Trailer,
)

_BISECTIONS = 60
_ANCHOR_SPEED = 1e-2  # |P'| at the anchors t_c -+ delta, relative to the largest speed
_MAX_HITCH_JUMP = 1e-3  # [rad] eq. 14's hitch angle must be continuous through a cusp
_MAX_HEADING_JUMP = 0.1  # [rad] across the window: phi_r is continuous through a true cusp
_MAX_WINDOW = 2.0  # [s] the widest window planned by interpolation at a cusp


def directions(path: object, t: np.ndarray) -> np.ndarray | None:
    """``path.direction(t)`` checked (+-1.0, the shape of t), or None without one."""
    direction = getattr(path, "direction", None)
    if not callable(direction):
        return None
    s = np.asarray(direction(t), dtype=float)
    if s.shape != t.shape or not np.all((s == 1.0) | (s == -1.0)):
        raise PathError(
            f"path.direction(t) must return +1.0 or -1.0 for each time (shape {t.shape}), got "
            f"{np.unique(s)[:4].tolist()} of shape {s.shape}")
    return s


def find_cusps(path: object, t: np.ndarray, D: np.ndarray, signs: np.ndarray,
               v_max: float) -> tuple[np.ndarray, float]:
    """The cusp times (where the direction flips, by bisection on ``direction``) and the half
    width ``delta`` [s] of the window planned by interpolation; PathError where P does not stop
    at a flip."""
    flips = np.flatnonzero(signs[1:] != signs[:-1])
    cusps, widths = [], []
    for i in flips:
        lo, hi = float(t[i]), float(t[i + 1])
        s_lo = signs[i]
        for _ in range(_BISECTIONS):
            mid = 0.5 * (lo + hi)
            if float(np.asarray(path.direction(np.array([mid])))[0]) == s_lo:
                lo = mid
            else:
                hi = mid
        tc = 0.5 * (lo + hi)
        Dc = np.asarray(path.evaluate(np.array([tc])), dtype=float)[0]
        speed = float(np.hypot(*Dc[1]))
        if not speed <= 1e-6 * v_max:
            raise PathError(
                f"the path's direction flips at {_fmt_where(tc, Dc[0])} while P moves at "
                f"{speed:.3g} m/s: at a cusp P must stop (|dP/dt| -> 0); slow the path to a "
                "stop where it changes direction")
        widths.append(_window(path, tc, _ANCHOR_SPEED * v_max))
        cusps.append(tc)
    return np.array(cusps), (min(widths) if widths else 0.0)


def _speed(path: object, t: float) -> float:
    return float(np.hypot(*np.asarray(path.evaluate(np.array([t])), dtype=float)[0, 1]))


def _window(path: object, tc: float, target: float) -> float:
    """The half width ``delta`` [s] at which P's speed has come back to ``target`` on both sides
    of the cusp at ``tc``: found by doubling and bisection, whatever the order at which the
    speed vanishes (linearly when P brakes at a finite rate, as ``|t - t_c|^4`` for a profile
    that also ends the braking smoothly, as a route's does); at most :data:`_MAX_WINDOW`."""

    def reached(delta: float) -> bool:
        return min(_speed(path, tc - delta), _speed(path, tc + delta)) >= target

    hi = 1e-3
    while not reached(hi) and hi < _MAX_WINDOW:
        hi = min(2.0 * hi, _MAX_WINDOW)
    if not reached(hi):
        return _MAX_WINDOW
    lo = 0.0
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if reached(mid) else (mid, hi)
    return max(hi, 1e-6)


def _anchors(path: object, d: float, tc: float, delta: float):
    ta = np.array([tc - delta, tc + delta])
    Da = np.asarray(path.evaluate(ta), dtype=float)
    with np.errstate(all="ignore"):
        tra = _tractor(Da, np.asarray(path.direction(ta), dtype=float))
        return Da, tra, _paper_z(tra, d), _paper_trailer(tra, d)


def check_continuity(path: object, d: float, cusps: np.ndarray, delta: float) -> None:
    """PathError where the heading or eq. 14's hitch angle (``arcsin z``, ``z = d c / 2``) jumps
    at a cusp."""
    for tc in cusps:
        Da, tra, za, _ = _anchors(path, d, float(tc), delta)
        turn = float(abs((tra.phi_wrapped[1] - tra.phi_wrapped[0] + math.pi) % (2 * math.pi)
                         - math.pi))
        if not turn <= _MAX_HEADING_JUMP:
            raise PathError(
                f"at the cusp at {_fmt_where(float(tc), Da[0, 0])} the heading phi_r turns by "
                f"{turn:.3g} rad: P must come back along its tangent where the direction flips "
                "(a cusp), not go on or turn away")
        hitch = np.arcsin(np.clip(za, -1.0, 1.0))
        jump = float(abs(hitch[1] - hitch[0]))
        if not jump <= _MAX_HITCH_JUMP:
            raise PathError(
                f"at the cusp at {_fmt_where(float(tc), Da[0, 0])} eq. 14's hitch angle jumps "
                f"by {jump:.3g} rad: the curvature the vehicle sees (w1_r / v_r = 1/turning "
                "radius, signed by the gear) must be continuous through a cusp, e.g. reverse "
                "back along the curve driven in on")


#: Pairs (quantity, its time derivative) interpolated by cubic Hermite through a cusp's window;
#: the rest (v_ddot, w1_ddot, w2_dot, z) linearly.
_HERMITE = (("phi_wrapped", "w1"), ("v", "v_dot"), ("v_dot", "v_ddot"), ("w1", "w1_dot"),
            ("w1_dot", "w1_ddot"))


def _hermite(x: np.ndarray, h: float, f0, m0, f1, m1) -> np.ndarray:
    x2, x3 = x * x, x * x * x
    return ((2 * x3 - 3 * x2 + 1) * f0 + (x3 - 2 * x2 + x) * h * m0
            + (-2 * x3 + 3 * x2) * f1 + (x3 - x2) * h * m1)


def patch(path: object, d: float, tt: np.ndarray, tr: _Tractor, z: np.ndarray,
          trailer: _Trailer, cusps: np.ndarray, delta: float):
    """``(tr, z, trailer)`` with their values inside ``(t_c - delta, t_c + delta)`` of every cusp
    interpolated between the anchors (see the module docstring): cubic Hermite for the
    quantities whose derivative is planned too (so that, e.g., d phi_r / dt = w1_r holds there to
    the interpolation's order), linear for the rest. ``z`` and ``trailer`` None (the exact
    planner): the tractor part only."""
    near = [(float(tc), np.flatnonzero(np.abs(tt - tc) < delta)) for tc in cusps]
    near = [(tc, idx) for tc, idx in near if idx.size]
    if not near:
        return tr, z, trailer
    trf = {k: np.array(v, dtype=float) for k, v in tr._asdict().items()}
    tlf = {} if trailer is None else {k: np.array(v, dtype=float)
                                      for k, v in trailer._asdict().items() if v is not None}
    z = None if z is None else np.array(z, dtype=float)
    h = 2.0 * delta
    for tc, idx in near:
        _, tra, za, tla = _anchors(path, d, tc, delta)
        x = (tt[idx] - (tc - delta)) / h
        done = set()
        for name, rate in _HERMITE:
            f0, f1 = getattr(tra, name)
            if name == "phi_wrapped":  # continuous: the short way round, then wrapped
                f1 = f0 + (f1 - f0 + math.pi) % (2.0 * math.pi) - math.pi
            m0, m1 = getattr(tra, rate)
            val = _hermite(x, h, f0, m0, f1, m1)
            if name == "phi_wrapped":
                val = np.arctan2(np.sin(val), np.cos(val))
            trf[name][idx] = val
            done.add(name)
        for name in set(trf) - done:
            a0, a1 = getattr(tra, name)
            trf[name][idx] = a0 + x * (a1 - a0)
        if trailer is None:  # the exact planner: the tractor part only
            continue
        # eq. 14's hitch arcsin z, whose rate is w1_r - w2_r, and w2_r with its rate
        g0, g1 = tla.hitch_or_theta
        q0, q1 = tra.w1 - tla.w2
        tlf["hitch_or_theta"][idx] = _hermite(x, h, g0, q0, g1, q1)
        w0, w1_ = tla.w2
        r0, r1 = tla.w2_dot
        tlf["w2"][idx] = _hermite(x, h, w0, r0, w1_, r1)
        tlf["w2_dot"][idx] = r0 + x * (r1 - r0)
        z[idx] = za[0] + x * (za[1] - za[0])
    if trailer is None:
        return _Tractor(**trf), None, None
    return _Tractor(**trf), z, _Trailer(**{**trailer._asdict(), **tlf})


class EndStops:
    """``path`` with the stops at its ends planned as cusps (docs/reversing.md).

    A route that starts or ends at rest has ``|P'| = 0`` there, where the reference's formulas are
    0/0 as at a cusp. Beyond such an end the path is mirrored — ``P(t_e - τ) = P(t_e + τ)``, the
    odd time derivatives negated, the gear flipped — so that the end becomes a cusp of the
    extended path: P comes in along the first (last) leg and leaves along it, and the cusp's
    window plans the end from the path's geometry. Inside ``[0, duration]`` the path is the
    given one. Other attributes are the wrapped path's.
    """

    def __init__(self, path: object, ends: tuple[float, ...]) -> None:
        self._inner = path
        self._ends = tuple(float(e) for e in ends)

    def __getattr__(self, name: str):
        return getattr(self._inner, name)

    def __repr__(self) -> str:
        return repr(self._inner)

    def _map(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        tm = np.array(t, dtype=float)
        flip = np.zeros(tm.shape, dtype=bool)
        for e in self._ends:
            m = (tm < e) if e == 0.0 else (tm > e)
            tm = np.where(m, 2.0 * e - tm, tm)
            flip |= m
        return tm, flip

    def evaluate(self, t) -> np.ndarray:
        tm, flip = self._map(np.asarray(t, dtype=float))
        D = np.array(self._inner.evaluate(tm), dtype=float)
        for order in (1, 3):  # odd time derivatives change sign in the mirror
            D[..., order, :] = np.where(flip[..., None], -D[..., order, :], D[..., order, :])
        return D

    def direction(self, t) -> np.ndarray:
        tm, flip = self._map(np.asarray(t, dtype=float))
        s = np.asarray(self._inner.direction(tm), dtype=float)
        return np.where(flip, -s, s)


def stopped_ends(path: object, T: float, D: np.ndarray, v_max: float) -> tuple[float, ...]:
    """The ends of ``path`` within the reference's span ``[0, T]`` where P is at rest (the
    start, and the path's end when the reference reaches it); ``D`` is the path on the grid."""
    tol = 1e-6 * v_max
    ends = []
    if float(np.hypot(*D[0, 1])) <= tol:
        ends.append(0.0)
    end = getattr(path, "duration", None)
    if end is not None and float(end) <= T * (1 + 1e-12):
        De = np.asarray(path.evaluate(np.array([float(end)])), dtype=float)[0]
        if float(np.hypot(*De[1])) <= tol:
            ends.append(float(end))
    return tuple(ends)


def window(path: object, tc: float, v_max: float) -> float:
    """The half width of the window planned by interpolation at the cusp at ``tc``."""
    return _window(path, tc, _ANCHOR_SPEED * v_max)


# -- the exact planner through cusps ---------------------------------------------------------------

_MAX_CUSP_MISMATCH = 1e-6  # [d] the two searches must find the same K_r at a cusp


def exact_through_cusps(path: object, evaluate_checked, d: float, t: np.ndarray, D: np.ndarray,
                        dt: float, cusps: np.ndarray, v_max: float):
    """The exact planner's s* on the grid of a path with cusps: K_r = P(s*) at the chord d
    **behind the vehicle's heading**, i.e. the latest earlier time with |P(t) − P(s*)| = d in
    forward runs and the earliest later time in reverse runs, each run (stretch between two
    cusps) searched apart. At a cusp both searches must give the same point, which they do where
    the path retraces itself within d of it (a route's cusp between two collinear legs, the
    forward leg into it at least d long); PathError in one line where they differ.

    Returns ``(s, path.evaluate(s), runs)``: ``runs`` the run of each grid node.
    """
    for end in (t[0], t[-1]):
        if np.any(cusps == end):
            D_end = evaluate_checked(np.array([end]), "at an end at rest")
            raise PathError(
                f"exact planner: the path is at rest at its {'start' if end == t[0] else 'end'} "
                f"{_fmt_where(float(end), D_end[0, 0])}, so it does not extend d = {d:g} m "
                "behind the vehicle there (the trailer point would be in front of it); use "
                "planner='paper', or a path that keeps moving at its ends (a Route with "
                "stop_at_ends = false)")
    runs = np.searchsorted(cusps, t, side="right")
    signs = directions(path, t)
    floor = _ANCHOR_SPEED * v_max  # the look-back's node spacing where P stops among the nodes
    s, Ds = np.empty(t.size), np.empty(D.shape)
    for r in np.unique(runs):
        idx = np.flatnonzero(runs == r)
        if signs[idx[0]] > 0:
            s[idx], Ds[idx] = _solve_grid(path, evaluate_checked, d, t[idx], D[idx],
                                          _tractor(D[idx]), dt, floor)
        else:
            s[idx], Ds[idx] = _solve_grid_ahead(path, evaluate_checked, d, t[idx], dt, floor)
    for tc in cusps:
        if not t[0] < tc < t[-1]:
            continue  # an end at rest: only one side is driven
        one = np.array([float(tc)])
        Dc = evaluate_checked(one, "at a cusp")
        _, behind = _solve_grid(path, evaluate_checked, d, one, Dc, _tractor(Dc), dt, floor)
        _, ahead = _solve_grid_ahead(path, evaluate_checked, d, one, dt, floor)
        gap = float(np.hypot(*(behind[0, 0] - ahead[0, 0])))
        if not gap <= _MAX_CUSP_MISMATCH * d:
            raise PathError(
                f"exact planner: at the cusp at {_fmt_where(float(tc), Dc[0, 0])} the trailer "
                f"point at the chord d = {d:g} m before the stop, {_xy(behind[0, 0])}, and after "
                f"it, {_xy(ahead[0, 0])}, differ by {gap:.3g} m: the path must retrace itself "
                "within d of a cusp (K_r would jump); use planner='paper'")
    return s, Ds, runs


def _xy(p: np.ndarray) -> str:
    return f"({p[0]:.6g}, {p[1]:.6g}) m"


def check_exact_side(t: np.ndarray, D: np.ndarray, phi: np.ndarray, theta: np.ndarray) -> None:
    """PathError where the exact planner's K_r is not behind the vehicle's heading,
    |φr − θr| ≥ π/2: at an end at rest, or at a cusp where the route turns back at its far end,
    the path does not reach d behind the vehicle and the chord finds a point in front of it."""
    hitch = np.abs((phi - theta + math.pi) % (2.0 * math.pi) - math.pi)
    bad = np.flatnonzero(~(hitch < 0.5 * math.pi))
    if bad.size:
        i = int(bad[0])
        raise PathError(
            f"exact planner: at {_fmt_where(float(t[i]), D[i, 0])} the trailer point on the "
            f"path at the chord d would be in front of the vehicle (hitch angle "
            f"{math.degrees(hitch[i]):.4g} deg): the path does not extend d behind the vehicle "
            "there (an end at rest, or a cusp at the route's far end); use planner='paper'")


def exact_guess(t: np.ndarray, s: np.ndarray, s_dot: np.ndarray, runs: np.ndarray,
                cusps: np.ndarray, tt: np.ndarray) -> np.ndarray:
    """The starting guess of s* at times ``tt`` through cusps: the cubic Hermite interpolant of
    the grid's s* and ds*/dt between two nodes of the run of ``tt``, or the linear extension
    from the one node of that run where the interval straddles a cusp (s* jumps there)."""
    run = np.searchsorted(cusps, tt, side="right")
    j = np.clip(np.searchsorted(t, tt, side="right") - 1, 0, t.size - 2)
    h = t[j + 1] - t[j]
    x = np.clip((tt - t[j]) / h, 0.0, 1.0)
    x2, x3 = x * x, x * x * x
    herm = ((2 * x3 - 3 * x2 + 1) * s[j] + (x3 - 2 * x2 + x) * h * s_dot[j]
            + (-2 * x3 + 3 * x2) * s[j + 1] + (x3 - x2) * h * s_dot[j + 1])
    left = s[j] + s_dot[j] * (tt - t[j])
    right = s[j + 1] + s_dot[j + 1] * (tt - t[j + 1])
    same_left, same_right = runs[j] == run, runs[j + 1] == run
    guess = np.where(same_left & same_right, herm, np.where(same_left, left, right))
    guess = np.where(tt < t[0], s[0] + s_dot[0] * (tt - t[0]), guess)
    return np.where(tt > t[-1], s[-1] + s_dot[-1] * (tt - t[-1]), guess)
