"""The two trailer planners of :class:`~trailersim.reference.ReferenceTrajectory`, and the
tractor part they share (eqs. 10-16).

Pure, vectorised formulas (no branch choice of the angles, no validation of the path) and, for
the exact planner, the solvers of its trailer point s* on the construction grid and at
arbitrary times.

Tractor part (both planners, eqs. 10-11, 15)::

    v_r = |dP/dt|,   phi_r = atan2(dy_r/dt, dx_r/dt),   w1_r = (x' y'' - y' x'') / v_r^2
    dv_r/dt = (x' x'' + y' y'') / v_r,
    dw1_r/dt = (x' y''' - y' x''') / v_r^2 - 2 (P'.P'') w1_r / v_r^2

Two planners for the trailer
----------------------------
``planner="paper"`` (eqs. 12, 14, 16): ``theta_r = phi_r - arcsin(d w1_r / (2 v_r))``: the
trailer is set as the chord of the *osculating* circle of the path at P, so that on a circle both
P and K lie on it. It needs ``|d w1_r / (2 v_r)| < 1`` (turning radius above d/2).
``K_r = P_r - d (cos theta_r, sin theta_r)`` (eq. 12) is exactly on the path only where the
curvature is constant; on the paper's lotus it leaves the path by a few centimetres (measured in
the tests: up to 2.92 cm, near t = 27.9 s; docs/model.md §11.3).

``planner="exact"`` (same-path planner): ``K_r = P(s*)`` with ``s* < t`` the latest earlier time at
which the chord distance ``|P(t) - P(s*)|`` equals d, and ``theta_r`` the direction of that chord,
``atan2(P(t) - P(s*))``. K_r is on the path by construction. Differentiating
``|P(t) - P(s)|^2 = d^2`` with ``Delta = P(t) - P(s)``::

    ds/dt  = (Delta . P'(t)) / (Delta . P'(s))
    Delta' = P'(t) - P'(s) ds/dt
    d2s/dt2 = (|Delta'|^2 + Delta . P''(t) - (Delta . P''(s)) (ds/dt)^2) / (Delta . P'(s))
    Delta'' = P''(t) - P''(s) (ds/dt)^2 - P'(s) d2s/dt2
    w2_r = (Delta x Delta') / d^2,     dw2_r/dt = (Delta x Delta'') / d^2

(``x`` the planar cross product). It needs only second derivatives of the path, no curvature
condition, but an s* must exist (the path must get d away from P going back), and the chord
must cross the path transversally at K_r (``Delta . P'(s*) > 0``). On a circle the two planners
coincide (``phi_r - theta_r = arcsin(d / 2R)``). For ``t`` near 0, ``s* < 0``: the path is
evaluated before its start (see :mod:`trailersim.paths`).

Reverse gear (a path's ``direction(t) = -1``, docs/model.md §4): ``v_r = -|P'|``,
``phi_r = atan2(P') + pi`` (:func:`_tractor` with ``sign``); eq. 14 with the signed v_r puts K_r
on the chord ahead of P along the motion; the exact planner takes the earliest later s* > t (the
look-back search on the time-mirrored path, :func:`_solve_grid_ahead`).

References
----------
.. [1] Liu, Yue, Guo, Zhang, "Trajectory planning and robust tracking control for a class of active
   articulated tractor-trailer vehicle with on-axle structure", European Journal of Control (2020),
   doi:10.1016/j.ejcon.2019.12.003. Eqs. 10-16.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import NamedTuple

import numpy as np

from trailersim.errors import PathError

_MAX_GRID_POINTS = 4_000_001  # largest reference grid, also before t = 0 (exact planner)
_LOOKBACK = 10.0  # the exact planner searches s* within this many d of arc length behind P
_NEWTON_MAX_AT = 8  # Newton steps for s* in .at at most (from a grid-interpolated guess)
_NEWTON_STEP_TOL = 1e-9  # [s] an element stops after a Newton step smaller than this
_MIN_TRANSVERSALITY = 1e-3  # cos of the angle between chord and path at K_r


# --------------------------------------------------------------------------------------------
# pure, vectorised formulas (no branch choice, no validation)


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return a[..., 0] * b[..., 0] + a[..., 1] * b[..., 1]


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


class _Tractor(NamedTuple):
    v: np.ndarray
    phi_wrapped: np.ndarray
    w1: np.ndarray
    v_dot: np.ndarray
    w1_dot: np.ndarray
    v_ddot: np.ndarray
    w1_ddot: np.ndarray


def _tractor(D: np.ndarray, sign: float | np.ndarray | None = None) -> _Tractor:
    """Eqs. 10, 11, 15 and the second derivatives of v_r and w1_r, from ``D = path.evaluate``.

    ``sign = -1.0`` drives the path in reverse gear: ``v_r = -|P'|`` (with its derivatives) and
    ``phi_r = atan2(P') + pi``; ``w1_r`` and its derivatives, the rates of the tangent angle, are
    the same either way. An array of +-1.0 (the shape of ``D[..., 0, 0]``) gives the gear per
    time (a path with cusps). ``None`` (forwards) leaves the forward formulas untouched.
    """
    P1, P2, P3, P4 = D[..., 1, :], D[..., 2, :], D[..., 3, :], D[..., 4, :]
    n = _dot(P1, P1)  # v^2
    v = np.sqrt(n)  # eq. 10
    phi = np.arctan2(P1[..., 1], P1[..., 0])  # eq. 10
    if sign is not None and np.ndim(sign) > 0:  # the gear per time
        v = v * sign
        phi = np.where(sign < 0, np.where(phi > 0.0, phi - math.pi, phi + math.pi), phi)
    elif sign is not None and sign < 0:  # reverse gear: the heading against the motion
        v = -v
        phi = np.where(phi > 0.0, phi - math.pi, phi + math.pi)
    p12 = _dot(P1, P2)  # n'/2
    m2 = _dot(P2, P2) + _dot(P1, P3)  # n''/2
    c0 = _cross(P1, P2)  # x'y'' - y'x''
    c1 = _cross(P1, P3)  # its derivative
    c2 = _cross(P2, P3) + _cross(P1, P4)  # its second derivative
    w1 = c0 / n  # eq. 11
    v_dot = p12 / v  # eq. 15
    w1_dot = c1 / n - 2.0 * p12 * c0 / n**2  # eq. 15
    v_ddot = (m2 - v_dot**2) / v
    w1_ddot = c2 / n - 4.0 * c1 * p12 / n**2 - 2.0 * c0 * m2 / n**2 + 8.0 * c0 * p12**2 / n**3
    return _Tractor(v, phi, w1, v_dot, w1_dot, v_ddot, w1_ddot)


class _Trailer(NamedTuple):
    hitch_or_theta: np.ndarray  # paper: arcsin(z) = phi - theta; exact: wrapped theta
    w2: np.ndarray
    w2_dot: np.ndarray
    x2: np.ndarray | None
    y2: np.ndarray | None


def _paper_z(tr: _Tractor, d: float) -> np.ndarray:
    """``z = d w1_r / (2 v_r)`` = d / (2 x signed turning radius); eq. 14 needs |z| < 1."""
    return d * tr.w1 / (2.0 * tr.v)


def _paper_trailer(tr: _Tractor, d: float) -> _Trailer:
    """Eqs. 14, 16 and the time derivative of eq. 16."""
    z = _paper_z(tr, d)
    a = tr.w1_dot * tr.v - tr.v_dot * tr.w1
    a_dot = tr.w1_ddot * tr.v - tr.v_ddot * tr.w1
    z_dot = 0.5 * d * a / tr.v**2
    z_ddot = 0.5 * d * (a_dot / tr.v**2 - 2.0 * tr.v_dot * a / tr.v**3)
    root = np.sqrt(1.0 - z * z)
    hitch = np.arcsin(z)  # eq. 14: theta_r = phi_r - arcsin(z)
    w2 = tr.w1 - z_dot / root  # eq. 16
    w2_dot = tr.w1_dot - z_ddot / root - z * z_dot**2 / root**3  # d/dt of eq. 16
    return _Trailer(hitch, w2, w2_dot, None, None)


class _Exact(NamedTuple):
    theta_wrapped: np.ndarray
    w2: np.ndarray
    w2_dot: np.ndarray
    s_dot: np.ndarray
    transversality: np.ndarray
    x2: np.ndarray
    y2: np.ndarray
    s_ddot: np.ndarray


def _exact_trailer(D: np.ndarray, Ds: np.ndarray) -> _Exact:
    """Exact planner at times t (``D = path.evaluate(t)``) with ``Ds = path.evaluate(s*)``."""
    P0, P1, P2 = D[..., 0, :], D[..., 1, :], D[..., 2, :]
    Q0, Q1, Q2 = Ds[..., 0, :], Ds[..., 1, :], Ds[..., 2, :]
    delta = P0 - Q0
    dd = _dot(delta, delta)  # = d^2
    a = _dot(delta, Q1)  # > 0 at a transversal crossing
    s_dot = _dot(delta, P1) / a
    delta1 = P1 - Q1 * s_dot[..., None]
    s_ddot = (_dot(delta1, delta1) + _dot(delta, P2) - _dot(delta, Q2) * s_dot**2) / a
    delta2 = P2 - Q2 * (s_dot**2)[..., None] - Q1 * s_ddot[..., None]
    cr1 = _cross(delta, delta1)
    w2 = cr1 / dd
    # (the second term vanishes on the constraint |Delta| = d; kept for exactness off it)
    w2_dot = _cross(delta, delta2) / dd - 2.0 * cr1 * _dot(delta, delta1) / dd**2
    theta = np.arctan2(delta[..., 1], delta[..., 0])
    trans = a / np.sqrt(dd * _dot(Q1, Q1))
    return _Exact(theta, w2, w2_dot, s_dot, trans, Q0[..., 0], Q0[..., 1], s_ddot)


def _fmt_where(t: float, xy: np.ndarray) -> str:
    return f"t={t:.6g} s (x={xy[0]:.6g} m, y={xy[1]:.6g} m)"


# --------------------------------------------------------------------------------------------
# paper planner (eq. 14): where it exists


def _check_radius(t: np.ndarray, D: np.ndarray, tr: _Tractor, d: float,
                  z: np.ndarray | None = None) -> None:
    """PathError at the first grid node where eq. 14 does not exist (turning radius <= d/2);
    ``z`` as planned (at cusps, docs/reversing.md), or computed from ``tr``."""
    z = _paper_z(tr, d) if z is None else z
    bad = np.flatnonzero(~(np.abs(z) < 1.0))
    if bad.size:
        i = int(bad[0])
        radius = float(abs(tr.v[i]) / abs(tr.w1[i]))
        half = d / 2.0
        raise PathError(
            f"the path's turning radius {radius:.4g} m at {_fmt_where(t[i], D[i, 0])} is not "
            f"above d/2 = {half:g} m: eq. 14 (planner 'paper') needs |d w1_r / (2 v_r)| < 1 "
            f"(here {abs(z[i]):.4g}); increase the turning radius above d/2 = {half:g} m or "
            "use a smaller d"
        )


# --------------------------------------------------------------------------------------------
# exact planner: s* on the grid and at arbitrary times


def _solve_grid(
    path: object,
    evaluate_checked: Callable[[np.ndarray, str], np.ndarray],
    d: float,
    t: np.ndarray,
    D: np.ndarray,
    tr: _Tractor,
    dt: float,
    v_floor: float = 0.0,
) -> tuple[np.ndarray, np.ndarray]:
    """s* on the grid: march back node by node to bracket, then safeguarded Newton.

    ``evaluate_checked(t, where)`` evaluates the path with its output validated (shape,
    finiteness), ``where`` naming the times in the error message. ``v_floor`` [m/s] bounds the
    speed that sets the spacing of the look-back's nodes from below (where P stops at a cusp
    among the nodes, its speed there is 0).
    """
    lookback = _LOOKBACK * d
    # Extend the grid before t = 0 until it covers `lookback` of arc length.
    back_t: list[np.ndarray] = []
    back_D: list[np.ndarray] = []
    covered, t_end = 0.0, float(t[0])
    v_min = max(float(np.min(np.abs(tr.v))), v_floor)
    n_back = 0
    for _ in range(64):
        step = v_min * dt  # [m] arc length per node, at the slowest
        if not step > 0.0 or n_back >= _MAX_GRID_POINTS:
            break  # hopeless (or too costly) to cover the look-back: decided below
        nodes = 1.2 * (lookback - covered) / step  # (inf if step is subnormal)
        m = int(min(max(math.ceil(min(nodes, 1e9)), 16), 200_000))
        tb = t_end - dt * np.arange(1, m + 1)
        Db = evaluate_checked(
            tb, f"before t=0 (the exact planner looks back up to {_LOOKBACK:g} d of path)"
        )
        back_t.append(tb)
        back_D.append(Db)
        n_back += m
        vb = np.hypot(Db[:, 1, 0], Db[:, 1, 1])
        covered += float(np.sum(vb)) * dt
        t_end = float(tb[-1])
        if covered >= lookback:
            break
    if not covered >= d:  # the chord |P(0) - P(s)| is at most the arc length: no s* at 0
        raise PathError(
            f"exact planner: no trailer point s* exists at {_fmt_where(0.0, D[0, 0])}: going "
            f"back {n_back} grid steps of {dt:.3g} s before t=0, the path covers only "
            f"{covered:.3g} m of arc length, less than d = {d:g} m (speed down to "
            f"{v_min:.3g} m/s): the path is too slow for its time span; use planner='paper', "
            "a longer duration or a faster path"
        )
    tb = np.concatenate(back_t)[::-1]
    Db = np.concatenate(back_D)[::-1]
    T_all = np.concatenate([tb, t])
    P_all = np.concatenate([Db[:, 0], D[:, 0]])
    v_all = np.concatenate([np.hypot(Db[:, 1, 0], Db[:, 1, 1]), tr.v])
    S_all = np.concatenate([[0.0], np.cumsum(0.5 * (v_all[1:] + v_all[:-1]) * dt)])
    off = tb.size
    n = t.size
    found = np.full(n, -1)
    active = np.arange(n)
    k = 0
    d2 = d * d
    while active.size:
        k += 1
        g = off + active
        j = g - k
        ok = j >= 0
        ok[ok] = S_all[g[ok]] - S_all[j[ok]] <= lookback
        if not np.all(ok):
            _raise_no_s(t, D, P_all, S_all, off, int(active[~ok][0]), lookback, d)
        diff = P_all[g] - P_all[j]
        hit = _dot(diff, diff) >= d2
        found[active[hit]] = j[hit]
        active = active[~hit]
    # Bracket [T_all[j], T_all[j+1]]: f = |P(t) - P(s)|^2 - d^2 >= 0 at j, < 0 at j + 1.
    P0 = D[:, 0]
    lo, hi = T_all[found], T_all[found + 1]
    dl, dh = P0 - P_all[found], P0 - P_all[found + 1]
    flo, fhi = _dot(dl, dl) - d2, _dot(dh, dh) - d2
    s = lo + (hi - lo) * flo / (flo - fhi)  # regula falsi start
    # A node whose iteration left (s, lo, hi) as they were is at its fixed point: every later
    # iteration would leave it there too, so only the others are evaluated again (most nodes
    # settle in a few iterations; the last few need dozens).
    act = np.arange(n)
    for _ in range(60):
        sa, la, ha = s[act], lo[act], hi[act]
        Ds = np.asarray(path.evaluate(sa), dtype=float)
        delta = P0[act] - Ds[:, 0]
        f = _dot(delta, delta) - d2
        fp = -2.0 * _dot(delta, Ds[:, 1])
        lo_new = np.where(f >= 0, sa, la)
        hi_new = np.where(f < 0, sa, ha)
        with np.errstate(all="ignore"):
            newton = sa - f / fp
        inside = (newton > lo_new) & (newton < hi_new)
        s_new = np.where(inside, newton, 0.5 * (lo_new + hi_new))
        step = np.max(np.abs(s_new - sa)) if act.size else 0.0
        s[act], lo[act], hi[act] = s_new, lo_new, hi_new
        moved = (s_new != sa) | (lo_new != la) | (hi_new != ha)
        act = act[moved]
        if step <= 1e-15 * max(1.0, float(np.max(np.abs(t)))) or not act.size:
            break
    Ds = np.asarray(path.evaluate(s), dtype=float)
    delta = P0 - Ds[:, 0]
    res = np.abs(np.sqrt(_dot(delta, delta)) - d)
    if np.max(res) > 1e-9 * d:  # pragma: no cover - safeguarded Newton always converges
        i = int(np.argmax(res))
        raise PathError(
            f"exact planner: s* did not converge at {_fmt_where(t[i], P0[i])} (chord "
            f"{np.sqrt(_dot(delta[i], delta[i])):.9g} m vs d = {d:g} m)"
        )
    return s, Ds


class _TimeMirror:
    """The path run backwards in time, ``P~(t) = P(-t)`` (k-th derivative times ``(-1)^k``): the
    exact planner's look-back search on it is the look-ahead search on ``P`` (reverse gear)."""

    _SIGNS = np.array([1.0, -1.0, 1.0, -1.0, 1.0])[:, None]

    def __init__(self, path: object) -> None:
        self.path = path

    def evaluate(self, t):
        return np.asarray(self.path.evaluate(-np.asarray(t, dtype=float)), dtype=float) * \
            self._SIGNS


