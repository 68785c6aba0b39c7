"""Reference trajectory of the tractor-trailer vehicle along a path of P (eqs. 10-16).

Given a path of the tractor point P (:mod:`trailersim.paths`), :class:`ReferenceTrajectory`
computes the reference posture ``q_r = [x_r, y_r, phi_r, theta_r]``, the reference inputs
``u_r = [v_r, w1_r, w2_r]``, their time derivatives, and the trailer reference point
``K_r = (x2_r, y2_r)``, with one of the two trailer planners of
:mod:`trailersim.reference.planners` (eq. 14, or the exact same-path planner).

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
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from trailersim._validate import finite_real
from trailersim.errors import ParameterError, PathError, SettingsError
from trailersim.model.base import wrap_angle
from trailersim.paths import Path
from trailersim.reference import cusps as _cusps
from trailersim.reference.planners import (
    _MAX_GRID_POINTS,
    _check_exact,
    _check_radius,
    _dot,
    _exact_trailer,
    _fmt_where,
    _paper_trailer,
    _paper_z,
    _solve_at,
    _solve_grid,
    _solve_grid_ahead,
    _Tractor,
    _tractor,
)

__all__ = ["PLANNERS", "ReferenceState", "ReferenceTrajectory"]

#: Trailer planners offered by :class:`ReferenceTrajectory`.
PLANNERS = ("paper", "exact")

_TWO_PI = 2.0 * math.pi
_MAX_TURN_PER_NODE = 0.25  # [rad] grid resolution for the branch choice of phi_r, theta_r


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

    # the same views as a train's (:class:`~trailersim.reference.train.TrainReferenceState`),
    # stacked along a last axis, so that the loop and the controllers read either alike
    @property
    def q(self) -> np.ndarray:
        """``[x, y, φ, θ]``, shape ``np.shape(t) + (4,)``."""
        return np.stack(np.broadcast_arrays(self.x, self.y, self.phi, self.theta), axis=-1)

    @property
    def u(self) -> np.ndarray:
        """``[v, w1, w2]``, shape ``np.shape(t) + (3,)``."""
        return np.stack(np.broadcast_arrays(self.v, self.w1, self.w2), axis=-1)

    @property
    def u_dot(self) -> np.ndarray:
        """``[v̇, ẇ1, ẇ2]``, shape ``np.shape(t) + (3,)``."""
        return np.stack(np.broadcast_arrays(self.v_dot, self.w1_dot, self.w2_dot), axis=-1)

    @property
    def hitches(self) -> np.ndarray:
        """The hitch angle ``φ − θ``, shape ``np.shape(t) + (1,)``."""
        return np.asarray(self.phi - self.theta)[..., None]

    @property
    def points(self) -> np.ndarray:
        """The trailer point K_r, shape ``np.shape(t) + (1, 2)``."""
        return np.stack(np.broadcast_arrays(self.x2, self.y2), axis=-1)[..., None, :]


# --------------------------------------------------------------------------------------------
# angle branches


def _nearest_branch(wrapped: np.ndarray, guess: np.ndarray) -> np.ndarray:
    """``wrapped + 2 pi k`` with the integer k that brings it nearest to ``guess``."""
    return wrapped + _TWO_PI * np.round((guess - wrapped) / _TWO_PI)


# --------------------------------------------------------------------------------------------


class ReferenceTrajectory:
    """Reference posture, inputs and trailer point along a path of P (eqs. 10-16).

    Parameters
    ----------
    path : Path
        Path of the tractor point P: any object with ``evaluate(t)`` returning shape
        ``np.shape(t) + (5, 2)`` (derivatives 0..4 of (x, y)) and, optionally, ``duration`` and
        ``direction(t)`` (+1 forwards, -1 in reverse gear: ``v_r < 0``, the heading against the
        motion; docs/reversing.md).
    params : object with float attribute ``d``
        Vehicle parameters; only ``d``, the distance from the hitch P to the trailer axle
        midpoint K [m], is used (e.g. :class:`trailersim.model.params.VehicleParams`).
    planner : {"paper", "exact"}
        Trailer planner: eq. 14 (``"paper"``) or the exact same-path planner (``"exact"``); see
        :mod:`trailersim.reference.planners`.
    duration : float, optional
        Time span validated and gridded, ``[0, duration]`` [s]. Defaults to ``path.duration``.
    grid_step : float, optional
        Largest grid step [s] (refined automatically if the path needs it). Default 0.01.

    Raises
    ------
    trailersim.errors.PathError
        If the path cannot be followed on ``[0, duration]``: output not finite or of the wrong
        shape, speed v_r vanishing (other than at a cusp), turning radius not above d/2 (paper
        planner), no s* or a non-transversal / jumping s* (exact planner), no duration known, a
        direction that is not +-1, flips while P moves, or flips with a jump of eq. 14's hitch
        angle; under the exact planner, a cusp where the path does not retrace itself within d,
        or an end at rest (docs/reversing.md). The message says what, where (t, x, y) and how to
        fix it.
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
        if not (finite_real(d) and d > 0):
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
        if not (finite_real(duration) and duration > 0):
            raise PathError(f"duration must be a finite number > 0 s, got {duration!r}")
        if not (finite_real(grid_step) and grid_step > 0):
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
        self._sign: float | None = None  # -1.0: driven in reverse gear (path.direction = -1)
        self._cusps = np.empty(0)  # times where the direction flips (docs/reversing.md)
        self._delta = 0.0  # half width of the window planned by interpolation at a cusp [s]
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
    def cusp_times(self) -> np.ndarray:
        """Times [s] at which P stops and the gear changes (a copy, sorted): the cusps where
        ``path.direction`` flips, and the ends of ``[0, duration]`` where P is at rest (planned
        as cusps, docs/reversing.md); empty for a path driven in one gear without stops. Between
        two of them the vehicle drives one stretch (a run) in one gear."""
        return self._cusps.copy()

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
            self._directions(t, D)
            self._check_speed(t, D)
            with np.errstate(all="ignore"):
                tr, z, trailer = self._formulas(t, D)
            need = float(np.max(np.abs(tr.w1))) * dt / _MAX_TURN_PER_NODE
            if self._planner == "exact":
                need = max(need, float(np.max(np.abs(tr.v))) * dt / (0.1 * d))
            if not math.isfinite(need):  # v_r or w1_r not finite: |P'|**2 over- or underflows
                self._check_finite(t, D, tr)
            if need <= 1.0:
                if self._planner == "paper":
                    _check_radius(t, D, tr, d, z)
                    w2 = trailer.w2
                    s_grid = None
                    ex = None
                elif self._cusps.size:  # K_r behind the heading, run by run
                    v_max = float(np.max(np.hypot(D[:, 1, 0], D[:, 1, 1])))
                    s_grid, Ds, self._runs = _cusps.exact_through_cusps(
                        self._path, self._evaluate_checked, d, t, D, dt, self._cusps, v_max)
                    with np.errstate(all="ignore"):
                        ex = _exact_trailer(D, Ds)
                    _check_exact(t, D, s_grid, ex, dt, d, _cusps.directions(self._path, t),
                                 self._runs)
                    _cusps.check_exact_side(t, D, tr.phi_wrapped, ex.theta_wrapped)
                    w2 = ex.w2
                else:
                    if self._sign is None:
                        s_grid, Ds = _solve_grid(self._path, self._evaluate_checked, d, t, D, tr,
                                                 dt)
                    else:  # reverse gear: K_r ahead of P along the motion
                        s_grid, Ds = _solve_grid_ahead(self._path, self._evaluate_checked, d, t,
                                                       dt)
                    with np.errstate(all="ignore"):
                        ex = _exact_trailer(D, Ds)
                    _check_exact(t, D, s_grid, ex, dt, d, 1.0 if self._sign is None else -1.0)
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
                    f"up to {np.max(np.abs(tr.v)):.3g} m/s) would need a grid of more than "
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
            hitch0 = float(wrap_angle(float(phi0 - ex.theta_wrapped[0])))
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

    def _directions(self, t: np.ndarray, D: np.ndarray) -> None:
        """The gear from the path's optional ``direction(t)``: ``_sign`` None (forwards) or -1.0
        (reverse gear throughout), or the cusps where it flips (``_cusps``, ``_delta``)."""
        signs = _cusps.directions(self._path, t)
        self._sign, self._cusps, self._delta = None, np.empty(0), 0.0
        if signs is None:
            return
        v_max = float(np.max(np.hypot(D[:, 1, 0], D[:, 1, 1])))
        ends = _cusps.stopped_ends(self._path, float(t[-1]), D, v_max)
        if ends and not isinstance(self._path, _cusps.EndStops):  # stops at the ends: cusps
            self._path = _cusps.EndStops(self._path, ends)
        self._cusps, self._delta = _cusps.find_cusps(self._path, t, D, signs, v_max)
        if ends:
            widths = [_cusps.window(self._path, e, v_max) for e in ends]
            self._delta = min([*widths, self._delta] if self._cusps.size else widths)
            self._cusps = np.sort(np.concatenate([self._cusps, ends]))
        if not self._cusps.size:
            self._sign = -1.0 if signs[0] < 0 else None
            return
        _cusps.check_continuity(self._path, self._d, self._cusps, self._delta)

    def _near_cusp(self, tt: np.ndarray) -> np.ndarray:
        """True within the window of a cusp, ``|t - t_c| < delta``."""
        return np.min(np.abs(tt[:, None] - self._cusps[None, :]), axis=1) < self._delta

    def _formulas(self, tt: np.ndarray, D: np.ndarray):
        """The tractor part, and for the paper planner z and eq. 14's trailer, at ``tt``
        (interpolated through the cusps' windows, docs/reversing.md)."""
        if self._cusps.size:
            sign = _cusps.directions(self._path, tt)
        else:
            sign = self._sign
        tr = _tractor(D, sign)
        if self._planner != "paper":
            if self._cusps.size:  # the tractor part through the cusps' windows
                tr, _, _ = _cusps.patch(self._path, self._d, tt, tr, None, None, self._cusps,
                                        self._delta)
            return tr, None, None
        z, trailer = _paper_z(tr, self._d), _paper_trailer(tr, self._d)
        if self._cusps.size:
            tr, z, trailer = _cusps.patch(self._path, self._d, tt, tr, z, trailer, self._cusps,
                                          self._delta)
        return tr, z, trailer

    def _check_speed(self, t: np.ndarray, D: np.ndarray) -> None:
        P1 = D[:, 1]
        v = np.hypot(P1[:, 0], P1[:, 1])
        v_max = float(v.max())
        tol = 1e-6 * v_max
        if self._cusps.size:  # P stops at a cusp by design: its window is planned apart
            v = np.where(self._near_cusp(t), np.inf, v)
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
            if self._cusps.size:
                vs = np.where(self._near_cusp(s), np.inf, vs)
            k = int(np.argmin(vs))
            if vs[k] < v_min:
                t_min, v_min = float(s[k]), float(vs[k])
        if not v_max > 0 or v_min <= tol:
            xy = np.asarray(self._path.evaluate(t_min), dtype=float)[0]
            raise PathError(
                f"the path's speed v_r = {v_min:.3g} m/s vanishes at {_fmt_where(t_min, xy)}: "
                "the reference (eqs. 10-16: phi_r = atan2(y', x'), w1_r = (x'y'' - y'x'')/v_r^2) "
                f"needs |v_r| > 0 on the whole [0, {self._duration:g}] s (here below 1e-6 x the "
                f"maximum {v_max:.3g} m/s); make the path keep moving, without stops (a path "
                "driven in reverse is path.backwards(); at a cusp path.direction(t) flips)"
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

    def _extrapolate(self, tt: np.ndarray, values: np.ndarray, slopes: tuple[float, float]):
        """Linear interpolation on the grid, linear extrapolation with the end slopes."""
        t = self._t
        out = np.interp(tt, t, values)
        out = np.where(tt < t[0], values[0] + slopes[0] * (tt - t[0]), out)
        return np.where(tt > t[-1], values[-1] + slopes[1] * (tt - t[-1]), out)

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
            tr, _, trailer = self._formulas(tt, D)
            phi = _nearest_branch(tr.phi_wrapped, self._extrapolate(tt, self._phi, self._w1_ends))
            if self._planner == "paper":
                theta = phi - trailer.hitch_or_theta  # eq. 14
                w2, w2_dot = trailer.w2, trailer.w2_dot
                x2 = D[:, 0, 0] - self._d * np.cos(theta)  # eq. 12
                y2 = D[:, 0, 1] - self._d * np.sin(theta)
            else:
                _, ex = self._exact_at(tt, D)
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


    def _exact_at(self, tt: np.ndarray, D: np.ndarray):
        """The exact planner's s* at the times ``tt`` (1-D, ``D = path.evaluate(tt)``) and its
        formulas there (:func:`~trailersim.reference.planners._exact_trailer`)."""
        guess = None if not self._cusps.size else _cusps.exact_guess(
            self._t, self._s, self._s_dot, self._runs, self._cusps, tt)
        s = _solve_at(self._path, self._d, self._t, self._s, self._s_dot, tt, D[:, 0], guess)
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
        return s, ex

    def trailer_time(self, t: ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Exact planner only: the time s*(t) at which P passed the trailer point
        (K_r(t) = P(s*)), and its first two time derivatives — what a train chains from cart to
        cart (:mod:`trailersim.reference.train`).

        Returns
        -------
        s, s_dot, s_ddot : ndarray, shape ``np.shape(t)`` [s, 1, 1/s]
        """
        if self._planner != "exact":
            raise SettingsError("trailer_time needs planner='exact' (eq. 14 has no s*)")
        tt = np.asarray(t, dtype=float)
        flat = tt.reshape(-1)
        D = np.asarray(self._path.evaluate(flat), dtype=float)
        with np.errstate(all="ignore"):
            s, ex = self._exact_at(flat, D)
        return tuple(np.reshape(a, tt.shape) for a in (s, ex.s_dot, ex.s_ddot))


def _describe(path: object) -> str:
    describe = getattr(path, "describe", None)
    return describe() if callable(describe) else repr(path)
