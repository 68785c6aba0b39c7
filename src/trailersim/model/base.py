"""The vehicle model protocol and what the built-in tractor-trailers share; the plant integrator.

:class:`VehicleModel` is the protocol every vehicle implements (sizes, names, ``S(q)``, the
reduced dynamics, the disturbance projection, the trailer geometry). :class:`TractorTrailer` holds
the bodies of one tractor with one on-axle trailer (eq. 7), from which
:class:`~trailersim.model.ActiveVehicle` and :class:`~trailersim.model.PassiveVehicle` derive.
:func:`rk4_step` integrates any model; :func:`wrap_angle` is the one angle-wrapping rule of the
package. The equations as implemented are in docs/model.md.

Sign convention of the disturbance (eq. 9): M̄ u̇ + C̄ u + τd = N̄ τ, so a positive τd opposes
positive motion (a resistance).

References
----------
.. [1] Liu, Yue, Guo, Zhang, "Trajectory planning and robust tracking control for a class of active
   articulated tractor-trailer vehicle with on-axle structure", European Journal of Control (2020),
   doi:10.1016/j.ejcon.2019.12.003. Eqs. 1-4 (kinematics), 7-9 (dynamics), appendix eqs. 50-58.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from collections.abc import Sequence
from typing import ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from trailersim.errors import ParameterError
from trailersim.model.params import VehicleParams

__all__ = ["DEFAULT_PLANT_STEP", "VehicleModel", "TractorTrailer", "rk4_step", "wrap_angle"]

DEFAULT_PLANT_STEP: float = 1e-3
"""Default plant integration step [s] for :func:`rk4_step`.

