"""Same-path reference planning for a train of N on-axle trailers (docs/model.md §13.5).

A train's reference is built from single-trailer planners (:class:`ReferenceTrajectory`), one
per cart, so that everything those guarantee (validation, angle branches, reverse gear, cusps
for eq. 14) carries over:

``planner="exact"``: every trailer point on the tractor's path. K_0 = P(t) and
K_i = P(s_i) with s_i = σ_i(s_{i−1}) the time at which P passed the point at chord d_i behind
K_{i−1} (σ_i is the exact planner's s* for the hitch length d_i). Cart i's heading is that chord's
direction, θ_i(t) = θ^(i)(s_{i−1}(t)) with θ^(i) the single planner's trailer heading, so by the
chain rule (s_0 = t, ṡ_0 = 1, s̈_0 = 0)::

    w_{i+1} = w2^(i)(s_{i−1}) ṡ_{i−1}
    ẇ_{i+1} = ẇ2^(i)(s_{i−1}) ṡ_{i−1}² + w2^(i)(s_{i−1}) s̈_{i−1}
    ṡ_i = σ̇_i(s_{i−1}) ṡ_{i−1},   s̈_i = σ̈_i(s_{i−1}) ṡ_{i−1}² + σ̇_i(s_{i−1}) s̈_{i−1}

``planner="paper"``: eq. 14 generalised — every hitch set for the curvature c = w1r / vr at P,
as on a circle of that curvature through P, where all the K_i lie on the circle: with
β_j = arcsin(d_j c / 2) (eq. 14's angle for the hitch length d_j), the first hitch is
φ − θ1 = β_1 and each next θ_{i−1} − θ_i = β_{i−1} + β_i. So θ_i = φ − A_i with
A_i = 2 Σ_{j<i} β_j + β_i, linear in the single planner's θ^(j) = φ − β_j, and so are its rates.
For one trailer it is eq. 14. Off constant curvature the carts leave the path, more the further
back (the curvature at P is not the curvature where the cart is).

References
----------
.. [1] Liu, Yue, Guo, Zhang, European Journal of Control (2020), eqs. 10-16 (one trailer).
.. [2] Altafini, "Some properties of the general n-trailer", Int. J. Control 74 (2001) 409-424.
"""

from __future__ import annotations

import math
import types
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from trailersim.errors import PathError
from trailersim.reference.trajectory import ReferenceTrajectory

__all__ = ["TrainReference", "TrainReferenceState"]

_TWO_PI = 2.0 * math.pi


class TrainReferenceState(NamedTuple):
    """A train's reference at one time or an array of times (shape ``S = np.shape(t)``).

    Attributes
    ----------
    x, y, phi, v, w1, v_dot, w1_dot : float or ndarray, shape S
        The tractor's, as :class:`~trailersim.reference.ReferenceState` [m, m, rad, m/s, rad/s,
        m/s², rad/s²].
    thetas : ndarray, shape S + (N,)
        Every cart's heading θ_1 … θ_N, continuous [rad].
    ws, ws_dot : ndarray, shape S + (N,)
        Their rates w_2 … w_{N+1} = θ̇_i [rad/s] and ẇ_i [rad/s²].
    points : ndarray, shape S + (N, 2)
        Every trailer point K_1 … K_N [m].
    """

    x: float | np.ndarray
    y: float | np.ndarray
    phi: float | np.ndarray
    v: float | np.ndarray
    w1: float | np.ndarray
    v_dot: float | np.ndarray
    w1_dot: float | np.ndarray
    thetas: np.ndarray
    ws: np.ndarray
    ws_dot: np.ndarray
    points: np.ndarray

    @property
    def theta(self):
        """The first cart's heading θ1 (what one-trailer readers take)."""
        return self.thetas[..., 0]

    @property
    def q(self) -> np.ndarray:
        """``[x, y, φ, θ1 … θN]``, shape ``S + (N + 3,)``."""
        head = np.stack(np.broadcast_arrays(self.x, self.y, self.phi), axis=-1)
        return np.concatenate([head, self.thetas], axis=-1)

    @property
    def u(self) -> np.ndarray:
        """``[v, w1, w2 … w_{N+1}]``, shape ``S + (N + 2,)``."""
        head = np.stack(np.broadcast_arrays(self.v, self.w1), axis=-1)
        return np.concatenate([head, self.ws], axis=-1)

    @property
    def u_dot(self) -> np.ndarray:
        """``[v̇, ẇ1, ẇ2 … ẇ_{N+1}]``, shape ``S + (N + 2,)``."""
        head = np.stack(np.broadcast_arrays(self.v_dot, self.w1_dot), axis=-1)
        return np.concatenate([head, self.ws_dot], axis=-1)

    @property
    def hitches(self) -> np.ndarray:
        """Every hitch angle φ − θ1, θ1 − θ2, …, shape ``S + (N,)``."""
        q = self.q
        return q[..., 2:-1] - q[..., 3:]


