"""Reference trajectory of the tractor-trailer vehicle (eqs. 10-16, and an exact planner).

Given a path of the tractor point P (:mod:`trailersim.paths`), :class:`ReferenceTrajectory`
computes the reference posture ``q_r = [x_r, y_r, phi_r, theta_r]``, the reference inputs
``u_r = [v_r, w1_r, w2_r]``, their time derivatives, and the trailer reference point
``K_r = (x2_r, y2_r)``.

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
the tests: up to 2.92 cm, near t = 27.9 s; SPEC section 11).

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

Angles
------
``phi_r`` and ``theta_r`` are continuous (unwrapped; on the lotus ``atan2`` passes +-pi near
t = 19.6 s), with ``phi_r(0)`` in (-pi, pi]. At construction the reference is computed on a grid
over ``[0, duration]`` (step 0.01 s or finer, refined automatically so that the heading turns by
at most 0.25 rad and, for the exact planner, P moves at most d/10 between nodes), which also
validates the path. :meth:`ReferenceTrajectory.at` evaluates the formulas exactly at the asked
times and picks, for each angle, the ``2 pi k`` branch nearest to the grid's unwrapped value
interpolated there, elementwise, so a scalar call and a vector call give the same numbers.

References
----------
.. [1] Liu, Yue, Guo, Zhang, "Trajectory planning and robust tracking control for a class of active
   articulated tractor-trailer vehicle with on-axle structure", European Journal of Control (2020),
   doi:10.1016/j.ejcon.2019.12.003. Eqs. 10-16.
"""

from __future__ import annotations

import math
import numbers
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from trailersim.errors import ParameterError, PathError, SettingsError
from trailersim.paths import Path

__all__ = ["PLANNERS", "ReferenceState", "ReferenceTrajectory"]

#: Trailer planners offered by :class:`ReferenceTrajectory`.
PLANNERS = ("paper", "exact")

_TWO_PI = 2.0 * math.pi
_MAX_TURN_PER_NODE = 0.25  # [rad] grid resolution for the branch choice of phi_r, theta_r
_MAX_GRID_POINTS = 4_000_001
_LOOKBACK = 10.0  # the exact planner searches s* within this many d of arc length behind P
_NEWTON_MAX_AT = 8  # Newton steps for s* in .at at most (from a grid-interpolated guess)
_NEWTON_STEP_TOL = 1e-9  # [s] an element stops after a Newton step smaller than this
_MIN_TRANSVERSALITY = 1e-3  # cos of the angle between chord and path at K_r


class ReferenceState(NamedTuple):
    """The reference at one time (floats) or at an array of times (arrays of that shape).

    Attributes
    ----------
    x, y : float or ndarray
        Position of the tractor point P_r [m] (eq. 46 for the lotus).
    phi : float or ndarray
        Tractor heading phi_r, continuous [rad] (eq. 10).
    theta : float or ndarray
        Trailer heading theta_r, continuous [rad] (eq. 14, or the exact planner's chord angle).
    v : float or ndarray
        Speed of P_r, v_r [m/s] (eq. 10).
    w1 : float or ndarray
        Tractor yaw rate w1_r = dphi_r/dt [rad/s] (eq. 11).
    w2 : float or ndarray
        Trailer yaw rate w2_r = dtheta_r/dt [rad/s] (eq. 16).
    v_dot : float or ndarray
        dv_r/dt [m/s^2] (eq. 15).
    w1_dot : float or ndarray
        dw1_r/dt [rad/s^2] (eq. 15).
    w2_dot : float or ndarray
        dw2_r/dt [rad/s^2] (time derivative of eq. 16; uses the path's 4th derivative).
    x2, y2 : float or ndarray
        Trailer reference point K_r [m] (eq. 12, or P(s*) for the exact planner).
    """

    x: float | np.ndarray
    y: float | np.ndarray
    phi: float | np.ndarray
    theta: float | np.ndarray
    v: float | np.ndarray
    w1: float | np.ndarray
    w2: float | np.ndarray
    v_dot: float | np.ndarray
    w1_dot: float | np.ndarray
    w2_dot: float | np.ndarray
    x2: float | np.ndarray
    y2: float | np.ndarray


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