The sliding-mode torque controller runs at 1 kHz and holds its torque over each period (zero-order
hold), so a 1 ms plant step makes every RK4 step see a constant τ and τd, and the integrator never
straddles a torque jump. The fastest closed-loop time scale is the SMC's PI surface, 1/φ_i =
1/15 s ≈ 67 ms (Section 7), about 67 steps, so RK4's O(h⁴) global error is negligible there (the
step-halving test of the simulation quantifies it). With τ = 0 the kinetic energy drifts by less
than 1e-6 (relative) over 20 s at this step (tested).
"""

_Vec = NDArray[np.float64]


def _vector(x: ArrayLike, n: int, name: str) -> _Vec:
    """``x`` as a float array of shape (n,), or ValueError naming ``name`` and the shape."""
    a = np.asarray(x)
    if a.dtype.kind not in "iuf":
        raise ValueError(f"{name} must be a real array of shape ({n},), got dtype {a.dtype}")
    if a.shape != (n,):
        raise ValueError(f"{name} must have shape ({n},), got shape {a.shape}")
    return a.astype(float, copy=False)


def _stacked(x: ArrayLike, n: int, name: str) -> _Vec:
    """``x`` as a float array of shape (..., n), or ValueError naming ``name``."""
    a = np.asarray(x)
    if a.dtype.kind not in "iuf":
        raise ValueError(f"{name} must be a real array of shape (..., {n}), got dtype {a.dtype}")
    if a.ndim == 0 or a.shape[-1] != n:
        raise ValueError(f"{name} must have shape (..., {n}), got shape {a.shape}")
    return a.astype(float, copy=False)



def wrap_angle(a):
    """Wrap an angle (float or array) to (−π, π]: the one wrapping rule of trailersim."""
    if isinstance(a, float):
        w = (a + math.pi) % (2 * math.pi) - math.pi
        return math.pi if w == -math.pi else w
    w = np.remainder(np.asarray(a, dtype=float) + math.pi, 2 * math.pi) - math.pi
    w = np.where(w == -math.pi, math.pi, w)
    return float(w) if np.ndim(w) == 0 else w


@dataclasses.dataclass(frozen=True)
class VehicleModel:
    """The vehicle model protocol: what the simulator, the controllers and the metrics need.

    A model is a frozen dataclass holding its parameters (``params``). Subclass it to add a
    vehicle; the built-in ones are :class:`~trailersim.model.ActiveVehicle` and
    :class:`~trailersim.model.PassiveVehicle`. Nothing outside :mod:`trailersim.model` branches on
    a vehicle's name: the simulator, the controllers and the metrics read the sizes, the names and
    the capabilities below.

    Sizes and names (class attributes)
    ----------------------------------
    name : str
        Short name (``"active"``), used by the registry (:func:`register_vehicle`) and in labels.
    n_q, n_u, n_tau : int
        Entries of the configuration ``q``, the velocities ``u`` (with ``q̇ = S(q) u``) and the
        torques ``τ``.
    n_d : int
        Entries of the disturbance as it is specified (:mod:`trailersim.sim.disturbance` gives the
        active vehicle's generalised force, 3 entries); :meth:`project_disturbance` maps it onto
        this model's ``n_u`` reduced coordinates.
    q_names, input_names, torque_names : tuple of str
        Names of the entries of ``q``, ``u`` and ``τ``.
    steered_trailer : bool
        True when the trailer's heading is driven by an input (a hitch motor); False when the
        trailer is towed passively (its heading then has a natural reference, see
        docs/model.md §10.5).
    The compiled engine runs a model whose :meth:`compiled_plant` gives its dynamics in compiled
    form (the built-ins do); any other model runs in the readable loop.

    The reference planners plan one configuration ``[x, y, φ, θ]`` and the velocities
    ``[v, w1, w2]``; a model's inputs are the first ``n_u`` of them (:meth:`reference_inputs`).

    Methods to implement: :meth:`S`, :meth:`reduced_matrices`, :meth:`project_disturbance`,
    :meth:`trailer_point`, :meth:`hitch_angle`, :meth:`trailer_yaw_rate`. The scalar kernel
    :meth:`rhs` (used by :func:`rk4_step`) defaults to :meth:`derivatives`; override it for speed.
    """

    params: VehicleParams = dataclasses.field(default_factory=VehicleParams.paper)

    name: ClassVar[str] = "model"
    n_q: ClassVar[int] = 4
    n_u: ClassVar[int]
    n_tau: ClassVar[int]
    n_d: ClassVar[int] = 3
    q_names: ClassVar[tuple[str, ...]] = ("x1", "y1", "phi", "theta")
    input_names: ClassVar[tuple[str, ...]]
    torque_names: ClassVar[tuple[str, ...]]
    steered_trailer: ClassVar[bool]
    #: The train of this kind of vehicle (:func:`trailersim.model.with_trailers`), or None.
    train_class: ClassVar[type | None] = None

    def __post_init__(self) -> None:
        if not isinstance(self.params, VehicleParams):
            raise ParameterError(
                f"{type(self).__name__}.params = {self.params!r} is invalid: must be a "
                f"trailersim.model.params.VehicleParams"
            )

    def with_params(self, params: VehicleParams) -> VehicleModel:
        """The same model with other parameters (e.g. the controller's, under model mismatch)."""
        return dataclasses.replace(self, params=params)

    # ------------------------------------------------------------------ to implement
    def S(self, q: ArrayLike) -> _Vec:
        """Kinematic map ``q̇ = S(q) u``, shape (n_q, n_u) (eq. 3)."""
        raise NotImplementedError

    def reduced_matrices(self, q: ArrayLike, u: ArrayLike) -> tuple[_Vec, _Vec, _Vec]:
        """``M̄(q), C̄(q, u), N̄(q)`` of the reduced dynamics ``M̄ u̇ + C̄ u + τd = N̄ τ`` (eq. 9)."""
        raise NotImplementedError

    def project_disturbance(self, q: ArrayLike, tau_d: ArrayLike) -> _Vec:
        """The specified disturbance, shape (n_d,), in this model's reduced coordinates (n_u,)."""
        raise NotImplementedError

    def trailer_point(self, q: ArrayLike) -> _Vec:
        """The trailer axle point(s) K, shape (..., 2) [m], for configurations (..., n_q)."""
        raise NotImplementedError

    def hitch_angle(self, q: ArrayLike) -> _Vec | np.float64:
        """The hitch angle(s) φ − θ [rad], shape (...), for configurations (..., n_q)."""
        raise NotImplementedError

    def trailer_yaw_rate(self, q: ArrayLike, u: ArrayLike) -> _Vec:
        """The trailer's yaw rate θ̇ [rad/s], shape (...), for stacked (..., n_q) and (..., n_u)."""
        raise NotImplementedError

    # ------------------------------------------------------------------ trains (§13)
    @property
    def n_trailers(self) -> int:
        """N, the number of trailers (1 unless the model is a train)."""
        return 1

    @property
    def hitch_lengths(self) -> tuple[float, ...]:
        """d_1 … d_N [m], from each hitch to its cart's axle midpoint (what the planners read)."""
        return (float(self.params.d),)

    def trailer_points(self, q: ArrayLike) -> _Vec:
        """Every trailer's axle midpoint K_1 … K_N, shape (..., N, 2) [m]."""
        return np.asarray(self.trailer_point(q))[..., None, :]

    def trailer_yaw_rates(self, q: ArrayLike, u: ArrayLike) -> _Vec:
        """Every trailer's yaw rate θ̇_i [rad/s], shape (..., N)."""
        return np.asarray(self.trailer_yaw_rate(q, u))[..., None]

    def hitch_angles(self, q: ArrayLike) -> _Vec:
        """Every hitch angle φ − θ1, θ1 − θ2, … [rad], shape (..., N)."""
        return np.asarray(self.hitch_angle(q))[..., None]

    # ------------------------------------------------------------------ compiled form
    #: The methods whose equations a compiled form reproduces: a subclass that overrides any of
    #: them loses its parent's compiled form (it runs its own equations in the readable loop).
    DYNAMICS_METHODS: ClassVar[tuple[str, ...]] = (
        "S", "reduced_matrices", "rhs", "derivatives", "project_disturbance", "M", "C", "_N_full",
        "G", "N", "_reduced", "_S_Sdot", "_jacobians", "_M_C", "_rates", "posture_error",
        "from_posture_error", "hitch_angle", "hitch_angles", "trailer_yaw_rate", "reference_inputs")

    def compiled_plant(self):
        """This model's dynamics as the compiled engine takes them
        (:class:`~trailersim.model.compiled.CompiledPlant`), or None: the model then runs in the
        readable loop.

        A class provides a compiled form by defining ``_compiled_constants(self)`` next to the
        dynamics it reproduces; a subclass that overrides any of :attr:`DYNAMICS_METHODS` or a
        size does not inherit it.
        """
        owner = next((c for c in type(self).__mro__ if "_compiled_constants" in c.__dict__), None)
        if owner is None:
            return None
        for name in self.DYNAMICS_METHODS:
            if getattr(type(self), name, None) is not getattr(owner, name, None):
                return None
        for size in ("n_q", "n_u", "n_tau"):
            expected = getattr(owner, size, None)
            if isinstance(expected, int) and getattr(self, size) != expected:
                return None
        family, constants = owner.__dict__["_compiled_constants"](self)
        if constants is None:
            return None
        from trailersim.model.compiled import compiled_plant_of

        return compiled_plant_of(self, family, constants)

    # ------------------------------------------------------------------ defaults
    def rhs(
        self,
        q: Sequence[float],
        u: Sequence[float],
        tau: Sequence[float],
        tau_d: Sequence[float],
    ) -> tuple[tuple[float, ...], tuple[float, ...]]:
        """Scalar kernel of :meth:`derivatives` on plain sequences (the plant's hot loop).

        The default calls :meth:`derivatives`; the built-in models override it with closed forms.
        """
        q_dot, u_dot = self.derivatives(q, u, tau, tau_d)
        return tuple(q_dot.tolist()), tuple(u_dot.tolist())

    def reference_inputs(self, u_ref: ArrayLike) -> _Vec:
        """This model's inputs among the planned reference velocities ``[v, w1, w2]``: the first
        ``n_u`` (shape (..., n_u))."""
        return np.asarray(u_ref, dtype=float)[..., : self.n_u]

    def posture_error(self, q: ArrayLike, q_ref: ArrayLike) -> tuple[float, ...]:
        """``qe = T (q − q_r)`` with ``T = blockdiag(Γ(−φr), I)`` (eq. 17): the position error in
        the reference frame of the tractor, the angle errors wrapped to (−π, π].

        Parameters
        ----------
        q, q_ref : sequence of n_q floats
            Configuration and reference ``[x, y, φ, θ…]`` [m, m, rad, rad…].

        Returns
        -------
        tuple of n_q floats
            ``[ex, ey, eφ, eθ…]`` [m, m, rad, rad…].
        """
        dx, dy = q[0] - q_ref[0], q[1] - q_ref[1]
        cr, sr = math.cos(q_ref[2]), math.sin(q_ref[2])
        return (cr * dx + sr * dy, -sr * dx + cr * dy,
                *(wrap_angle(float(q[i] - q_ref[i])) for i in range(2, self.n_q)))

    def from_posture_error(self, q_ref: ArrayLike, qe: ArrayLike) -> _Vec:
        """The configuration whose posture error (eq. 17) about ``q_ref`` is ``qe`` (the inverse of
        :meth:`posture_error` for unwrapped angles), shape (n_q,)."""
        c, s = math.cos(q_ref[2]), math.sin(q_ref[2])
        q = np.empty(self.n_q)
        q[0] = q_ref[0] + c * qe[0] - s * qe[1]
        q[1] = q_ref[1] + s * qe[0] + c * qe[1]
        for i in range(2, self.n_q):
            q[i] = q_ref[i] + qe[i]
        return q

    # ------------------------------------------------------------------ generic, any model
    def derivatives(
        self, q: ArrayLike, u: ArrayLike, tau: ArrayLike, tau_d: ArrayLike
    ) -> tuple[_Vec, _Vec]:
        """State derivatives from the reduced dynamics (the readable reference path).

        Solves M̄(q) u̇ + C̄(q, q̇) u + τd = N̄(q) τ for u̇ (eq. 9) and forms q̇ = S(q) u (eq. 3).

        Parameters
        ----------
        q : array_like, shape (n_q,)
            Configuration [x1, y1, φ, θ]  [m, m, rad, rad].
        u : array_like, shape (n_u,)
            Inputs ([v, w1, w2] active, [v, w1] passive)  [m/s, rad/s, rad/s].
        tau : array_like, shape (n_tau,)
            Torques ([τr, τl, τm] active, [τr, τl] passive)  [N m].
        tau_d : array_like, shape (n_u,)
            Disturbance in the reduced coordinates, eq. 9 sign (opposes positive motion)
            [N, N m, N m]. For the passive vehicle this is the projected 2-vector, see
            :meth:`PassiveVehicle.project_disturbance`.

        Returns
        -------
        q_dot : ndarray, shape (4,)
            [ẋ1, ẏ1, φ̇, θ̇]  [m/s, m/s, rad/s, rad/s].
        u_dot : ndarray, shape (n_u,)
            [v̇, ẇ1, ẇ2] or [v̇, ẇ1]  [m/s², rad/s², rad/s²].

        References
        ----------
        .. [1] Liu et al. (2020), eqs. 3 and 9.
        """
        q = _vector(q, self.n_q, "q")
        u = _vector(u, self.n_u, "u")
        tau = _vector(tau, self.n_tau, "tau")
        tau_d = _vector(tau_d, self.n_u, "tau_d")
        Mbar, Cbar, Nbar = self.reduced_matrices(q, u)
        u_dot = np.linalg.solve(Mbar, Nbar @ tau - Cbar @ u - tau_d)  # eq. 9
        q_dot = self.S(q) @ u  # eq. 3
        return q_dot, u_dot

    def kinetic_energy(self, q: ArrayLike, u: ArrayLike) -> float:
        """Kinetic energy T = ½ uᵀ M̄(q) u [J] (appendix eq. 54 on the constraint manifold).

        Parameters
        ----------
        q : array_like, shape (n_q,)
            Configuration [m, m, rad, rad].
        u : array_like, shape (n_u,)
            Inputs [m/s, rad/s, ...].

        Returns
        -------
        float
            Conserved when τ = 0 and τd = 0 (Property 4).
        """
        q = _vector(q, self.n_q, "q")
        u = _vector(u, self.n_u, "u")
        Mbar = self.reduced_matrices(q, u)[0]
        return 0.5 * float(u @ Mbar @ u)


@dataclasses.dataclass(frozen=True)
class TractorTrailer(VehicleModel):
    """The bodies both built-in vehicles share, one tractor and one on-axle trailer: M(q),
    C(q, q̇) and N(q) of eq. 7, the trailer point K and the hitch angle."""

    # Constants of the scalar kernel, computed once from params (eq. 54):
    # (m0, A, Iφ, Iθ, m1 l, b, r, d).
    _k: tuple[float, ...] = dataclasses.field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        super().__post_init__()
        p = self.params
        object.__setattr__(self, "_k", (p.m0, p.A, p.I_phi, p.I_theta, p.m1 * p.l, p.b, p.r, p.d))

    # ------------------------------------------------------------------ full model, eq. 7
    def M(self, q: ArrayLike) -> _Vec:
        """Inertia matrix M(q) of the unconstrained system (eq. 7; appendix eq. 54).

        Parameters
        ----------
        q : array_like, shape (4,)
            Configuration [x1, y1, φ, θ]  [m, m, rad, rad].

        Returns
        -------
        ndarray, shape (4, 4)
            Symmetric positive definite (Property 1) [kg, kg m, kg m²].

        References
        ----------
        .. [1] Liu et al. (2020), eq. 7 and appendix eq. 54 (T = ½ q̇ᵀ M q̇).
        """
        q = _vector(q, 4, "q")
        m0, A, I_phi, I_theta, m1l = self._k[:5]
        sp, cp = math.sin(q[2]), math.cos(q[2])
        st, ct = math.sin(q[3]), math.cos(q[3])
        return np.array(  # eq. 7
            [
                [m0, 0.0, -m1l * sp, A * st],
                [0.0, m0, m1l * cp, -A * ct],
                [-m1l * sp, m1l * cp, I_phi, 0.0],
                [A * st, -A * ct, 0.0, I_theta],
            ]
        )

    def C(self, q: ArrayLike, q_dot: ArrayLike) -> _Vec:
        """Coriolis/centripetal matrix C(q, q̇) (eq. 7; appendix eqs. 55-58).

        The Christoffel-symbol choice, for which Ṁ − 2C is skew-symmetric (Property 2).

        Parameters
        ----------
        q : array_like, shape (4,)
            Configuration [x1, y1, φ, θ]  [m, m, rad, rad].
        q_dot : array_like, shape (4,)
            Configuration rate [ẋ1, ẏ1, φ̇, θ̇]  [m/s, m/s, rad/s, rad/s].

        Returns
        -------
        ndarray, shape (4, 4)
            C(q, q̇), so that C(q, q̇) q̇ is the Coriolis/centripetal force [N, N, N m, N m].

        References
        ----------
        .. [1] Liu et al. (2020), eq. 7; the velocity terms of appendix eqs. 55-56.
        """
        q = _vector(q, 4, "q")
        q_dot = _vector(q_dot, 4, "q_dot")
        _, A, _, _, m1l = self._k[:5]
        phi_dot, theta_dot = q_dot[2], q_dot[3]
        sp, cp = math.sin(q[2]), math.cos(q[2])
        st, ct = math.sin(q[3]), math.cos(q[3])
        out = np.zeros((4, 4))
        out[0, 2] = -m1l * phi_dot * cp  # eq. 55
        out[0, 3] = A * theta_dot * ct  # eq. 55
        out[1, 2] = -m1l * phi_dot * sp  # eq. 56
        out[1, 3] = A * theta_dot * st  # eq. 56
        return out  # rows φ, θ: no velocity terms (eqs. 57-58)

    def _N_full(self, q: _Vec) -> _Vec:
        """N(q), shape (4, 3), inputs [τr, τl, τm] (eq. 7; appendix eqs. 55-58)."""
        b, r = self._k[5], self._k[6]
        sp, cp = math.sin(q[2]), math.cos(q[2])
        return np.array(  # eq. 7
            [
                [cp / r, cp / r, 0.0],
                [sp / r, sp / r, 0.0],
                [b / r, -b / r, -1.0],
                [0.0, 0.0, 1.0],
            ]
        )

    # ------------------------------------------------------------------ geometry
    def trailer_point(self, q: ArrayLike) -> _Vec:
        """Position of the trailer axle midpoint K, [x2, y2] = [x1, y1] − d [cos θ, sin θ].

        Parameters
        ----------
        q : array_like, shape (..., 4)
            Configuration(s) [x1, y1, φ, θ]  [m, m, rad, rad].

        Returns
        -------
        ndarray, shape (..., 2)
            [x2, y2]  [m].

        References
        ----------
        .. [1] Liu et al. (2020), eq. 12 applied to the actual vehicle.
        """
        q = _stacked(q, 4, "q")
        d = self._k[7]
        theta = q[..., 3]
        return np.stack(  # eq. 12
            [q[..., 0] - d * np.cos(theta), q[..., 1] - d * np.sin(theta)], axis=-1
        )

    def hitch_angle(self, q: ArrayLike) -> _Vec | np.float64:
        """Hitch (articulation) angle φ − θ [rad], unwrapped as the state is.

        Parameters
        ----------
        q : array_like, shape (..., 4)
            Configuration(s) [x1, y1, φ, θ]  [m, m, rad, rad].

        Returns
        -------
        ndarray, shape (...), or numpy.float64 for a single configuration
            φ − θ [rad].
        """
        q = _stacked(q, 4, "q")
        return q[..., 2] - q[..., 3]


def rk4_step(
    vehicle: VehicleModel,
    q: ArrayLike,
    u: ArrayLike,
    tau: ArrayLike,
    tau_d: ArrayLike,
    h: float = DEFAULT_PLANT_STEP,
) -> tuple[_Vec, _Vec]:
    """One classical Runge-Kutta (RK4) step of the plant, τ and τd held over the step.

    Uses the vehicle's scalar kernel :meth:`~ActiveVehicle.rhs` (same dynamics as
    :meth:`~ActiveVehicle.derivatives`, eqs. 3 and 9).

    Parameters
    ----------
    vehicle : VehicleModel
        The plant (any model: its scalar kernel :meth:`VehicleModel.rhs` is integrated).
    q : array_like, shape (vehicle.n_q,)
        Configuration at the start of the step [m, m, rad, rad].
    u : array_like, shape (vehicle.n_u,)
        Inputs at the start of the step [m/s, rad/s, ...].
    tau : array_like, shape (vehicle.n_tau,)
        Torques, constant over the step (zero-order hold) [N m].
    tau_d : array_like, shape (vehicle.n_u,)
        Disturbance in the vehicle's reduced coordinates, constant over the step (for the passive
        vehicle, already projected) [N, N m, ...].
    h : float, optional
        Step [s], > 0; :data:`DEFAULT_PLANT_STEP` (1 ms) by default.

    Returns
    -------
    q_next : ndarray, shape (vehicle.n_q,)
    u_next : ndarray, shape (vehicle.n_u,)

    Raises
    ------
    ValueError
        For a wrong shape (naming the argument) or a step that is not a finite number > 0.

    Examples
    --------
    >>> from trailersim.model import ActiveVehicle
    >>> veh = ActiveVehicle()
    >>> zero = [0.0, 0.0, 0.0]
    >>> q, u = rk4_step(veh, [0.0, 0.0, 0.0, 0.0], [0.1, 0.0, 0.0], zero, zero)
    >>> q.round(12).tolist(), u.tolist()  # 1 ms at 0.1 m/s along x
    ([0.0001, 0.0, 0.0, 0.0], [0.1, 0.0, 0.0])
    """
    if not isinstance(vehicle, VehicleModel):
        # ValueError, not TypeError: the project's contract is that all bad input raises
        # ValueError (docs/architecture.md).
        raise ValueError(  # noqa: TRY004
            f"vehicle must be a trailersim VehicleModel (e.g. ActiveVehicle), got "
            f"{type(vehicle).__name__}"
        )
    if isinstance(h, bool) or not isinstance(h, numbers.Real) or not (math.isfinite(h) and h > 0):
        raise ValueError(f"h = {h!r} s is invalid: the step must be a finite number > 0")
    n_u = vehicle.n_u
    q0 = _vector(q, vehicle.n_q, "q").tolist()
    u0 = _vector(u, n_u, "u").tolist()
    tau = _vector(tau, vehicle.n_tau, "tau").tolist()
    tau_d = _vector(tau_d, n_u, "tau_d").tolist()
    f = vehicle.rhs
    hh = 0.5 * h
    k1q, k1u = f(q0, u0, tau, tau_d)
    k2q, k2u = f(
        [x + hh * k for x, k in zip(q0, k1q)], [x + hh * k for x, k in zip(u0, k1u)], tau, tau_d
    )
    k3q, k3u = f(
        [x + hh * k for x, k in zip(q0, k2q)], [x + hh * k for x, k in zip(u0, k2u)], tau, tau_d
    )
    k4q, k4u = f(
        [x + h * k for x, k in zip(q0, k3q)], [x + h * k for x, k in zip(u0, k3u)], tau, tau_d
    )
    h6 = h / 6.0
    q_next = [x + h6 * (a + 2.0 * b + 2.0 * c + e) for x, a, b, c, e in zip(q0, k1q, k2q, k3q, k4q)]
    u_next = [x + h6 * (a + 2.0 * b + 2.0 * c + e) for x, a, b, c, e in zip(u0, k1u, k2u, k3u, k4u)]
    return np.array(q_next), np.array(u_next)
