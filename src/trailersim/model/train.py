"""Trains: a tractor with N on-axle trailers, actively articulated or passive (docs/model.md §13).

Each trailer is the paper's: an on-axle cart hitched at the axle midpoint of the body ahead
(K_0 = P, K_i = K_{i−1} − d_i [cos θ_i, sin θ_i]). :class:`TrainVehicle` gives every cart mecanum
wheels and a hitch motor (τm_i between body i−1 and body i), so every heading is an input;
:class:`PassiveTrainVehicle` tows every cart on ordinary wheels (no lateral slip at any K_i). With
one trailer they are :class:`~trailersim.model.ActiveVehicle` and
:class:`~trailersim.model.PassiveVehicle` (tested to 1e-12).

The dynamics are built from the bodies' positions, not written out per N: every body (tractor,
its two wheels, each cart and its two wheels) sits at p = P + Σ_j R(α_j) c_j (α_0 = φ, α_j = θ_j,
c_j constant offsets in the frame of body j), so its Jacobian is analytic, M(q) = Σ m JᵀJ + Σ I e eᵀ
(appendix eqs. 50-54 summed over the train) and, since column j of J depends on α_j only, the
Christoffel-symbol C(q, q̇) equals Σ m Jᵀ J̇ (Ṁ − 2C = Σ m (J̇ᵀJ − JᵀJ̇) is skew). The reduction
is the paper's eq. 8: M̄ = Sᵀ M S, C̄ = Sᵀ (M Ṡ + C S), N̄ = Sᵀ N.

References
----------
.. [1] Liu, Yue, Guo, Zhang, European Journal of Control (2020), doi:10.1016/j.ejcon.2019.12.003,
   eqs. 1-9 and appendix eqs. 50-58 (one trailer).
.. [2] Altafini, "Some properties of the general n-trailer", Int. J. Control 74 (2001) 409-424
   (the on-axle train's kinematics).
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from collections.abc import Sequence
from typing import ClassVar

import numpy as np
from numpy.typing import ArrayLike

from trailersim.errors import ParameterError
from trailersim.model.base import VehicleModel, _stacked, _Vec, _vector
from trailersim.model.params import VehicleParams

__all__ = ["MAX_TRAILERS", "TrailerParams", "TrainVehicle", "PassiveTrainVehicle"]

#: Most trailers a train may have. The model is generic in N; the bound keeps a typo (1000 carts)
#: from building a 1003-coordinate model, and is far above any tugger or road train.
MAX_TRAILERS: int = 20


@dataclasses.dataclass(frozen=True, slots=True, kw_only=True)
class TrailerParams:
    """One cart of a train, SI units (the trailer fields of
    :class:`~trailersim.model.params.VehicleParams`).

    Attributes
    ----------
    d : float
        Hitch length: from the hitch K_{i−1} (the axle midpoint of the body ahead; P for the first
        cart) to this cart's axle midpoint K_i [m]. ``> 0``.
    a : float
        From K_i to the cart's centroid, toward the hitch [m]. ``0 <= a < d``.
    m2 : float
        Body mass, wheels excluded [kg]. ``> 0``.
    J2 : float
        Body yaw inertia about its centroid [kg m²]. ``> 0``.
    m4 : float
        Mass of one of its two (lumped) wheels, at K_i ± b sideways [kg]. ``>= 0``.
    Itw : float
        Yaw inertia of one wheel [kg m²]. ``>= 0``.

    Examples
    --------
    >>> TrailerParams.paper().replace(d=0.5).d
    0.5
    """

    d: float
    a: float
    m2: float
    J2: float
    m4: float
    Itw: float

    # field -> (unit, kind, strictly positive?)
    _RULES: ClassVar[dict[str, tuple[str, str, bool]]] = {
        "d": ("m", "a length", True),
        "a": ("m", "a centroid offset", False),
        "m2": ("kg", "a mass", True),
        "J2": ("kg m^2", "a body inertia", True),
        "m4": ("kg", "a wheel mass", False),
        "Itw": ("kg m^2", "a wheel inertia", False),
    }

    def __post_init__(self) -> None:
        for name, (unit, kind, strict) in self._RULES.items():
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, numbers.Real):
                raise ParameterError(
                    f"TrailerParams.{name} = {value!r} is invalid: give {kind} as a finite real "
                    f"number [{unit}]")
            value = float(value)
            if not (math.isfinite(value) and (value > 0.0 if strict else value >= 0.0)):
                raise ParameterError(
                    f"TrailerParams.{name} = {value!r} {unit} is invalid: {kind} must be a "
                    f"finite number {'> 0' if strict else '>= 0'}")
            object.__setattr__(self, name, value)
        if not self.a < self.d:
            raise ParameterError(
                f"TrailerParams.a = {self.a!r} m is invalid with d = {self.d!r} m: the centroid "
                f"must lie between the cart's axle and its hitch, 0 <= a < d")
        # the cart's second moment about the hitch, as VehicleParams checks its I_theta: a
        # length or mass far outside any physical range overflows it (and every metric after)
        try:
            moment = self.m2 * (self.d - self.a) ** 2 + self.J2 + 2.0 * self.m4 * self.d ** 2 + (
                2.0 * self.Itw)
        except OverflowError:  # a float's power beyond the range
            moment = math.inf
        if not math.isfinite(moment):
            raise ParameterError(
                f"TrailerParams: m2 (d - a)^2 + J2 + 2 m4 d^2 + 2 Itw overflows with d = "
                f"{self.d!r} m, a = {self.a!r} m, m2 = {self.m2!r} kg, m4 = {self.m4!r} kg: these "
                "fields are far outside any physical range; give values whose moment is finite")

    @classmethod
    def from_vehicle(cls, params: VehicleParams) -> TrailerParams:
        """The trailer of a :class:`~trailersim.model.params.VehicleParams` (d, a, m2, J2, m4,
        Itw)."""
        return cls(d=params.d, a=params.a, m2=params.m2, J2=params.J2, m4=params.m4,
                   Itw=params.Itw)

    @classmethod
    def paper(cls) -> TrailerParams:
        """The paper's trailer (Table 3): d = 0.4 m, a = 0, m2 = 0.75 kg, J2 = 0.0009 kg m²,
        m4 = 0.07 kg, Itw = 6e-5 kg m²."""
        return cls.from_vehicle(VehicleParams.paper())

    def replace(self, **changes: float) -> TrailerParams:
        """A copy with some fields changed, validated like a new instance."""
        unknown = [k for k in changes if k not in self._RULES]
        if unknown:
            raise ParameterError(
                f"TrailerParams.replace(): unknown field(s) {', '.join(map(repr, unknown))}; "
                f"valid fields are {', '.join(self._RULES)}")
        return dataclasses.replace(self, **changes)


def _resolve_trailers(trailers: object, params: VehicleParams,
                      who: str) -> tuple[TrailerParams, ...]:
    """``trailers`` (a count, or a sequence of TrailerParams) as the tuple of carts."""
    if isinstance(trailers, numbers.Integral) and not isinstance(trailers, bool):
        n = int(trailers)
        if not 1 <= n <= MAX_TRAILERS:
            raise ParameterError(
                f"{who}.trailers = {n!r} is invalid: give a number of trailers from 1 to "
                f"{MAX_TRAILERS}")
        return (TrailerParams.from_vehicle(params),) * n
    if isinstance(trailers, (tuple, list)) and all(isinstance(t, TrailerParams)
                                                   for t in trailers):
        if not 1 <= len(trailers) <= MAX_TRAILERS:
            raise ParameterError(
                f"{who}.trailers has {len(trailers)} entries: give 1 to {MAX_TRAILERS} "
                f"TrailerParams")
        return tuple(trailers)
    raise ParameterError(
        f"{who}.trailers = {trailers!r} is invalid: give a count (1 to {MAX_TRAILERS}, the "
        f"params' trailer repeated) or a sequence of trailersim.model.TrailerParams")


def _train_compiled(model, family: int):
    """``(family, packed constants)`` of a train, the constants None for bodies off the on-axle
    hitch chain the compiled kernels assume (the readable loop then runs it)."""
    from trailersim.model import _train_kernels

    try:
        return family, _train_kernels.pack(model)
    except ValueError:
        return family, None


@dataclasses.dataclass(frozen=True)
class _Train(VehicleModel):
    """The bodies both trains share: M(q), C(q, q̇), N(q) of the unconstrained train and the
    geometry of the carts. ``trailers``: a count (the trailer of ``params`` repeated) or a
    sequence of :class:`TrailerParams`; ``params`` gives the tractor (and b, r)."""

    trailers: int | tuple[TrailerParams, ...] = 1

    carts: tuple[TrailerParams, ...] = dataclasses.field(init=False, repr=False, compare=False)
    # bodies: mass (B,), offsets along / across each angle's frame (B, N+1), yaw inertia summed
    # per angle (N+1,), hitch lengths (N,)
    _m: _Vec = dataclasses.field(init=False, repr=False, compare=False)
    _cx: _Vec = dataclasses.field(init=False, repr=False, compare=False)
    _cy: _Vec = dataclasses.field(init=False, repr=False, compare=False)
    _I: _Vec = dataclasses.field(init=False, repr=False, compare=False)
    _d: _Vec = dataclasses.field(init=False, repr=False, compare=False)
    _m2: _Vec = dataclasses.field(init=False, repr=False, compare=False)  # (2B, 1): m per row of J

    def __post_init__(self) -> None:
        super().__post_init__()
        who = type(self).__name__
        carts = _resolve_trailers(self.trailers, self.params, who)
        if isinstance(self.trailers, list):
            object.__setattr__(self, "trailers", tuple(self.trailers))  # hashable
        object.__setattr__(self, "carts", carts)
        p, n = self.params, len(carts)
        bodies = []  # (mass, yaw inertia, its angle index, offsets {angle index: (along, across)})
        bodies.append((p.m1, p.J1, 0, {0: (p.l, 0.0)}))  # tractor body at Pc (eq. 50)
        for side in (1.0, -1.0):  # tractor wheels at P ± b sideways
            bodies.append((p.m3, p.Iw, 0, {0: (0.0, side * p.b)}))
        for i, c in enumerate(carts, start=1):
            ahead = {j: (-carts[j - 1].d, 0.0) for j in range(1, i)}  # K_{i−1} − P
            bodies.append((c.m2, c.J2, i, {**ahead, i: (-(c.d - c.a), 0.0)}))  # centroid (eq. 51)
            for side in (1.0, -1.0):  # its two wheels at K_i ± b sideways
                bodies.append((c.m4, c.Itw, i, {**ahead, i: (-c.d, side * p.b)}))
        B = len(bodies)
        m, cx, cy, inertia = np.empty(B), np.zeros((B, n + 1)), np.zeros((B, n + 1)), np.zeros(
            n + 1)
        for k, (mass, yaw, idx, offsets) in enumerate(bodies):
            m[k] = mass
            inertia[idx] += yaw
            for j, (along, across) in offsets.items():
                cx[k, j], cy[k, j] = along, across
        for name, value in (("_m", m), ("_cx", cx), ("_cy", cy), ("_I", inertia),
                            ("_d", np.array([c.d for c in carts])),
                            ("_m2", np.repeat(m, 2)[:, None])):
            value.setflags(write=False)
            object.__setattr__(self, name, value)

    # ------------------------------------------------------------------ sizes and names
    @property
    def n_trailers(self) -> int:
        """N, the number of trailers."""
        return len(self.carts)

    @property
    def hitch_lengths(self) -> tuple[float, ...]:
        """d_1 … d_N [m]."""
        return tuple(float(c.d) for c in self.carts)

    @property
    def body_constants(self) -> tuple[_Vec, _Vec, _Vec, _Vec, _Vec]:
        """The constants the dynamics are built from, read-only (for the compiled kernels,
        :func:`trailersim.model._train_kernels.pack`): ``(m, cx, cy, I, d)`` — every body's mass
        (B,) [kg], its offsets along and across the frame of each angle φ, θ1 … θN (B, N + 1) [m],
        the yaw inertia summed per angle (N + 1,) [kg m²] and the hitch lengths (N,) [m]."""
        return self._m, self._cx, self._cy, self._I, self._d

    @property
    def n_q(self) -> int:  # type: ignore[override]
        """N + 3 entries of q = [x1, y1, φ, θ1, …, θN]."""
        return len(self.carts) + 3

    @property
    def q_names(self) -> tuple[str, ...]:  # type: ignore[override]
        return ("x1", "y1", "phi", *(f"theta{i}" for i in range(1, len(self.carts) + 1)))

    # ------------------------------------------------------------------ full model
    def _jacobians(self, q: _Vec, q_dot: _Vec | None = None) -> tuple[_Vec, _Vec | None]:
        """The bodies' position Jacobians J (B, 2, n_q) and, given q̇, their rates J̇.

        Body k is at P + Σ_j R(α_j) (cx_kj, cy_kj); column j of J is dR(α_j)/dα_j c_kj, and its
        rate is −R(α_j) c_kj α̇_j.
        """
        B, n_q = self._m.size, self.n_q
        ca, sa = np.cos(q[2:]), np.sin(q[2:])
        cx, cy = self._cx, self._cy
        J = np.zeros((B, 2, n_q))
        J[:, 0, 0] = J[:, 1, 1] = 1.0
        J[:, 0, 2:] = -cx * sa - cy * ca
        J[:, 1, 2:] = cx * ca - cy * sa
        if q_dot is None:
            return J, None
        rates = q_dot[2:]
        Jd = np.zeros((B, 2, n_q))
        Jd[:, 0, 2:] = (-cx * ca + cy * sa) * rates
        Jd[:, 1, 2:] = (-cx * sa - cy * ca) * rates
        return J, Jd

    def _M_C(self, q: _Vec, q_dot: _Vec | None) -> tuple[_Vec, _Vec | None]:
        J, Jd = self._jacobians(q, q_dot)
        n_q = self.n_q
        J = J.reshape(-1, n_q)  # the bodies' Jacobians stacked, (2B, n_q)
        mJ = J * self._m2
        M = mJ.T @ J  # Σ m JᵀJ
        M[2:, 2:] += np.diag(self._I)  # Σ I e eᵀ
        C = None if Jd is None else mJ.T @ Jd.reshape(-1, n_q)  # Σ m Jᵀ J̇
        return M, C

    def M(self, q: ArrayLike) -> _Vec:
        """Inertia matrix M(q) of the unconstrained train, shape (n_q, n_q) (eq. 7 for N = 1).

        Parameters
        ----------
        q : array_like, shape (n_q,)
            [x1, y1, φ, θ1, …, θN]  [m, m, rad, rad…].

        Returns
        -------
        ndarray, shape (n_q, n_q)
            Σ m JᵀJ + Σ I e eᵀ over every body and wheel; symmetric positive definite
            [kg, kg m, kg m²].
        """
        return self._M_C(_vector(q, self.n_q, "q"), None)[0]

    def C(self, q: ArrayLike, q_dot: ArrayLike) -> _Vec:
        """Coriolis/centripetal matrix C(q, q̇), shape (n_q, n_q): the Christoffel-symbol choice
        (equal to Σ m Jᵀ J̇ here), so Ṁ − 2C is skew-symmetric (Property 2; eq. 7 for N = 1)."""
        q = _vector(q, self.n_q, "q")
        return self._M_C(q, _vector(q_dot, self.n_q, "q_dot"))[1]

    def _N_full(self, q: _Vec) -> _Vec:
        """N(q), shape (n_q, N + 2): wheel forces τr/r, τl/r along the tractor's heading at its
        wheels; τm_i is +1 on θ_i and −1 on the body ahead (eq. 7 for N = 1)."""
        n, b, r = len(self.carts), self.params.b, self.params.r
        cp, sp = math.cos(q[2]), math.sin(q[2])
        N = np.zeros((n + 3, n + 2))
        N[0, :2] = cp / r
        N[1, :2] = sp / r
        N[2, 0], N[2, 1] = b / r, -b / r
        for i in range(1, n + 1):
            N[2 + i, 1 + i] = 1.0
            N[1 + i, 1 + i] = -1.0
        return N

    # ------------------------------------------------------------------ geometry
    def trailer_points(self, q: ArrayLike) -> _Vec:
        """Every cart's axle midpoint K_i = K_{i−1} − d_i [cos θ_i, sin θ_i], K_0 = P.

        Parameters
        ----------
        q : array_like, shape (..., n_q)
            Configuration(s) [m, m, rad, rad…].

        Returns
        -------
        ndarray, shape (..., N, 2)
            [x_i, y_i] of K_1 … K_N [m].
        """
        q = _stacked(q, self.n_q, "q")
        th = q[..., 3:]
        steps = self._d[:, None] * np.stack([np.cos(th), np.sin(th)], axis=-1)  # d_i e(θ_i)
        return q[..., None, :2] - np.cumsum(steps, axis=-2)

    def trailer_point(self, q: ArrayLike) -> _Vec:
        """The last cart's axle midpoint K_N, shape (..., 2) [m] (the paper's K for N = 1)."""
        return self.trailer_points(q)[..., -1, :]

    def hitch_angles(self, q: ArrayLike) -> _Vec:
        """Every hitch angle φ − θ1, θ1 − θ2, …, θ_{N−1} − θ_N [rad], shape (..., N)."""
        q = _stacked(q, self.n_q, "q")
        return q[..., 2:-1] - q[..., 3:]

    def hitch_angle(self, q: ArrayLike) -> _Vec | np.float64:
        """The first hitch angle φ − θ1 [rad], shape (...)."""
        q = _stacked(q, self.n_q, "q")
        return q[..., 2] - q[..., 3]

    def trailer_yaw_rate(self, q: ArrayLike, u: ArrayLike) -> _Vec:
        """The first cart's yaw rate θ̇1 [rad/s], shape (...) (what the metrics read)."""
        return self.trailer_yaw_rates(q, u)[..., 0]

    def G_tractor(self, q: _Vec) -> _Vec:
        """No lateral slip at P: [sin φ, −cos φ, 0, …] q̇ = 0 (eqs. 1-2), shape (1, n_q)."""
        G = np.zeros((1, self.n_q))
        G[0, 0], G[0, 1] = math.sin(q[2]), -math.cos(q[2])
        return G

    # ------------------------------------------------------------------ reduced model
    def _S_Sdot(self, q: _Vec, u: _Vec) -> tuple[_Vec, _Vec]:
        raise NotImplementedError

    def _reduced(self, q: _Vec, u: _Vec) -> tuple[_Vec, _Vec, _Vec, _Vec]:
        """(M̄, C̄, N̄, S) without validation (eq. 8: C evaluated at q̇ = S u)."""
        S, Sdot = self._S_Sdot(q, u)
        M, C = self._M_C(q, S @ u)
        Mbar = S.T @ M @ S
        Cbar = S.T @ (M @ Sdot + C @ S)
        Nbar = S.T @ self._N_full(q)[:, : self.n_tau]
        return 0.5 * (Mbar + Mbar.T), Cbar, Nbar, S

    def S(self, q: ArrayLike) -> _Vec:
        """Kinematic map q̇ = S(q) u, shape (n_q, n_u) (eq. 3 for N = 1)."""
        q = _vector(q, self.n_q, "q")
        return self._S_Sdot(q, np.zeros(self.n_u))[0]

    def reduced_matrices(self, q: ArrayLike, u: ArrayLike) -> tuple[_Vec, _Vec, _Vec]:
        """``M̄ = Sᵀ M S``, ``C̄ = Sᵀ (M Ṡ + C S)``, ``N̄ = Sᵀ N`` of M̄ u̇ + C̄ u + τd = N̄ τ
        (eqs. 8-9), with Ṡ and C evaluated along q̇ = S(q) u.

        Parameters
        ----------
        q : array_like, shape (n_q,)
            [x1, y1, φ, θ1, …, θN]  [m, m, rad, rad…].
        u : array_like, shape (n_u,)
            Velocities [m/s, rad/s…].

        Returns
        -------
        Mbar : ndarray, shape (n_u, n_u)
            Symmetric positive definite (Property 3).
        Cbar : ndarray, shape (n_u, n_u)
            M̄̇ − 2 C̄ is skew-symmetric along q̇ = S u (Property 4).
        Nbar : ndarray, shape (n_u, n_tau)
        """
        q = _vector(q, self.n_q, "q")
        u = _vector(u, self.n_u, "u")
        return self._reduced(q, u)[:3]

    def project_disturbance(self, q: ArrayLike, tau_d: ArrayLike) -> _Vec:
        """The specified disturbance [τd1, τd2, τd3] in this train's reduced coordinates.

        It is the single-trailer generalised force (eq. 9: τd1 on v, τd2 on w1, τd3 on the first
        cart's heading). Lifted to the configuration space, F = [τd1 cos φ, τd1 sin φ, τd2, τd3,
        0, …] (the other carts undisturbed), it enters this train as Sᵀ F (the same power at every
        velocity), which for one trailer is the paper's (and the passive vehicle's) projection.

        Parameters
        ----------
        q : array_like, shape (n_q,)
            Configuration [m, m, rad, rad…].
        tau_d : array_like, shape (3,)
            [τd1, τd2, τd3]  [N, N m, N m].

        Returns
        -------
        ndarray, shape (n_u,)
        """
        q = _vector(q, self.n_q, "q")
        tau_d = _vector(tau_d, 3, "tau_d")
        F = np.zeros(self.n_q)
        F[0], F[1] = tau_d[0] * math.cos(q[2]), tau_d[0] * math.sin(q[2])
        F[2], F[3] = tau_d[1], tau_d[2]
        return self._S_Sdot(q, np.zeros(self.n_u))[0].T @ F

    def rhs(
        self,
        q: Sequence[float],
        u: Sequence[float],
        tau: Sequence[float],
        tau_d: Sequence[float],
    ) -> tuple[tuple[float, ...], tuple[float, ...]]:
        """Scalar kernel of :meth:`derivatives` without the argument checks (the plant's loop)."""
        q, u = np.asarray(q, dtype=float), np.asarray(u, dtype=float)
        Mbar, Cbar, Nbar, S = self._reduced(q, u)
        u_dot = np.linalg.solve(Mbar, Nbar @ np.asarray(tau, dtype=float) - Cbar @ u
                                - np.asarray(tau_d, dtype=float))  # eq. 9
        return tuple((S @ u).tolist()), tuple(u_dot.tolist())


