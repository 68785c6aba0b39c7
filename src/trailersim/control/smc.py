"""The sliding-mode torque law (Liu et al. 2020, Section 5, eqs. 30–45, Theorem 1).

The dynamic level tracks the desired velocities ``uc`` of the posture controller (eq. 29). With
``ε = uc − u`` and the PI sliding surfaces ``s_i = ε_i + φ_i ∫₀ᵗ ε_i`` (eqs. 35–37), the
exponential reaching law ``ṡ_i = −σ_i tanh(s_i) − k_i s_i`` (eqs. 38–40) asks for the acceleration

    u̇_des = u̇c + Φ ε + Σ tanh(s) + K s,

which the reduced model ``M̄ u̇ + C̄ u + τd = N̄ τ`` (eq. 9) turns into the torque (eq. 33)

    τ = N̄⁻¹ [ M̄ u̇_des + C̄ u + τ̂d ].

The paper puts the true disturbance into the law (``τ̂d = τd``), which cancels it exactly
(docs/model.md §11.1); here the disturbance is unknown by default (``τ̂d = 0``) and the robust
term carries it. ``known_disturbance=True`` restores the paper's law. With ``V = ½ sᵀ s``,
``V̇ = −Σ σ_i s_i tanh(s_i) − Σ k_i s_i² ≤ 0`` when the model is exact (Theorem 1).

The law keeps one piece of state, the integral ``∫ ε`` of the PI surfaces, advanced by the
forward-Euler rule at the rate it is applied (the plant step of the simulation).

References
----------
Liu, Yue, Guo, Zhang, European Journal of Control (2020), eqs. 30–45.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from trailersim._renamed import old_name
from trailersim._validate import MAX_ENTRIES, checked_replace, per_entry
from trailersim._validate import real_array as _real_array
from trailersim.errors import SettingsError

__all__ = ["SMCSettings", "SlidingModeLaw", "UCDOT_MODES"]

UCDOT_MODES = ("exact", "reference", "none")


def __getattr__(name: str):
    return old_name(__name__, globals(), name)  # SMCController: SlidingModeLaw, deprecated


def _gains(name: str, value) -> tuple[float, ...]:
    arr = _real_array(value)
    arr = np.full(3, np.nan) if arr is None else np.atleast_1d(arr)
    if arr.ndim != 1 or not (arr.size == 1 or 3 <= arr.size <= MAX_ENTRIES) or not np.all(
            np.isfinite(arr)) or np.any(arr < 0):
        raise SettingsError(
            f"SMCSettings.{name} = {value!r} is invalid: give one or three finite numbers >= 0 "
            f"(one per channel v, w1, w2; a train: one per input, up to {MAX_ENTRIES})"
        )
    if arr.size == 1:
        arr = np.repeat(arr, 3)
    return tuple(float(x) for x in arr)  # type: ignore[return-value]


@dataclass(frozen=True)
class SMCSettings:
    """Gains and options of the sliding-mode controller; defaults are the paper's (Section 6).

    Attributes
    ----------
    surface_gain : float or tuple of 3 floats
        φ_i of the PI sliding surfaces ``s_i = ε_i + φ_i ∫ ε_i`` [1/s] (paper: 15).
    switching_gain : float or tuple of 3 floats
        σ_i of the reaching law's ``tanh`` term [(m/s or rad/s)/s] (paper: 10).
    reaching_gain : float or tuple of 3 floats
        k_i of the reaching law's proportional term [1/s] (paper: 1).
    known_disturbance : bool
        Put the true disturbance into the torque law (``τ̂d = τd``, the paper's eq. 33). Default
        False: the controller does not know it (``τ̂d = 0``), see docs/model.md §11.1.
    ucdot : {"exact", "reference", "none"}
        How ``u̇c`` is formed (docs/model.md §10.2). ``uc`` comes from the MPC at 10 Hz, so it
        jumps at the samples; between samples ``ū`` is held and ``uc`` still varies through the
        reference and ``cos(ephi)``. "exact" (default) differentiates eq. 29 with ū held:
        ``v̇c = [v̇r cos eφ + (ū1 + vr) sin eφ ėφ] / cos² eφ`` with ``ėφ = w1 − w1r``,
        ``ẇ1c = ẇ1r``, ``ẇ2c = ẇ2r``; "reference" uses ``[v̇r, ẇ1r, ẇ2r]``; "none" uses 0. The
        jumps at the samples are left to the PI surface in all three.
    """

    surface_gain: float | tuple[float, ...] = 15.0
    switching_gain: float | tuple[float, ...] = 10.0
    reaching_gain: float | tuple[float, ...] = 1.0
    known_disturbance: bool = False
    ucdot: str = "exact"

    def __post_init__(self) -> None:
        for name in ("surface_gain", "switching_gain", "reaching_gain"):
            object.__setattr__(self, name, _gains(name, getattr(self, name)))
        if not isinstance(self.known_disturbance, bool):
            raise SettingsError(
                f"SMCSettings.known_disturbance = {self.known_disturbance!r} is invalid: "
                "must be true or false"
            )
        if not isinstance(self.ucdot, str) or self.ucdot not in UCDOT_MODES:
            raise SettingsError(
                f"SMCSettings.ucdot = {self.ucdot!r} is invalid: choose one of {UCDOT_MODES}"
            )

    @classmethod
    def paper(cls) -> SMCSettings:
        """The paper's gains: φ_i = 15, σ_i = 10, k_i = 1, disturbance unknown (see docs/model.md
        §11.1)."""
        return cls()

    def replace(self, **changes) -> SMCSettings:
        """A modified copy (validated); unknown fields are refused."""
        return checked_replace(self, changes)


class SlidingModeLaw:
    """The sliding-mode torque law of eq. 33, for the active or the passive vehicle.

    The law, not a controller of the protocol: the torque layer that applies it at every plant
    step is :class:`~trailersim.control.cascade.SlidingModeTorque`.

    Parameters
    ----------
    model : ActiveVehicle or PassiveVehicle
        The controller's model of the vehicle: its ``reduced_matrices`` give M̄, C̄, N̄. It may
        differ from the simulated plant (model mismatch).
    settings : SMCSettings
        Gains and options. The passive vehicle uses the first two channels (v, w1).
    """

    def __init__(self, model, settings: SMCSettings | None = None) -> None:
        self.model = model
        self.settings = settings if settings is not None else SMCSettings()
        m = int(model.n_u)
        self.m = m
        s = self.settings
        self._phi = per_entry(s.surface_gain, m)  # a train: one per input (§13.6)
        self._sigma = per_entry(s.switching_gain, m)
        self._k = per_entry(s.reaching_gain, m)
        # N̄ is constant for both vehicles (eq. 8): invert it once
        q0 = np.zeros(model.n_q)
        _, _, Nbar = model.reduced_matrices(q0, np.zeros(m))
        self._Nbar_inv = np.linalg.inv(Nbar)
        self.reset()

    @property
    def gains(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(φ, σ, k) per input, sized to the model."""
        return self._phi, self._sigma, self._k

    def reset(self) -> None:
        """Zero the integral of the PI surfaces (start of a new run)."""
        self.integral = np.zeros(self.m)

    def compute(
        self,
        q: np.ndarray,
        u: np.ndarray,
        uc: np.ndarray,
        uc_dot: np.ndarray,
        tau_d_hat: np.ndarray | None,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Torque of eq. 33 at the current integral, without advancing it.

        Parameters
        ----------
        q : ndarray, shape (n_q,)
            Configuration (as measured) [m, m, rad, rad].
        u : ndarray, shape (m,)
            Velocities (as measured).
        uc, uc_dot : ndarray, shape (m,)
            Desired velocities (eq. 29) and their time derivative.
        tau_d_hat : ndarray, shape (m,) or None
            The controller's estimate of the disturbance (None: zero). Only used when the
            settings say ``known_disturbance``; the simulator passes the true one then.

        Returns
        -------
        tau : ndarray, shape (m,)
            Torques [N m].
        s : ndarray, shape (m,)
            The sliding surfaces at this instant.
        eps : ndarray, shape (m,)
            The velocity error ``uc − u``, to pass to :meth:`integrate`.
        """
        eps = uc - u
        s = eps + self._phi * self.integral
        udot_des = uc_dot + self._phi * eps + self._sigma * np.tanh(s) + self._k * s  # eq. 33
        Mbar, Cbar, _ = self.model.reduced_matrices(q, u)
        rhs = Mbar @ udot_des + Cbar @ u
        if tau_d_hat is not None and self.settings.known_disturbance:
            rhs = rhs + tau_d_hat
        return self._Nbar_inv @ rhs, s, eps

    def integrate(self, eps: np.ndarray, dt: float) -> None:
        """Advance the integral of the PI surfaces: ``∫ε += ε dt`` (forward Euler)."""
        self.integral = self.integral + eps * dt

    def torque(
        self,
        q: np.ndarray,
        u: np.ndarray,
        uc: np.ndarray,
        uc_dot: np.ndarray,
        tau_d_hat: np.ndarray | None,
        dt: float,
    ) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`compute` the torque, then :meth:`integrate` over ``dt``; returns (tau, s)."""
        tau, s, eps = self.compute(q, u, uc, uc_dot, tau_d_hat)
        self.integrate(eps, dt)
        return tau, s

    @staticmethod
    def uc_derivative(
        mode: str,
        ubar0: float,
        vr: float,
        ref_udot: np.ndarray,
        ephi: float,
        ephi_dot: float,
        cos_min: float = 0.1,
    ) -> np.ndarray:
        """``u̇c`` by the rule chosen in :attr:`SMCSettings.ucdot` (docs/model.md §10.2).

        ``ref_udot`` is ``[v̇r, ẇ1r(, ẇ2r)]``.
        """
        if mode == "none":
            return np.zeros_like(ref_udot)
        out = np.array(ref_udot, dtype=float)
        if mode == "exact":
            c = math.cos(ephi)
            if abs(c) < cos_min:  # eq. 29's guard (docs/model.md §10.7); derivative of the clamp
                out[0] = ref_udot[0] / math.copysign(cos_min, c)
            else:
                out[0] = (ref_udot[0] * c + (ubar0 + vr) * math.sin(ephi) * ephi_dot) / (c * c)
        return out