def _tractor(D: np.ndarray) -> _Tractor:
    """Eqs. 10, 11, 15 and the second derivatives of v_r and w1_r, from ``D = path.evaluate``."""
    P1, P2, P3, P4 = D[..., 1, :], D[..., 2, :], D[..., 3, :], D[..., 4, :]
    n = _dot(P1, P1)  # v^2
    v = np.sqrt(n)  # eq. 10
    phi = np.arctan2(P1[..., 1], P1[..., 0])  # eq. 10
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
    return _Exact(theta, w2, w2_dot, s_dot, trans, Q0[..., 0], Q0[..., 1])


def _nearest_branch(wrapped: np.ndarray, guess: np.ndarray) -> np.ndarray:
    """``wrapped + 2 pi k`` with the integer k that brings it nearest to ``guess``."""
    return wrapped + _TWO_PI * np.round((guess - wrapped) / _TWO_PI)


def _wrap(a: np.ndarray) -> np.ndarray:
    """Wrap to (-pi, pi]."""
    return np.pi - np.mod(np.pi - a, _TWO_PI)


def _fmt_where(t: float, xy: np.ndarray) -> str:
    return f"t={t:.6g} s (x={xy[0]:.6g} m, y={xy[1]:.6g} m)"


# --------------------------------------------------------------------------------------------