@dataclasses.dataclass(frozen=True)
class TrainVehicle(_Train):
    """A tractor with N actively articulated on-axle trailers (mecanum wheels, a hitch motor each).

    Parameters
    ----------
    params : VehicleParams, optional
        The tractor, the track b and wheel radius r; with ``trailers`` a count, also the trailer.
        The paper's Table 3 by default.
    trailers : int or sequence of TrailerParams, optional
        The number of carts, each the trailer of ``params`` (1 by default, the paper's vehicle), or
        the carts themselves, first to last (1 to :data:`MAX_TRAILERS`).

    Attributes
    ----------
    n_q, n_u, n_tau : int
        N + 3, N + 2, N + 2: q = [x1, y1, φ, θ1, …, θN], u = [v, w1, w2, …, w_{N+1}]
        (w_{i+1} = θ̇_i),
        τ = [τr, τl, τm1, …, τmN] (τm_i between body i−1 and cart i, as the paper's τm).

    Notes
    -----
    q̇ = S u with S = [[cos φ, 0], [sin φ, 0], [0, I_{N+1}]] (eq. 3 with every θ̇_i an input);
    only the tractor is constrained (no lateral slip at P). See docs/model.md §13.

    Examples
    --------
    >>> veh = TrainVehicle(trailers=3)
    >>> veh.n_q, veh.n_u, veh.input_names
    (6, 5, ('v', 'w1', 'w2', 'w3', 'w4'))
    >>> veh.trailer_points([0.0, 0.0, 0.0, 0.0, 0.0, 0.0]).round(3).tolist()
    [[-0.4, 0.0], [-0.8, 0.0], [-1.2, 0.0]]
    """

    name: ClassVar[str] = "train"
    steered_trailer: ClassVar[bool] = True

    def _compiled_constants(self):
        """The compiled form of these dynamics (:mod:`trailersim.model._train_kernels`)."""
        return _train_compiled(self, 2)

    @property
    def n_u(self) -> int:  # type: ignore[override]
        return len(self.carts) + 2

    @property
    def n_tau(self) -> int:  # type: ignore[override]
        return len(self.carts) + 2

    @property
    def input_names(self) -> tuple[str, ...]:  # type: ignore[override]
        return ("v", *(f"w{i}" for i in range(1, len(self.carts) + 2)))

    @property
    def torque_names(self) -> tuple[str, ...]:  # type: ignore[override]
        return ("tau_r", "tau_l", *(f"tau_m{i}" for i in range(1, len(self.carts) + 1)))

    def _S_Sdot(self, q: _Vec, u: _Vec) -> tuple[_Vec, _Vec]:
        n_q, n_u = self.n_q, self.n_u
        cp, sp = math.cos(q[2]), math.sin(q[2])
        S = np.zeros((n_q, n_u))
        S[0, 0], S[1, 0] = cp, sp
        S[2:, 1:] = np.eye(n_u - 1)
        Sdot = np.zeros((n_q, n_u))
        Sdot[0, 0], Sdot[1, 0] = -sp * u[1], cp * u[1]
        return S, Sdot

    def G(self, q: ArrayLike) -> _Vec:
        """Constraint matrix, G(q) q̇ = 0, shape (1, n_q): no lateral slip at P (eq. 2)."""
        return self.G_tractor(_vector(q, self.n_q, "q"))

    def N(self, q: ArrayLike) -> _Vec:
        """Input matrix N(q), shape (n_q, N + 2), torques [τr, τl, τm1, …, τmN] (eq. 7)."""
        return self._N_full(_vector(q, self.n_q, "q"))

    def trailer_yaw_rates(self, q: ArrayLike, u: ArrayLike) -> _Vec:
        """Every cart's yaw rate θ̇_i = w_{i+1}, inputs of the active train, shape (..., N)."""
        return _stacked(u, self.n_u, "u")[..., 2:]


