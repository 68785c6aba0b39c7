"""Kinematics and dynamics of the tractor-trailer vehicle, active and passive; the plant integrator.

Two plants share one configuration q = [x1, y1, φ, θ] (m, m, rad, rad) and one set of bodies
(:class:`~trailersim.params.VehicleParams`):

* :class:`ActiveVehicle`: tractor wheels nonholonomic, trailer on mecanum wheels (no constraint),
  hitch motor. Inputs u = [v, w1, w2] (m/s, rad/s, rad/s), torques τ = [τr, τl, τm] (N m).
* :class:`PassiveVehicle`: the same bodies, ordinary (nonholonomic) trailer wheels, no hitch
  motor. Inputs u = [v, w1], torques τ = [τr, τl].

Each offers two paths to the same dynamics: readable matrices (``S``, ``G``, ``M``, ``C``, ``N``,
``reduced_matrices``, ``derivatives``) that are the reference, and a scalar kernel ``rhs`` on
plain floats for the plant's hot loop, which :func:`rk4_step` integrates. Both are pure: nothing
is mutated, nothing cached between calls.

Sign convention of the disturbance (eq. 9): M̄ u̇ + C̄ u + τd = N̄ τ, so a positive τd opposes
positive motion (a resistance). A disturbance is always specified as the active vehicle's
generalised force [τd1, τd2, τd3]; :meth:`PassiveVehicle.project_disturbance` maps it onto the
passive vehicle's two inputs.

References
----------
.. [1] Liu, Yue, Guo, Zhang, "Trajectory planning and robust tracking control for a class of active
   articulated tractor-trailer vehicle with on-axle structure", European Journal of Control (2020),
   doi:10.1016/j.ejcon.2019.12.003. Eqs. 1-4 (kinematics), 7-9 (dynamics), appendix eqs. 50-58
   (Lagrangian derivation).
.. [2] Khalaji, Moosavian, "Robust adaptive controller for a tractor-trailer mobile robot",
   IEEE/ASME Trans. Mechatronics 19 (2013) 943-953 (the passive on-axle trailer kinematics).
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
from trailersim.params import VehicleParams

__all__ = ["DEFAULT_PLANT_STEP", "ActiveVehicle", "PassiveVehicle", "rk4_step"]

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


@dataclasses.dataclass(frozen=True)
class _Vehicle:
    """What the active and the passive vehicle share: bodies, M(q), C(q, q̇), the trailer point."""

    params: VehicleParams = dataclasses.field(default_factory=VehicleParams.paper)
    # Constants of the scalar kernel, computed once from params (eq. 54):
    # (m0, A, Iφ, Iθ, m1 l, b, r, d).
    _k: tuple[float, ...] = dataclasses.field(init=False, repr=False, compare=False)

    n_q: ClassVar[int] = 4
    n_u: ClassVar[int]
    n_tau: ClassVar[int]
    kind: ClassVar[str]
    input_names: ClassVar[tuple[str, ...]]
    torque_names: ClassVar[tuple[str, ...]]

    def __post_init__(self) -> None:
        if not isinstance(self.params, VehicleParams):
            raise ParameterError(
                f"{type(self).__name__}.params = {self.params!r} is invalid: must be a "
                f"trailersim.params.VehicleParams"
            )
        p = self.params
        object.__setattr__(self, "_k", (p.m0, p.A, p.I_phi, p.I_theta, p.m1 * p.l, p.b, p.r, p.d))

    # ------------------------------------------------------------------ interface
    def S(self, q: ArrayLike) -> _Vec:
        raise NotImplementedError

    def reduced_matrices(self, q: ArrayLike, u: ArrayLike) -> tuple[_Vec, _Vec, _Vec]:
        raise NotImplementedError

    def project_disturbance(self, q: ArrayLike, tau_d: ArrayLike) -> _Vec:
        raise NotImplementedError

    def rhs(
        self,
        q: Sequence[float],
        u: Sequence[float],
        tau: Sequence[float],
        tau_d: Sequence[float],
    ) -> tuple[tuple[float, ...], tuple[float, ...]]:
        raise NotImplementedError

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

    # ------------------------------------------------------------------ shared, both plants
    def derivatives(
        self, q: ArrayLike, u: ArrayLike, tau: ArrayLike, tau_d: ArrayLike
    ) -> tuple[_Vec, _Vec]:
        """State derivatives from the reduced dynamics (the readable reference path).

        Solves M̄(q) u̇ + C̄(q, q̇) u + τd = N̄(q) τ for u̇ (eq. 9) and forms q̇ = S(q) u (eq. 3).

        Parameters
        ----------
        q : array_like, shape (4,)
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
        q = _vector(q, 4, "q")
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
        q : array_like, shape (4,)
            Configuration [m, m, rad, rad].
        u : array_like, shape (n_u,)
            Inputs [m/s, rad/s, ...].

        Returns
        -------
        float
            Conserved when τ = 0 and τd = 0 (Property 4).
        """
        q = _vector(q, 4, "q")
        u = _vector(u, self.n_u, "u")
        Mbar = self.reduced_matrices(q, u)[0]
        return 0.5 * float(u @ Mbar @ u)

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


@dataclasses.dataclass(frozen=True)
class ActiveVehicle(_Vehicle):
    """Active articulated tractor-trailer: nonholonomic tractor, mecanum trailer, hitch motor.

    Parameters
    ----------
    params : VehicleParams, optional
        Bodies and geometry; the paper's Table 3 by default.

    Attributes
    ----------
    n_q : int
        4, the configuration q = [x1, y1, φ, θ].
    n_u : int
        3, the inputs u = [v, w1, w2] [m/s, rad/s, rad/s].
    n_tau : int
        3, the torques τ = [τr, τl, τm] [N m].
    kind : str
        ``"active"``.
    input_names, torque_names : tuple of str
        Names of the entries of u and τ.

    References
    ----------
    .. [1] Liu et al. (2020), eqs. 1-9.
    """

    n_u: ClassVar[int] = 3
    n_tau: ClassVar[int] = 3
    kind: ClassVar[str] = "active"
    input_names: ClassVar[tuple[str, ...]] = ("v", "w1", "w2")
    torque_names: ClassVar[tuple[str, ...]] = ("tau_r", "tau_l", "tau_m")

    def S(self, q: ArrayLike) -> _Vec:
        """Kinematic map q̇ = S(q) u, shape (4, 3) (eqs. 3-4; Sᵀ Gᵀ = 0).

        Parameters
        ----------
        q : array_like, shape (4,)
            Configuration [m, m, rad, rad].
        """
        q = _vector(q, 4, "q")
        sp, cp = math.sin(q[2]), math.cos(q[2])
        return np.array([[cp, 0.0, 0.0], [sp, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])

    def G(self, q: ArrayLike) -> _Vec:
        """Constraint matrix, G(q) q̇ = 0, shape (1, 4): no lateral slip of the tractor (eq. 2).

        Parameters
        ----------
        q : array_like, shape (4,)
            Configuration [m, m, rad, rad].
        """
        q = _vector(q, 4, "q")
        return np.array([[math.sin(q[2]), -math.cos(q[2]), 0.0, 0.0]])  # eqs. 1-2

    def N(self, q: ArrayLike) -> _Vec:
        """Input matrix N(q), shape (4, 3), inputs [τr, τl, τm] (eq. 7; eqs. 55-58) [1/m, 1].

        Parameters
        ----------
        q : array_like, shape (4,)
            Configuration [m, m, rad, rad].
        """
        return self._N_full(_vector(q, 4, "q"))

    def reduced_matrices(self, q: ArrayLike, u: ArrayLike) -> tuple[_Vec, _Vec, _Vec]:
        """Reduced dynamics M̄ = Sᵀ M S, C̄ = Sᵀ (M Ṡ + C S), N̄ = Sᵀ N, closed form (eq. 8).

        Parameters
        ----------
        q : array_like, shape (4,)
            Configuration [x1, y1, φ, θ]  [m, m, rad, rad].
        u : array_like, shape (3,)
            Inputs [v, w1, w2]; C̄ is evaluated at q̇ = S(q) u, so φ̇ = w1, θ̇ = w2.

        Returns
        -------
        Mbar : ndarray, shape (3, 3)
            Symmetric positive definite (Property 3).
        Cbar : ndarray, shape (3, 3)
            M̄̇ − 2 C̄ is skew-symmetric (Property 4).
        Nbar : ndarray, shape (3, 3)
            Maps [τr, τl, τm] to the reduced forces.

        References
        ----------
        .. [1] Liu et al. (2020), eq. 8.
        """
        q = _vector(q, 4, "q")
        u = _vector(u, 3, "u")
        m0, A, I_phi, I_theta, m1l, b, r, _ = self._k
        psi = q[2] - q[3]  # hitch angle φ − θ
        s, c = math.sin(psi), math.cos(psi)
        w1, w2 = u[1], u[2]  # φ̇, θ̇ (eq. 3)
        Mbar = np.array(  # eq. 8
            [[m0, 0.0, -A * s], [0.0, I_phi, 0.0], [-A * s, 0.0, I_theta]]
        )
        Cbar = np.array(  # eq. 8
            [[0.0, -m1l * w1, A * w2 * c], [m1l * w1, 0.0, 0.0], [-A * w1 * c, 0.0, 0.0]]
        )
        Nbar = np.array(  # eq. 8
            [[1.0 / r, 1.0 / r, 0.0], [b / r, -b / r, -1.0], [0.0, 0.0, 1.0]]
        )
        return Mbar, Cbar, Nbar

    def project_disturbance(self, q: ArrayLike, tau_d: ArrayLike) -> _Vec:
        """The disturbance as this vehicle sees it: unchanged, so both plants take the same call.

        Parameters
        ----------
        q : array_like, shape (4,)
            Configuration (unused; for the common signature) [m, m, rad, rad].
        tau_d : array_like, shape (3,)
            [τd1, τd2, τd3]  [N, N m, N m] (eq. 9).

        Returns
        -------
        ndarray, shape (3,)
            A copy of ``tau_d``.
        """
        _vector(q, 4, "q")
        return _vector(tau_d, 3, "tau_d").copy()

    def rhs(
        self,
        q: Sequence[float],
        u: Sequence[float],
        tau: Sequence[float],
        tau_d: Sequence[float],
    ) -> tuple[tuple[float, float, float, float], tuple[float, float, float]]:
        """Scalar kernel of :meth:`derivatives` on plain floats, for the hot loop (no validation).

        M̄ couples only v and w2; its 2×2 block is inverted in closed form with
        β = m0 Iθ − A² sin²(φ − θ), which reproduces Table 2's coefficients a1…a13, b1…b5.

        Parameters
        ----------
        q : sequence of 4 floats
            [x1, y1, φ, θ]  [m, m, rad, rad].
        u : sequence of 3 floats
            [v, w1, w2]  [m/s, rad/s, rad/s].
        tau : sequence of 3 floats
            [τr, τl, τm]  [N m].
        tau_d : sequence of 3 floats
            [τd1, τd2, τd3]  [N, N m, N m].

        Returns
        -------
        q_dot : tuple of 4 floats
        u_dot : tuple of 3 floats
        """
        m0, A, I_phi, I_theta, m1l, b, r, _ = self._k
        phi, theta = q[2], q[3]
        v, w1, w2 = u
        tau_r, tau_l, tau_m = tau
        s = math.sin(phi - theta)
        c = math.cos(phi - theta)
        # right-hand side N̄ τ − C̄ u − τd (eq. 9)
        f0 = (tau_r + tau_l) / r + m1l * w1 * w1 - A * c * w2 * w2 - tau_d[0]
        f1 = b * (tau_r - tau_l) / r - tau_m - m1l * w1 * v - tau_d[1]
        f2 = tau_m + A * c * w1 * v - tau_d[2]
        # M̄⁻¹ (Table 2): the (v, w2) block inverted with β, w1 decoupled
        beta = m0 * I_theta - A * A * s * s
        v_dot = (I_theta * f0 + A * s * f2) / beta
        w1_dot = f1 / I_phi
        w2_dot = (A * s * f0 + m0 * f2) / beta
        q_dot = (v * math.cos(phi), v * math.sin(phi), w1, w2)  # eq. 3
        return q_dot, (v_dot, w1_dot, w2_dot)


@dataclasses.dataclass(frozen=True)
class PassiveVehicle(_Vehicle):
    """Passive (traditional) tractor-trailer: both axles nonholonomic, no hitch motor.

    The same bodies as :class:`ActiveVehicle` with ordinary trailer wheels, so the trailer yaw rate
    is no longer an input: θ̇ = (v / d) sin(φ − θ). The paper does not write this model out; it is
    the standard on-axle trailer (its ref. [6]) reduced like eq. 8, M̄_p = S_pᵀ M S_p,
    C̄_p = S_pᵀ (M Ṡ_p + C S_p), N̄_p = S_pᵀ N[:, :2].

    Parameters
    ----------
    params : VehicleParams, optional
        Bodies and geometry; the paper's Table 3 by default.

    Attributes
    ----------
    n_q : int
        4, the configuration q = [x1, y1, φ, θ].
    n_u : int
        2, the inputs u = [v, w1] [m/s, rad/s].
    n_tau : int
        2, the torques τ = [τr, τl] [N m].
    kind : str
        ``"passive"``.
    input_names, torque_names : tuple of str
        Names of the entries of u and τ.

    References
    ----------
    .. [1] Liu et al. (2020), eqs. 1-9 (the bodies and the reduction).
    .. [2] Khalaji, Moosavian (2013), the on-axle trailer constraint.
    """

    n_u: ClassVar[int] = 2
    n_tau: ClassVar[int] = 2
    kind: ClassVar[str] = "passive"
    input_names: ClassVar[tuple[str, ...]] = ("v", "w1")
    torque_names: ClassVar[tuple[str, ...]] = ("tau_r", "tau_l")

    def S(self, q: ArrayLike) -> _Vec:
        """Kinematic map q̇ = S_p(q) u, shape (4, 2), with θ̇ = v sin(φ − θ) / d.

        Parameters
        ----------
        q : array_like, shape (4,)
            Configuration [m, m, rad, rad].
        """
        q = _vector(q, 4, "q")
        d = self._k[7]
        sp, cp = math.sin(q[2]), math.cos(q[2])
        return np.array([[cp, 0.0], [sp, 0.0], [0.0, 1.0], [math.sin(q[2] - q[3]) / d, 0.0]])

    def G(self, q: ArrayLike) -> _Vec:
        """Constraint matrix, G(q) q̇ = 0, shape (2, 4).

        Row 0: no lateral slip of the tractor at P, ẋ1 sin φ − ẏ1 cos φ = 0 (eq. 1).
        Row 1: no lateral slip of the trailer at K, ẋ2 sin θ − ẏ2 cos θ = 0 with
        [x2, y2] = [x1, y1] − d [cos θ, sin θ], i.e. ẋ1 sin θ − ẏ1 cos θ + d θ̇ = 0.

        Parameters
        ----------
        q : array_like, shape (4,)
            Configuration [m, m, rad, rad].
        """
        q = _vector(q, 4, "q")
        d = self._k[7]
        sp, cp = math.sin(q[2]), math.cos(q[2])
        st, ct = math.sin(q[3]), math.cos(q[3])
        return np.array([[sp, -cp, 0.0, 0.0], [st, -ct, 0.0, d]])

    def N(self, q: ArrayLike) -> _Vec:
        """Input matrix, shape (4, 2): the first two columns of eq. 7's N(q), inputs [τr, τl].

        Parameters
        ----------
        q : array_like, shape (4,)
            Configuration [m, m, rad, rad].
        """
        return self._N_full(_vector(q, 4, "q"))[:, :2]

    def reduced_matrices(self, q: ArrayLike, u: ArrayLike) -> tuple[_Vec, _Vec, _Vec]:
        """Reduced dynamics M̄_p, C̄_p, N̄_p in closed form (eq. 8 applied with S_p).

        With s = sin(φ − θ), c = cos(φ − θ), θ̇ = v s / d:
        M̄_p = diag(m0 + (Iθ/d² − 2A/d) s², Iφ),
        C̄_p = [[(Iθ/d − 2A) s c (w1 − θ̇)/d, −m1 l w1], [m1 l w1, 0]],
        N̄_p = (1/r) [[1, 1], [b, −b]].

        Parameters
        ----------
        q : array_like, shape (4,)
            Configuration [x1, y1, φ, θ]  [m, m, rad, rad].
        u : array_like, shape (2,)
            Inputs [v, w1]  [m/s, rad/s].

        Returns
        -------
        Mbar : ndarray, shape (2, 2)
        Cbar : ndarray, shape (2, 2)
        Nbar : ndarray, shape (2, 2)

        References
        ----------
        .. [1] Liu et al. (2020), eq. 8 (the reduction), with the passive S_p.
        """
        q = _vector(q, 4, "q")
        u = _vector(u, 2, "u")
        m0, A, I_phi, I_theta, m1l, b, r, d = self._k
        psi = q[2] - q[3]
        s, c = math.sin(psi), math.cos(psi)
        v, w1 = u[0], u[1]
        theta_dot = v * s / d  # trailer constraint
        k = I_theta / d - 2.0 * A
        Mbar = np.array([[m0 + (I_theta / d**2 - 2.0 * A / d) * s * s, 0.0], [0.0, I_phi]])
        Cbar = np.array([[k * s * c * (w1 - theta_dot) / d, -m1l * w1], [m1l * w1, 0.0]])
        Nbar = np.array([[1.0 / r, 1.0 / r], [b / r, -b / r]])
        return Mbar, Cbar, Nbar

    def project_disturbance(self, q: ArrayLike, tau_d: ArrayLike) -> _Vec:
        """Map the active vehicle's generalised disturbance onto the passive inputs.

        With w2 = θ̇ = v sin(φ − θ)/d, the power τd1 v + τd2 w1 + τd3 w2 equals
        (τd1 + τd3 sin(φ − θ)/d) v + τd2 w1.

        Parameters
        ----------
        q : array_like, shape (4,)
            Configuration [x1, y1, φ, θ]  [m, m, rad, rad].
        tau_d : array_like, shape (3,)
            The active vehicle's [τd1, τd2, τd3]  [N, N m, N m] (eq. 9).

        Returns
        -------
        ndarray, shape (2,)
            [τd1 + τd3 sin(φ − θ)/d, τd2]  [N, N m].
        """
        q = _vector(q, 4, "q")
        tau_d = _vector(tau_d, 3, "tau_d")
        d = self._k[7]
        return np.array([tau_d[0] + tau_d[2] * math.sin(q[2] - q[3]) / d, tau_d[1]])

    def rhs(
        self,
        q: Sequence[float],
        u: Sequence[float],
        tau: Sequence[float],
        tau_d: Sequence[float],
    ) -> tuple[tuple[float, float, float, float], tuple[float, float]]:
        """Scalar kernel of :meth:`derivatives` on plain floats, for the hot loop (no validation).

        M̄_p is diagonal, so the solve is two divisions.

        Parameters
        ----------
        q : sequence of 4 floats
            [x1, y1, φ, θ]  [m, m, rad, rad].
        u : sequence of 2 floats
            [v, w1]  [m/s, rad/s].
        tau : sequence of 2 floats
            [τr, τl]  [N m].
        tau_d : sequence of 2 floats
            Projected disturbance [N, N m].

        Returns
        -------
        q_dot : tuple of 4 floats
        u_dot : tuple of 2 floats
        """
        m0, A, I_phi, I_theta, m1l, b, r, d = self._k
        phi, theta = q[2], q[3]
        v, w1 = u
        tau_r, tau_l = tau
        s = math.sin(phi - theta)
        c = math.cos(phi - theta)
        theta_dot = v * s / d  # trailer constraint
        # N̄_p τ − C̄_p u − τd (eq. 9 with S_p)
        f0 = (
            (tau_r + tau_l) / r
            - (I_theta / d - 2.0 * A) * s * c * (w1 - theta_dot) / d * v
            + m1l * w1 * w1
            - tau_d[0]
        )
        f1 = b * (tau_r - tau_l) / r - m1l * w1 * v - tau_d[1]
        v_dot = f0 / (m0 + (I_theta / (d * d) - 2.0 * A / d) * s * s)
        w1_dot = f1 / I_phi
        q_dot = (v * math.cos(phi), v * math.sin(phi), w1, theta_dot)
        return q_dot, (v_dot, w1_dot)


def rk4_step(
    vehicle: ActiveVehicle | PassiveVehicle,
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
    vehicle : ActiveVehicle or PassiveVehicle
        The plant.
    q : array_like, shape (4,)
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
    q_next : ndarray, shape (4,)
    u_next : ndarray, shape (vehicle.n_u,)

    Raises
    ------
    ValueError
        For a wrong shape (naming the argument) or a step that is not a finite number > 0.

    Examples
    --------
    >>> veh = ActiveVehicle()
    >>> zero = [0.0, 0.0, 0.0]
    >>> q, u = rk4_step(veh, [0.0, 0.0, 0.0, 0.0], [0.1, 0.0, 0.0], zero, zero)
    >>> q.round(12).tolist(), u.tolist()  # 1 ms at 0.1 m/s along x
    ([0.0001, 0.0, 0.0, 0.0], [0.1, 0.0, 0.0])
    """
    if not isinstance(vehicle, _Vehicle):
        # ValueError, not TypeError: the project's contract is that all bad input raises
        # ValueError (docs/architecture.md).
        raise ValueError(  # noqa: TRY004
            f"vehicle must be an ActiveVehicle or a PassiveVehicle, got {type(vehicle).__name__}"
        )
    if isinstance(h, bool) or not isinstance(h, numbers.Real) or not (math.isfinite(h) and h > 0):
        raise ValueError(f"h = {h!r} s is invalid: the step must be a finite number > 0")
    n_u = vehicle.n_u
    q0 = _vector(q, 4, "q").tolist()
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