def _solve_grid_ahead(
    path: object,
    evaluate_checked: Callable[[np.ndarray, str], np.ndarray],
    d: float,
    t: np.ndarray,
    dt: float,
    v_floor: float = 0.0,
) -> tuple[np.ndarray, np.ndarray]:
    """s* on the grid in reverse gear: the earliest *later* time with ``|P(t) - P(s*)| = d``
    (the trailer leads along the motion), by the look-back search of :func:`_solve_grid` on the
    time-mirrored path. Returns ``(s, path.evaluate(s))`` in the order of ``t``."""
    mirror = _TimeMirror(path)
    tm = -t[::-1]

    def checked(tt: np.ndarray, where: str) -> np.ndarray:
        where = where.replace("before t=0", "after the end").replace("looks back", "looks ahead")
        return evaluate_checked(-tt, where) * _TimeMirror._SIGNS

    Dm = checked(tm, "on [0, duration]")
    sm, _ = _solve_grid(mirror, checked, d, tm, Dm, _tractor(Dm), dt, v_floor)
    s = -sm[::-1]
    return s, np.asarray(path.evaluate(s), dtype=float)


def _raise_no_s(
    t: np.ndarray,
    D: np.ndarray,
    P_all: np.ndarray,
    S_all: np.ndarray,
    off: int,
    i: int,
    lookback: float,
    d: float,
) -> None:
    """PathError: going back ``lookback`` of arc length from grid node ``i``, the path
    never gets d away from P_r."""
    g = off + i
    window = S_all[g] - S_all[: g + 1] <= lookback
    diff = P_all[g] - P_all[: g + 1][window]
    far = float(np.sqrt(np.max(_dot(diff, diff))))
    raise PathError(
        f"exact planner: no trailer point s* exists at {_fmt_where(t[i], D[i, 0])}: going "
        f"back {lookback:g} m (= {_LOOKBACK:g} d) along the path, it never gets d = "
        f"{d:g} m away from P_r (at most {far:.4g} m); the path turns too tightly "
        f"(turning radius below d/2 = {d / 2:g} m?): widen the path or use a smaller d"
    )


