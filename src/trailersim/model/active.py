"""The active articulated tractor-trailer of the paper (Liu et al. 2020, eqs. 1-9).

Tractor wheels nonholonomic, trailer on mecanum wheels (no constraint), a steering motor at the
hitch: inputs u = [v, w1, w2] (m/s, rad/s, rad/s), torques τ = [τr, τl, τm] (N m). See
docs/model.md §2-3.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from typing import ClassVar

import numpy as np
from numpy.typing import ArrayLike

from trailersim.model.base import TractorTrailer, _stacked, _Vec, _vector

__all__ = ["ActiveVehicle"]


@dataclasses.dataclass(frozen=True)
class ActiveVehicle(TractorTrailer):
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
    name : str
        ``"active"``.
    input_names, torque_names : tuple of str
        Names of the entries of u and τ.

    References
    ----------
    .. [1] Liu et al. (2020), eqs. 1-9.
    """

    n_u: ClassVar[int] = 3
    n_tau: ClassVar[int] = 3
    name: ClassVar[str] = "active"
    input_names: ClassVar[tuple[str, ...]] = ("v", "w1", "w2")
    torque_names: ClassVar[tuple[str, ...]] = ("tau_r", "tau_l", "tau_m")

    steered_trailer: ClassVar[bool] = True

    def trailer_yaw_rate(self, q: ArrayLike, u: ArrayLike) -> _Vec:
        """θ̇ = w2, an input of the active vehicle (eq. 3), shape (...)."""
        return _stacked(u, 3, "u")[..., 2]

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

    def _compiled_constants(self):
        """The compiled form of these dynamics (:mod:`trailersim.model.compiled`)."""
        return 0, np.asarray(self._k, dtype=float)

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