@dataclasses.dataclass(frozen=True)
class PassiveTrainVehicle(_Train):
    """A tractor towing N passive on-axle carts (ordinary wheels, no hitch motors).

    Parameters
    ----------
    params, trailers
        As for :class:`TrainVehicle`.

    Attributes
    ----------
    n_q, n_u, n_tau : int
        N + 3, 2, 2: q = [x1, y1, φ, θ1, …, θN], u = [v, w1], τ = [τr, τl].

    Notes
    -----
    No lateral slip at every axle midpoint K_i: with ψ_i = θ_{i−1} − θ_i (θ_0 = φ) and v_0 = v,
    θ̇_i = v_{i−1} sin ψ_i / d_i and v_i = v_{i−1} cos ψ_i, so θ̇_i = v g_i(q) with
    g_i = (Π_{j<i} cos ψ_j) sin ψ_i / d_i. See docs/model.md §13.

    Examples
    --------
    >>> veh = PassiveTrainVehicle(trailers=2)
    >>> veh.n_q, veh.n_u, veh.torque_names
    (5, 2, ('tau_r', 'tau_l'))
    """

    name: ClassVar[str] = "passive_train"
    n_u: ClassVar[int] = 2
    n_tau: ClassVar[int] = 2
    input_names: ClassVar[tuple[str, ...]] = ("v", "w1")
    torque_names: ClassVar[tuple[str, ...]] = ("tau_r", "tau_l")
    steered_trailer: ClassVar[bool] = False

    def _compiled_constants(self):
        """The compiled form of these dynamics (:mod:`trailersim.model._train_kernels`)."""
        return _train_compiled(self, 3)

    def _rates(self, q: _Vec, v: float, w1: float) -> tuple[_Vec, _Vec]:
        """(g, ġ): θ̇_i = v g_i(q), and ġ_i along q̇ = S u, by the recursion over the carts."""
        n = len(self.carts)
        g, g_dot = np.empty(n), np.empty(n)
        nu, nu_dot = 1.0, 0.0  # v_{i−1} / v and its rate
        heading_rate = w1  # θ̇_{i−1}, θ̇_0 = φ̇ = w1
        for i in range(n):
            psi = q[2 + i] - q[3 + i]
            s, c = math.sin(psi), math.cos(psi)
            g[i] = nu * s / self._d[i]
            rate = v * g[i]  # θ̇_i
            psi_dot = heading_rate - rate
            g_dot[i] = (nu_dot * s + nu * c * psi_dot) / self._d[i]
            nu, nu_dot = nu * c, nu_dot * c - nu * s * psi_dot
            heading_rate = rate
        return g, g_dot

    def _S_Sdot(self, q: _Vec, u: _Vec) -> tuple[_Vec, _Vec]:
        cp, sp = math.cos(q[2]), math.sin(q[2])
        g, g_dot = self._rates(q, float(u[0]), float(u[1]))
        S = np.zeros((self.n_q, 2))
        S[0, 0], S[1, 0], S[2, 1] = cp, sp, 1.0
        S[3:, 0] = g
        Sdot = np.zeros((self.n_q, 2))
        Sdot[0, 0], Sdot[1, 0] = -sp * u[1], cp * u[1]
        Sdot[3:, 0] = g_dot
        return S, Sdot

    def G(self, q: ArrayLike) -> _Vec:
        """Constraint matrix, shape (N + 1, n_q): no lateral slip at P and at every K_i.

        Row i ≥ 1: [sin θ_i, −cos θ_i, 0, d_1 cos(θ_i − θ_1), …, d_i cos(θ_i − θ_i), 0, …], the
        lateral velocity of K_i (for N = 1, the passive vehicle's second row).
        """
        q = _vector(q, self.n_q, "q")
        n = len(self.carts)
        G = np.zeros((n + 1, self.n_q))
        G[0] = self.G_tractor(q)[0]
        th = q[3:]
        for i in range(n):
            G[1 + i, 0], G[1 + i, 1] = math.sin(th[i]), -math.cos(th[i])
            G[1 + i, 3: 4 + i] = self._d[: i + 1] * np.cos(th[i] - th[: i + 1])
        return G

    def N(self, q: ArrayLike) -> _Vec:
        """Input matrix, shape (n_q, 2): the wheel-torque columns of the train's N(q)."""
        return self._N_full(_vector(q, self.n_q, "q"))[:, :2]

    def trailer_yaw_rates(self, q: ArrayLike, u: ArrayLike) -> _Vec:
        """Every cart's yaw rate θ̇_i = v g_i(q) from the no-slip constraints, shape (..., N)."""
        q = _stacked(q, self.n_q, "q")
        u = _stacked(u, 2, "u")
        psi = q[..., 2:-1] - q[..., 3:]
        ahead = np.cumprod(np.cos(psi), axis=-1)  # v_i / v
        ahead = np.concatenate([np.ones_like(psi[..., :1]), ahead[..., :-1]], axis=-1)
        return u[..., :1] * ahead * np.sin(psi) / self._d