def _check_exact(
    t: np.ndarray, D: np.ndarray, s: np.ndarray, ex: _Exact, dt: float, d: float,
    sign: float | np.ndarray = 1.0, runs: np.ndarray | None = None,
) -> None:
    """PathError where the exact planner's K_r is not transversal or jumps along the path
    (``sign = -1``: reverse gear, K_r ahead of P along the motion, ``Delta . P'(s*) < 0``; an
    array: the gear per node). ``runs``: the run (stretch between cusps) of each node; s*
    may jump between two runs (docs/reversing.md)."""
    trans = sign * ex.transversality
    bad = np.flatnonzero(~(trans >= _MIN_TRANSVERSALITY))
    if bad.size:
        i = int(bad[0])
        raise PathError(
            f"exact planner: at {_fmt_where(t[i], D[i, 0])} the chord from K_r = "
            f"({ex.x2[i]:.6g}, {ex.y2[i]:.6g}) m to P_r is (nearly) perpendicular to the "
            f"path at K_r (cos = {trans[i]:.3g}): the trailer point would "
            "jump; "
            "use planner='paper', a smaller d or a path that does not come back within d "
            "of itself"
        )
    predicted = 0.5 * (ex.s_dot[1:] + ex.s_dot[:-1]) * dt
    jump = np.flatnonzero(np.abs(np.diff(s) - predicted) > 0.1 * (dt + np.abs(predicted)))
    if runs is not None:
        jump = jump[runs[jump] == runs[jump + 1]]
    if jump.size:
        i = int(jump[0])
        raise PathError(
            f"exact planner: the trailer reference point jumps along the path between "
            f"t={t[i]:.6g} s and t={t[i + 1]:.6g} s (s* from {s[i]:.6g} s to "
            f"{s[i + 1]:.6g} s) near (x={D[i, 0, 0]:.6g} m, y={D[i, 0, 1]:.6g} m): the path "
            f"comes back within d = {d:g} m of itself; use planner='paper' or a "
            "smaller d"
        )


