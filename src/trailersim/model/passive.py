"""The passive (traditional) tractor-trailer: both axles nonholonomic, no hitch motor.

The same bodies as the active vehicle with ordinary trailer wheels: inputs u = [v, w1], torques
τ = [τr, τl], θ̇ = (v / d) sin(φ − θ). See docs/model.md §2-3.

References
----------
.. [1] Khalaji, Moosavian, "Robust adaptive controller for a tractor-trailer mobile robot",
   IEEE/ASME Trans. Mechatronics 19 (2013) 943-953 (the passive on-axle trailer kinematics).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from typing import ClassVar

import numpy as np
from numpy.typing import ArrayLike

from trailersim.model.base import TractorTrailer, _stacked, _Vec, _vector

__all__ = ["PassiveVehicle"]


@dataclasses.dataclass(frozen=True)
class PassiveVehicle(TractorTrailer):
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
    name : str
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
    name: ClassVar[str] = "passive"
    input_names: ClassVar[tuple[str, ...]] = ("v", "w1")
    torque_names: ClassVar[tuple[str, ...]] = ("tau_r", "tau_l")

    steered_trailer: ClassVar[bool] = False

    def trailer_yaw_rate(self, q: ArrayLike, u: ArrayLike) -> _Vec:
        """θ̇ = v sin(φ − θ) / d, the trailer's constraint, shape (...)."""
        q = _stacked(q, 4, "q")
        u = _stacked(u, 2, "u")
        return u[..., 0] * np.sin(q[..., 2] - q[..., 3]) / self.params.d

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

    def _compiled_constants(self):
        """The compiled form of these dynamics (:mod:`trailersim.model.compiled`)."""
        return 1, np.asarray(self._k, dtype=float)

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