class ReferenceTrajectory:
    """Reference posture, inputs and trailer point along a path of P (eqs. 10-16).

    Parameters
    ----------
    path : Path
        Path of the tractor point P: any object with ``evaluate(t)`` returning shape
        ``np.shape(t) + (5, 2)`` (derivatives 0..4 of (x, y)) and, optionally, ``duration``.
    params : object with float attribute ``d``
        Vehicle parameters; only ``d``, the distance from the hitch P to the trailer axle
        midpoint K [m], is used (e.g. :class:`trailersim.params.VehicleParams`).
    planner : {"paper", "exact"}
        Trailer planner: eq. 14 (``"paper"``) or the exact same-path planner (``"exact"``); see
        the module docstring.
    duration : float, optional
        Time span validated and gridded, ``[0, duration]`` [s]. Defaults to ``path.duration``.
    grid_step : float, optional
        Largest grid step [s] (refined automatically if the path needs it). Default 0.01.

    Raises
    ------
    trailersim.errors.PathError
        If the path cannot be followed on ``[0, duration]``: output not finite or of the wrong
        shape, speed v_r vanishing, turning radius not above d/2 (paper planner), no s* or a
        non-transversal / jumping s* (exact planner), no duration known. The message says what,
        where (t, x, y) and how to fix it.
    trailersim.errors.ParameterError
        If ``params.d`` is missing or not a finite number > 0.
    trailersim.errors.SettingsError
        If ``planner`` is not one of :data:`PLANNERS` or ``grid_step`` is not > 0.

    Notes
    -----
    Outside ``[0, duration]`` :meth:`at` still evaluates the formulas (with the angle branch
    extrapolated linearly from the grid's end), but nothing there has been validated: values may
    be NaN where the reference does not exist.

    References
    ----------
    .. [1] Liu et al. (2020), eqs. 10-16.

    Examples
    --------
    >>> import types, numpy as np
    >>> from trailersim.paths import Circle
    >>> ref = ReferenceTrajectory(Circle(radius=1.0, speed=0.1), types.SimpleNamespace(d=0.4))
    >>> r = ref.at(3.0)
    >>> round(r.phi - r.theta, 12) == round(float(np.arcsin(0.4 / 2.0)), 12)
    True
    """

    def __init__(
        self,
        path: Path,
        params: object,
        planner: str = "paper",
        duration: float | None = None,
        *,
        grid_step: float = 0.01,
    ) -> None:
        if not callable(getattr(path, "evaluate", None)):
            raise PathError(
                f"path must have a method evaluate(t) -> array (..., 5, 2), got {path!r}"
            )
        if not isinstance(planner, str) or planner not in PLANNERS:
            raise SettingsError(f"planner must be one of {PLANNERS}, got {planner!r}")
        d = getattr(params, "d", None)
        if not _finite_positive(d):
            raise ParameterError(
                "params.d (distance from the hitch P to the trailer axle midpoint K) must be a "
                f"finite number > 0 m, got {d!r}"
            )
        if duration is None:
            duration = getattr(path, "duration", None)
            if duration is None:
                raise PathError(
                    f"the path {_describe(path)} is unbounded (duration None): pass "
                    "duration=<seconds> to ReferenceTrajectory"
                )
        if not _finite_positive(duration):
            raise PathError(f"duration must be a finite number > 0 s, got {duration!r}")
        if not _finite_positive(grid_step):
            raise SettingsError(f"grid_step must be a finite number > 0 s, got {grid_step!r}")
        if not float(duration) / float(grid_step) < _MAX_GRID_POINTS - 1:
            raise PathError(
                f"duration = {duration!r} s is too long for grid_step = {grid_step!r} s: the "
                f"reference grid would need more than {_MAX_GRID_POINTS} points; give "
                f"duration / grid_step < {_MAX_GRID_POINTS - 1} (a shorter duration or a "
                "larger grid_step)"
            )
        self._path = path
        self._d = float(d)
        self._planner = planner
        self._duration = float(duration)
        # Overflow in the path's formulas (huge speeds or rates) is not a warning here: the
        # output is checked to be finite, and the check names where it is not.
        with np.errstate(all="ignore"):
            self._build(float(grid_step))

    # -- read-only attributes -----------------------------------------------------------------

    @property
    def path(self) -> Path:
        """The path of P."""
        return self._path

    @property
    def d(self) -> float:
        """Distance from the hitch P to the trailer axle midpoint K [m]."""
        return self._d

    @property
    def planner(self) -> str:
        """``"paper"`` (eq. 14) or ``"exact"`` (same-path planner)."""
        return self._planner

    @property
    def duration(self) -> float:
        """Validated time span ``[0, duration]`` [s]."""
        return self._duration

    @property
    def t_grid(self) -> np.ndarray:
        """The construction grid [s] (a copy)."""
        return self._t.copy()

    def __repr__(self) -> str:
        return (
            f"ReferenceTrajectory(path={self._path!r}, d={self._d!r}, planner={self._planner!r}, "
            f"duration={self._duration!r})"
        )

    # -- construction: grid and validation ------------------------------------------------------

    def _build(self, grid_step: float) -> None:
        T, d = self._duration, self._d
        n = max(math.ceil(T / grid_step), 10)
        while True:
            t = np.linspace(0.0, T, n + 1)
            dt = T / n
            D = self._evaluate_checked(t, "on [0, duration]")
            self._check_speed(t, D)
            with np.errstate(all="ignore"):
                tr = _tractor(D)
            need = float(np.max(np.abs(tr.w1))) * dt / _MAX_TURN_PER_NODE
            if self._planner == "exact":
                need = max(need, float(np.max(tr.v)) * dt / (0.1 * d))
            if not math.isfinite(need):  # v_r or w1_r not finite: |P'|**2 over- or underflows
                self._check_finite(t, D, tr)
            if need <= 1.0:
                if self._planner == "paper":
                    self._check_radius(t, D, tr)
                    with np.errstate(all="ignore"):
                        trailer = _paper_trailer(tr, d)
                    w2 = trailer.w2
                    s_grid = None
                    ex = None
                else:
                    s_grid, Ds = self._solve_grid(t, D, tr, dt)
                    with np.errstate(all="ignore"):
                        ex = _exact_trailer(D, Ds)
                    self._check_exact(t, D, s_grid, ex, dt)
                    w2 = ex.w2
                self._check_finite(t, D, tr, w2)
                need = float(np.max(np.abs(w2))) * dt / _MAX_TURN_PER_NODE
                if need <= 1.0:
                    break
            n_new = n * need * 1.1
            if not n_new + 1 <= _MAX_GRID_POINTS:  # (also catches inf and NaN)
                i = int(np.argmax(np.abs(tr.w1)))
                raise PathError(
                    f"the reference turns too fast to be resolved: yaw rate up to "
                    f"{np.max(np.abs(tr.w1)):.3g} rad/s near {_fmt_where(t[i], D[i, 0])} (speed "
                    f"up to {np.max(tr.v):.3g} m/s) would need a grid of more than "
                    f"{_MAX_GRID_POINTS} points over {T:g} s; a cusp or a speed that nearly "
                    "vanishes? Smooth the path"
                )
            n = math.ceil(n_new)
        # Unwrapped angles on the grid; phi_r(0) in (-pi, pi].
        phi0 = float(tr.phi_wrapped[0])
        if phi0 <= -math.pi:
            phi0 += _TWO_PI
        phi_w = tr.phi_wrapped.copy()
        phi_w[0] = phi0
        phi = np.unwrap(phi_w)
        self._t = t
        self._phi = phi
        self._w1_ends = (float(tr.w1[0]), float(tr.w1[-1]))
        if self._planner == "exact":
            # theta_r's branch at t = 0: the hitch angle phi_r - theta_r in (-pi, pi]
            hitch0 = float(_wrap(np.array(phi0 - ex.theta_wrapped[0])))
            theta_w = ex.theta_wrapped.copy()
            theta_w[0] = phi0 - hitch0
            self._theta = np.unwrap(theta_w)
            self._w2_ends = (float(ex.w2[0]), float(ex.w2[-1]))
            self._s = s_grid
            self._s_dot = ex.s_dot

    def _evaluate_checked(self, t: np.ndarray, where: str) -> np.ndarray:
        try:
            D = np.asarray(self._path.evaluate(t), dtype=float)
        except (OverflowError, FloatingPointError) as exc:
            raise PathError(
                f"the path output overflows {where} (t from {t.min():.6g} s to {t.max():.6g} s): "
                f"{exc}; its speeds, rates or sizes are far outside any physical range"
            ) from None
        if D.shape != t.shape + (5, 2):
            raise PathError(
                f"path.evaluate(t) must return shape np.shape(t) + (5, 2) (derivatives 0..4 of "
                f"(x, y)); for t of shape {t.shape} it returned shape {D.shape}"
            )
        bad = ~np.all(np.isfinite(D), axis=(-2, -1))
        if np.any(bad):
            i = int(np.flatnonzero(bad)[0])
            orders = [k for k in range(5) if not np.all(np.isfinite(D[i, k]))]
            raise PathError(
                f"the path output is not finite (NaN or inf) {where} at t={t[i]:.6g} s, in the "
                f"derivative(s) of order {orders} (position {D[i, 0].tolist()}); fix the path "
                "so that it is finite with finite derivatives up to 4th order"
            )
        return D

    def _check_speed(self, t: np.ndarray, D: np.ndarray) -> None:
        P1 = D[:, 1]
        v = np.hypot(P1[:, 0], P1[:, 1])
        v_max = float(v.max())
        tol = 1e-6 * v_max
        t_min, v_min = t[int(np.argmin(v))], float(v.min())
        # Refine the local minima of v between grid nodes (Newton on d(v^2)/dt = 2 P'.P'' = 0).
        i = np.flatnonzero((v[1:-1] <= v[:-2]) & (v[1:-1] <= v[2:]) & (v[1:-1] < 0.1 * v_max)) + 1
        if i.size and v_min > tol:
            lo, hi, s = t[i - 1], t[i + 1], t[i].copy()
            for _ in range(12):
                Ds = np.asarray(self._path.evaluate(s), dtype=float)
                g = _dot(Ds[:, 1], Ds[:, 2])
                gp = _dot(Ds[:, 2], Ds[:, 2]) + _dot(Ds[:, 1], Ds[:, 3])
                with np.errstate(all="ignore"):
                    step = np.where(gp > 0, g / gp, 0.0)
                s = np.clip(s - np.nan_to_num(step), lo, hi)
            Ds = np.asarray(self._path.evaluate(s), dtype=float)
            vs = np.hypot(Ds[:, 1, 0], Ds[:, 1, 1])
            k = int(np.argmin(vs))
            if vs[k] < v_min:
                t_min, v_min = float(s[k]), float(vs[k])
        if not v_max > 0 or v_min <= tol:
            xy = np.asarray(self._path.evaluate(t_min), dtype=float)[0]
            raise PathError(
                f"the path's speed v_r = {v_min:.3g} m/s vanishes at {_fmt_where(t_min, xy)}: "
                "the reference (eqs. 10-16: phi_r = atan2(y', x'), w1_r = (x'y'' - y'x'')/v_r^2) "
                f"needs v_r > 0 on the whole [0, {self._duration:g}] s (here below 1e-6 x the "
                f"maximum {v_max:.3g} m/s); make the path keep moving, without stops or reversals"
            )

    def _check_radius(self, t: np.ndarray, D: np.ndarray, tr: _Tractor) -> None:
        z = _paper_z(tr, self._d)
        bad = np.flatnonzero(~(np.abs(z) < 1.0))
        if bad.size:
            i = int(bad[0])
            radius = float(tr.v[i] / abs(tr.w1[i]))
            half = self._d / 2.0
            raise PathError(
                f"the path's turning radius {radius:.4g} m at {_fmt_where(t[i], D[i, 0])} is not "
                f"above d/2 = {half:g} m: eq. 14 (planner 'paper') needs |d w1_r / (2 v_r)| < 1 "
                f"(here {abs(z[i]):.4g}); increase the turning radius above d/2 = {half:g} m or "
                "use a smaller d"
            )

    def _check_finite(
        self, t: np.ndarray, D: np.ndarray, tr: _Tractor, w2: np.ndarray | None = None
    ) -> None:
        """PathError at the first grid node where the reference is not finite (``w2`` is
        left out while it has not been computed)."""
        names = "v, w1, v_dot, w1_dot" + ("" if w2 is None else ", w2")
        columns = [tr.v, tr.w1, tr.v_dot, tr.w1_dot] + ([] if w2 is None else [w2])
        values = np.stack(columns, axis=-1)
        bad = ~np.all(np.isfinite(values), axis=-1)
        if np.any(bad):
            i = int(np.flatnonzero(bad)[0])
            raise PathError(
                f"the reference is not finite at {_fmt_where(t[i], D[i, 0])} "
                f"({names} = {values[i].tolist()}); the path is too sharp (or too fast or too "
                "slow for floating point) there"
            )

    # -- exact planner ------------------------------------------------------------------------

    def _solve_grid(
        self, t: np.ndarray, D: np.ndarray, tr: _Tractor, dt: float
    ) -> tuple[np.ndarray, np.ndarray]:
        """s* on the grid: march back node by node to bracket, then safeguarded Newton."""
        d = self._d
        lookback = _LOOKBACK * d
        # Extend the grid before t = 0 until it covers `lookback` of arc length.
        back_t: list[np.ndarray] = []
        back_D: list[np.ndarray] = []
        covered, t_end = 0.0, 0.0
        v_min = float(np.min(tr.v))
        n_back = 0
        for _ in range(64):
            step = v_min * dt  # [m] arc length per node, at the slowest
            if not step > 0.0 or n_back >= _MAX_GRID_POINTS:
                break  # hopeless (or too costly) to cover the look-back: decided below
            nodes = 1.2 * (lookback - covered) / step  # (inf if step is subnormal)
            m = int(min(max(math.ceil(min(nodes, 1e9)), 16), 200_000))
            tb = t_end - dt * np.arange(1, m + 1)
            Db = self._evaluate_checked(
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
                self._raise_no_s(t, D, P_all, S_all, off, int(active[~ok][0]), lookback)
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
        for _ in range(60):
            Ds = np.asarray(self._path.evaluate(s), dtype=float)
            delta = P0 - Ds[:, 0]
            f = _dot(delta, delta) - d2
            fp = -2.0 * _dot(delta, Ds[:, 1])
            lo = np.where(f >= 0, s, lo)
            hi = np.where(f < 0, s, hi)
            with np.errstate(all="ignore"):
                newton = s - f / fp
            inside = (newton > lo) & (newton < hi)
            s_new = np.where(inside, newton, 0.5 * (lo + hi))
            step = np.max(np.abs(s_new - s))
            s = s_new
            if step <= 1e-15 * max(1.0, float(np.max(np.abs(t)))):
                break
        Ds = np.asarray(self._path.evaluate(s), dtype=float)
        delta = P0 - Ds[:, 0]
        res = np.abs(np.sqrt(_dot(delta, delta)) - d)
        if np.max(res) > 1e-9 * d:  # pragma: no cover - safeguarded Newton always converges
            i = int(np.argmax(res))
            raise PathError(
                f"exact planner: s* did not converge at {_fmt_where(t[i], P0[i])} (chord "
                f"{np.sqrt(_dot(delta[i], delta[i])):.9g} m vs d = {d:g} m)"
            )
        return s, Ds

    def _raise_no_s(
        self,
        t: np.ndarray,
        D: np.ndarray,
        P_all: np.ndarray,
        S_all: np.ndarray,
        off: int,
        i: int,
        lookback: float,
    ) -> None:
        g = off + i
        window = S_all[g] - S_all[: g + 1] <= lookback
        diff = P_all[g] - P_all[: g + 1][window]
        far = float(np.sqrt(np.max(_dot(diff, diff))))
        raise PathError(
            f"exact planner: no trailer point s* exists at {_fmt_where(t[i], D[i, 0])}: going "
            f"back {lookback:g} m (= {_LOOKBACK:g} d) along the path, it never gets d = "
            f"{self._d:g} m away from P_r (at most {far:.4g} m); the path turns too tightly "
            f"(turning radius below d/2 = {self._d / 2:g} m?): widen the path or use a smaller d"
        )

    def _check_exact(
        self, t: np.ndarray, D: np.ndarray, s: np.ndarray, ex: _Exact, dt: float
    ) -> None:
        bad = np.flatnonzero(~(ex.transversality >= _MIN_TRANSVERSALITY))
        if bad.size:
            i = int(bad[0])
            raise PathError(
                f"exact planner: at {_fmt_where(t[i], D[i, 0])} the chord from K_r = "
                f"({ex.x2[i]:.6g}, {ex.y2[i]:.6g}) m to P_r is (nearly) perpendicular to the "
                f"path at K_r (cos = {ex.transversality[i]:.3g}): the trailer point would jump; "
                "use planner='paper', a smaller d or a path that does not come back within d "
                "of itself"
            )
        predicted = 0.5 * (ex.s_dot[1:] + ex.s_dot[:-1]) * dt
        jump = np.flatnonzero(np.abs(np.diff(s) - predicted) > 0.1 * (dt + np.abs(predicted)))
        if jump.size:
            i = int(jump[0])
            raise PathError(
                f"exact planner: the trailer reference point jumps along the path between "
                f"t={t[i]:.6g} s and t={t[i + 1]:.6g} s (s* from {s[i]:.6g} s to "
                f"{s[i + 1]:.6g} s) near (x={D[i, 0, 0]:.6g} m, y={D[i, 0, 1]:.6g} m): the path "
                f"comes back within d = {self._d:g} m of itself; use planner='paper' or a "
                "smaller d"
            )

    def _extrapolate(self, tt: np.ndarray, values: np.ndarray, slopes: tuple[float, float]):
        """Linear interpolation on the grid, linear extrapolation with the end slopes."""
        t = self._t
        out = np.interp(tt, t, values)
        out = np.where(tt < t[0], values[0] + slopes[0] * (tt - t[0]), out)
        return np.where(tt > t[-1], values[-1] + slopes[1] * (tt - t[-1]), out)

    def _solve_at(self, tt: np.ndarray, P0: np.ndarray) -> np.ndarray:
        """s* at arbitrary times: grid-interpolated guess, then Newton steps.

        The guess is the cubic Hermite interpolant of the grid's s* and ds*/dt (error ~1e-11 s
        at a 0.01 s grid) inside ``[0, duration]``, its linear extension outside. Each element
        stops after its own first Newton step below ``_NEWTON_STEP_TOL`` (its error is then
        ~C step^2, C ~ v / 2d, i.e. rounding); the sequence of an element does not depend on the
        others, so a scalar and a vector call agree exactly.
        """
        d2 = self._d**2
        t, sg, sd = self._t, self._s, self._s_dot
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
        todo = np.arange(s.size)
        for _ in range(_NEWTON_MAX_AT):
            Ds = np.asarray(self._path.evaluate(s[todo]), dtype=float)
            delta = P0[todo] - Ds[:, 0]
            step = (_dot(delta, delta) - d2) / (2.0 * _dot(delta, Ds[:, 1]))
            s[todo] += step
            todo = todo[~(np.abs(step) <= _NEWTON_STEP_TOL)]
            if not todo.size:
                break
        return s

    # -- evaluation ---------------------------------------------------------------------------

    def at(self, t: ArrayLike) -> ReferenceState:
        """The reference at time(s) ``t``.

        Parameters
        ----------
        t : float or array_like
            Time(s) [s]; validated on ``[0, duration]`` (see Notes of the class).

        Returns
        -------
        ReferenceState
            Floats for a scalar ``t``, arrays of shape ``np.shape(t)`` otherwise.

        Raises
        ------
        trailersim.errors.PathError
            Exact planner only: if s* cannot be found at some t (possible only outside the
            validated ``[0, duration]``).
        """
        scalar = np.ndim(t) == 0
        tt = np.asarray(t, dtype=float)
        shape = tt.shape
        tt = tt.reshape(-1)
        D = np.asarray(self._path.evaluate(tt), dtype=float)
        with np.errstate(all="ignore"):
            tr = _tractor(D)
            phi = _nearest_branch(tr.phi_wrapped, self._extrapolate(tt, self._phi, self._w1_ends))
            if self._planner == "paper":
                trailer = _paper_trailer(tr, self._d)
                theta = phi - trailer.hitch_or_theta  # eq. 14
                w2, w2_dot = trailer.w2, trailer.w2_dot
                x2 = D[:, 0, 0] - self._d * np.cos(theta)  # eq. 12
                y2 = D[:, 0, 1] - self._d * np.sin(theta)
            else:
                s = self._solve_at(tt, D[:, 0])
                Ds = np.asarray(self._path.evaluate(s), dtype=float)
                ex = _exact_trailer(D, Ds)
                res = np.abs(np.sqrt(_dot(D[:, 0] - Ds[:, 0], D[:, 0] - Ds[:, 0])) - self._d)
                bad = ~(res <= 1e-9 * self._d)
                if np.any(bad):
                    i = int(np.flatnonzero(bad)[0])
                    raise PathError(
                        f"exact planner: no trailer point s* found at "
                        f"{_fmt_where(tt[i], D[i, 0])} (outside the validated [0, "
                        f"{self._duration:g}] s?)"
                    )
                theta = _nearest_branch(
                    ex.theta_wrapped, self._extrapolate(tt, self._theta, self._w2_ends)
                )
                w2, w2_dot, x2, y2 = ex.w2, ex.w2_dot, ex.x2, ex.y2
        fields = (
            D[:, 0, 0], D[:, 0, 1], phi, theta, tr.v, tr.w1, w2,
            tr.v_dot, tr.w1_dot, w2_dot, x2, y2,
        )  # fmt: skip
        if scalar:
            return ReferenceState(*(float(f[0]) for f in fields))
        return ReferenceState(*(np.reshape(f, shape) for f in fields))


def _finite_positive(value: object) -> bool:
    """True for a real number (not a bool) that is finite and > 0."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        return False
    try:
        return math.isfinite(value) and value > 0
    except OverflowError:  # an int beyond the float range
        return False


def _describe(path: object) -> str:
    describe = getattr(path, "describe", None)
    return describe() if callable(describe) else repr(path)