def _solve_at(
    path: object,
    d: float,
    t_grid: np.ndarray,
    s_grid: np.ndarray,
    s_dot_grid: np.ndarray,
    tt: np.ndarray,
    P0: np.ndarray,
    guess: np.ndarray | None = None,
) -> np.ndarray:
    """s* at arbitrary times: grid-interpolated guess, then Newton steps.

    The guess is the cubic Hermite interpolant of the grid's s* and ds*/dt (error ~1e-11 s
    at a 0.01 s grid) inside ``[0, duration]``, its linear extension outside. Each element
    stops after its own first Newton step below ``_NEWTON_STEP_TOL`` (its error is then
    ~C step^2, C ~ v / 2d, i.e. rounding); the sequence of an element does not depend on the
    others, so a scalar and a vector call agree exactly. ``guess`` replaces the interpolated
    guess (through cusps, where s* jumps between two grid nodes: ``cusps.exact_guess``).
    """
    d2 = d**2
    if guess is not None:
        return _newton_at(path, d2, np.array(guess, dtype=float), P0)
    t, sg, sd = t_grid, s_grid, s_dot_grid
    j = np.clip(np.searchsorted(t, tt, side="right") - 1, 0, t.size - 2)
    h = t[j + 1] - t[j]
    x = np.clip((tt - t[j]) / h, 0.0, 1.0)
    x2, x3 = x * x, x * x * x
    s = (
        (2 * x3 - 3 * x2 + 1) * sg[j]
        + (x3 - 2 * x2 + x) * h * sd[j]
        + (-2 * x3 + 3 * x2) * sg[j + 1]
        + (x3 - x2) * h * sd[j + 1]
    )
    s = np.where(tt < t[0], sg[0] + sd[0] * (tt - t[0]), s)
    s = np.where(tt > t[-1], sg[-1] + sd[-1] * (tt - t[-1]), s)
    return _newton_at(path, d2, s, P0)


def _newton_at(path: object, d2: float, s: np.ndarray, P0: np.ndarray) -> np.ndarray:
    """Newton's steps on ``|P0 - P(s)|^2 = d^2`` from ``s`` (in place), element by element."""
    todo = np.arange(s.size)
    for _ in range(_NEWTON_MAX_AT):
        Ds = np.asarray(path.evaluate(s[todo]), dtype=float)
        delta = P0[todo] - Ds[:, 0]
        step = (_dot(delta, delta) - d2) / (2.0 * _dot(delta, Ds[:, 1]))
        s[todo] += step
        todo = todo[~(np.abs(step) <= _NEWTON_STEP_TOL)]
        if not todo.size:
            break
    return s