class _Shifted:
    """``path`` with its clock started at ``t0``: P'(t) = P(t + t0) (the carts far back need
    the path before its start, and a single planner validates from its time 0)."""

    def __init__(self, path, t0: float) -> None:
        self._path, self._t0 = path, float(t0)
        if callable(getattr(path, "direction", None)):
            self.direction = lambda t: path.direction(np.asarray(t, dtype=float) + self._t0)

    def evaluate(self, t):
        return self._path.evaluate(np.asarray(t, dtype=float) + self._t0)

    def describe(self) -> str:
        describe = getattr(self._path, "describe", None)
        return describe() if callable(describe) else repr(self._path)


class TrainReference:
    """Same-path reference of a train: the tractor's posture and every cart's heading, rate and
    trailer point (module docstring; docs/model.md §13.5).

    Parameters
    ----------
    path : Path
        Path of the tractor point P (:mod:`trailersim.paths`).
    hitch_lengths : sequence of float
        d_1 … d_N [m] (:attr:`trailersim.model.TrainVehicle.hitch_lengths`).
    planner : {"paper", "exact"}
        Eq. 14 generalised (every hitch for the curvature at P) or every K_i on the path.
    duration : float, optional
        Validated span ``[0, duration]`` [s]; default ``path.duration``.

    Raises
    ------
    trailersim.errors.PathError
        Whatever a single-trailer planner refuses, for any cart (the message names the cart).

    Examples
    --------
    >>> from trailersim.paths import Circle
    >>> ref = TrainReference(Circle(radius=1.5, speed=0.15), (0.4, 0.4), "exact", 20.0)
    >>> h = ref.at(10.0).hitches
    >>> bool(abs(h[1] - 2 * math.asin(0.4 / 3.0)) < 1e-9)
    True
    """

    def __init__(self, path, hitch_lengths, planner: str = "paper",
                 duration: float | None = None) -> None:
        self._d = tuple(float(d) for d in hitch_lengths)
        self._path, self._planner = path, planner
        if duration is None:
            duration = getattr(path, "duration", None)
        first = self._single(path, self._d[0], duration, 1)  # validates path, planner, duration
        self._duration = first.duration
        self._refs = [(first, 0.0)]
        if planner == "paper":  # one single planner per distinct hitch length, all at P
            for i, d in enumerate(self._d[1:], start=2):
                self._refs.append((self._single(path, d, self._duration, i), 0.0))
            return
        # exact: cart i's planner runs on the span of s_{i−1}(t), t in [0, duration]
        grid = np.linspace(0.0, self._duration, max(int(self._duration / 0.01), 10) + 1)
        s, _, _ = first.trailer_time(grid)
        for i, d in enumerate(self._d[1:], start=2):
            lo, hi = float(np.min(s)), float(np.max(s))
            t0 = min(lo, 0.0) - 0.05
            span = max(hi, self._duration) - t0 + 0.05
            ref = self._single(_Shifted(path, t0), d, span, i)
            self._refs.append((ref, t0))
            s, _, _ = ref.trailer_time(s - t0)

    def _single(self, path, d: float, duration, cart: int) -> ReferenceTrajectory:
        try:
            return ReferenceTrajectory(path, types.SimpleNamespace(d=d), planner=self._planner,
                                       duration=duration)
        except PathError as exc:
            raise PathError(f"cart {cart} (d = {d:g} m): {exc}") from None

    @property
    def path(self):
        """The path of P."""
        return self._path

    @property
    def planner(self) -> str:
        return self._planner

    @property
    def duration(self) -> float:
        """Validated span ``[0, duration]`` [s]."""
        return self._duration

    @property
    def hitch_lengths(self) -> tuple[float, ...]:
        return self._d

    def __repr__(self) -> str:
        return (f"TrainReference(path={self._path!r}, hitch_lengths={self._d!r}, "
                f"planner={self._planner!r}, duration={self._duration!r})")

    def at(self, t: ArrayLike) -> TrainReferenceState:
        """The reference at time(s) ``t`` [s] (floats and arrays as
        :meth:`ReferenceTrajectory.at`, the per-cart fields with a last axis of N)."""
        scalar = np.ndim(t) == 0
        tt = np.asarray(t, dtype=float).reshape(-1)
        r0 = self._refs[0][0].at(tt)
        n = len(self._d)
        thetas, ws, wds = (np.empty((tt.size, n)) for _ in range(3))
        pts = np.empty((tt.size, n, 2))
        if self._planner == "paper":
            A = np.zeros(tt.size)  # 2 Σ_{j<i} β_j
            Ad = np.zeros(tt.size)
            Add = np.zeros(tt.size)
            K = np.stack([r0.x, r0.y], axis=-1)
            for i, (ref, _) in enumerate(self._refs):
                r = r0 if i == 0 else ref.at(tt)
                beta = r0.phi - r.theta  # eq. 14's arcsin(d_i c / 2)
                beta_d = r0.w1 - r.w2
                beta_dd = r0.w1_dot - r.w2_dot
                thetas[:, i] = r0.phi - (A + beta)
                ws[:, i] = r0.w1 - (Ad + beta_d)
                wds[:, i] = r0.w1_dot - (Add + beta_dd)
                A, Ad, Add = A + 2 * beta, Ad + 2 * beta_d, Add + 2 * beta_dd
                K = K - self._d[i] * np.stack([np.cos(thetas[:, i]), np.sin(thetas[:, i])], -1)
                pts[:, i] = K
        else:
            s, sd, sdd = tt, np.ones(tt.size), np.zeros(tt.size)
            for i, (ref, t0) in enumerate(self._refs):
                r = r0 if i == 0 else ref.at(s - t0)
                th = r.theta
                if i > 0:  # the branch of θ_i nearest θ_{i−1} (|hitch| < π)
                    th = th + _TWO_PI * np.round((thetas[:, i - 1] - th) / _TWO_PI)
                thetas[:, i] = th
                ws[:, i] = r.w2 * sd
                wds[:, i] = r.w2_dot * sd**2 + r.w2 * sdd
                pts[:, i, 0], pts[:, i, 1] = r.x2, r.y2
                if i + 1 < n:
                    si, sdi, sddi = ref.trailer_time(s - t0)
                    s, sd, sdd = si + t0, sdi * sd, sddi * sd**2 + sdi * sdd
        head = (r0.x, r0.y, r0.phi, r0.v, r0.w1, r0.v_dot, r0.w1_dot)
        if scalar:
            return TrainReferenceState(*(float(np.asarray(f).reshape(-1)[0]) for f in head),
                                       thetas[0], ws[0], wds[0], pts[0])
        shape = np.shape(t)
        return TrainReferenceState(*(np.reshape(f, shape) for f in head),
                                   thetas.reshape(shape + (n,)), ws.reshape(shape + (n,)),
                                   wds.reshape(shape + (n,)), pts.reshape(shape + (n, 2)))
