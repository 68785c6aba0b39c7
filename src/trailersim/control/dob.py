"""A disturbance observer in front of the paper's sliding-mode law (docs/model.md §14).

The paper's torque law (eq. 33) contains the true disturbance τd, which no real vehicle knows
(docs/model.md §11.1). Here it is estimated from what the controller does know — the measured
velocities and the torques it applied — by the momentum (Chen-type nonlinear) disturbance
observer on the reduced dynamics ``M̄(q) u̇ + C̄(q, u) u + τd = N̄ τ`` (eq. 9):

    τ̂̇d = L (τd − τ̂d),   realised without u̇ as
    τ̂d = L (M̄ u − p̂),   p̂̇ = N̄ τ − C̄ u + Ṁ̄ u − τ̂d,

a first-order lag of bandwidth ``L`` [1/s] between the true and the estimated disturbance.
In discrete time (step h, the torque held over the step) the implied disturbance of a step
``τ̃_k = N̄ τ_{k−1} − C̄ ū − M̄ (u_k − u_{k−1}) / h`` (M̄, C̄ at the step's midpoint
``(q_{k−1} + q_k)/2``, ``ū = (u_{k−1} + u_k)/2``, so τ̃ is the step's mean disturbance to O(h²))
is filtered by the exact discretisation of that lag,

    τ̂d,k = τ̂d,k−1 + (1 − e^{−L h}) (τ̃_k − τ̂d,k−1),

so that a constant τd is estimated as ``τd (1 − e^{−L t})`` (to the O(h²) difference between the
plant's RK4 step and the midpoint rule; tested). :class:`DOBTorque` is the torque layer that
puts ``τ̂d`` into eq. 33 in place of the unknown τd; with the scenario's actuator limits known it
clips its own command (rate, then magnitude), freezes the PI integral while saturated
(conditional-integration anti-windup) and feeds the observer the clipped torque, so saturation is
not mistaken for a disturbance.

References
----------
Chen, "A nonlinear disturbance observer for robotic manipulators", IEEE Trans. Ind. Electron.
47 (2000); De Luca & Mattone, ICRA 2003 (the generalised-momentum observer); Liu et al. 2020,
eqs. 30–45 (the sliding-mode law).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from trailersim._validate import as_real, checked_replace
from trailersim.control.compiled import DOB, TorqueLayer, runs_own
from trailersim.control.smc import SlidingModeLaw, SMCSettings
from trailersim.errors import SettingsError

__all__ = ["DOBSettings", "DisturbanceObserver", "DOBTorque", "MAX_BANDWIDTH"]

#: Largest observer bandwidth [1/s]: beyond it the lag is shorter than a few plant steps and the
#: estimate amplifies the velocity measurement's noise by ``L M̄`` without any gain in tracking.
MAX_BANDWIDTH = 1000.0


def _flag(name: str, value) -> bool:
    if not isinstance(value, bool):
        raise SettingsError(f"DOBSettings.{name} = {value!r} is invalid: must be true or false")
    return value


@dataclass(frozen=True)
class DOBSettings:
    """Settings of the disturbance-observer torque layer (and of the ``"dob"`` controller).

    Attributes
    ----------
    bandwidth : float
        The observer's bandwidth L [1/s], in (0, 1000]: the estimate follows the disturbance as a
        first-order lag of time constant 1/L. Default 20 (50 ms).
    know_limits : bool
        The controller is designed with the scenario's actuator limits (``faults.torque_limit``,
        ``faults.torque_rate_limit``, whatever ``faults.limits_known`` says about the paper's
        controller): the torque layer clips its command to them with anti-windup, and the posture
        MPC's moves are bounded by what they allow in a sample (docs/model.md §14.3).
    know_delay : bool
        The controller is designed with the scenario's measurement delay
        (``faults.measurement_delay``) and predicts the state over it (docs/model.md §14.2).
    move_margin : float
        Fraction of the acceleration the torque limits allow that the MPC may plan with, in
        (0, 1] (the rest is left to the sliding-mode layer and the disturbance; the channels share
        the actuators). Default 0.2.
    """

    bandwidth: float = 20.0
    know_limits: bool = True
    know_delay: bool = True
    move_margin: float = 0.2

    def __post_init__(self) -> None:
        L = as_real(self.bandwidth)
        if L is None or not (math.isfinite(L) and 0 < L <= MAX_BANDWIDTH):
            raise SettingsError(
                f"DOBSettings.bandwidth = {self.bandwidth!r} is invalid: must be a number of 1/s "
                f"in (0, {MAX_BANDWIDTH:g}] (e.g. 20)")
        object.__setattr__(self, "bandwidth", L)
        _flag("know_limits", self.know_limits)
        _flag("know_delay", self.know_delay)
        mm = as_real(self.move_margin)
        if mm is None or not (math.isfinite(mm) and 0 < mm <= 1):
            raise SettingsError(
                f"DOBSettings.move_margin = {self.move_margin!r} is invalid: must be a fraction "
                "in (0, 1] (e.g. 0.5)")
        object.__setattr__(self, "move_margin", mm)

    def replace(self, **changes) -> DOBSettings:
        """A modified copy (validated); unknown fields are refused."""
        return checked_replace(self, changes)


class DisturbanceObserver:
    """The discrete momentum disturbance observer of the reduced dynamics (module docstring).

    Parameters
    ----------
    model : VehicleModel
        The controller's model (its ``reduced_matrices`` give M̄, C̄, N̄).
    bandwidth : float
        L [1/s].
    h : float
        The step between two updates [s] (the plant step).

    Examples
    --------
    A constant disturbance on a model at rest, torque zero: the estimate is ``τd (1 − e^{−L t})``.

    >>> import numpy as np, trailersim as ts
    >>> model = ts.Scenario.paper().model
    >>> dob = DisturbanceObserver(model, bandwidth=20.0, h=1e-3)
    >>> q, u, tau_d = np.zeros(4), np.zeros(3), np.array([0.2, 0.05, 0.05])
    >>> dob.reset(q, u)  # the first measurement
    >>> for _ in range(100):
    ...     q, u_next = ts.model.rk4_step(model, q, u, np.zeros(3), tau_d, 1e-3)
    ...     est = dob.update(q, u_next, np.zeros(3)); u = u_next
    >>> bool(np.allclose(est, tau_d * (1 - np.exp(-20.0 * 0.1)), rtol=1e-3))
    True
    """

    def __init__(self, model, bandwidth: float, h: float) -> None:
        self.model = model
        self.h = float(h)
        self.alpha = 1.0 - math.exp(-float(bandwidth) * self.h)  # the lag's exact discretisation
        self.m = int(model.n_u)
        self.reset()

    def reset(self, q=None, u=None) -> None:
        """Zero the estimate; ``q``, ``u`` (optional): the first measurement."""
        self.estimate = np.zeros(self.m)
        self._prev = None if q is None else (np.array(q, float), np.array(u, float))

    def update(self, q, u, tau_applied) -> np.ndarray:
        """Advance by one step: ``q``, ``u`` measured now, ``tau_applied`` the torque held over
        the step that led here. Returns τ̂d (shape (n_u,), N and N m)."""
        q = np.asarray(q, dtype=float)
        u = np.asarray(u, dtype=float)
        if self._prev is not None:
            q0, u0 = self._prev
            um = 0.5 * (u0 + u)  # the step's midpoint: the implied disturbance to O(h²)
            Mbar, Cbar, Nbar = self.model.reduced_matrices(0.5 * (q0 + q), um)
            implied = Nbar @ np.asarray(tau_applied, float) - Cbar @ um - Mbar @ (u - u0) / self.h
            self.estimate = self.estimate + self.alpha * (implied - self.estimate)
        self._prev = (q, u)
        return self.estimate


class DOBTorque:
    """The torque layer: the paper's sliding-mode law (eq. 33) with τ̂d from the observer.

    A drop-in for :class:`~trailersim.control.cascade.SlidingModeTorque` in a
    :class:`~trailersim.control.cascade.Cascade`.

    Parameters
    ----------
    smc : SMCSettings, optional
        The gains of eq. 33 (the paper's by default); ``known_disturbance`` is ignored (the
        observer's estimate takes the disturbance's place).
    settings : DOBSettings, optional
        The observer's bandwidth and what the controller knows of the actuator.

    Notes
    -----
    Under a known measurement delay (observations from
    :class:`~trailersim.control.aware.Predicted`, which carry the delayed measurement), the
    observer runs on the delayed measurement with the torques applied then, so its estimate is
    the disturbance one delay ago, consistent with the data. :meth:`info` holds ``surface`` and
    ``tau_d_hat`` (every call) and ``saturated`` (bool, every call).
    """

    def __init__(self, smc: SMCSettings | None = None,
                 settings: DOBSettings | None = None) -> None:
        self.smc_settings = smc if smc is not None else SMCSettings()
        if not isinstance(self.smc_settings, SMCSettings):
            raise SettingsError(f"DOBTorque smc = {smc!r} is invalid: give SMCSettings")
        self.settings = settings if settings is not None else DOBSettings()
        if not isinstance(self.settings, DOBSettings):
            raise SettingsError(f"DOBTorque settings = {settings!r} is invalid: give DOBSettings")

    @property
    def ucdot_mode(self) -> str:
        return self.smc_settings.ucdot

    def reset(self, scenario) -> None:
        model = scenario.make_vehicle(scenario.controller_params())
        self.smc = SlidingModeLaw(model, self.smc_settings.replace(known_disturbance=True))
        self.h = scenario.plant_step
        self.observer = DisturbanceObserver(model, self.settings.bandwidth, self.h)
        m = self.m = model.n_u
        fl = scenario.faults
        know = self.settings.know_limits
        lim, rate = fl.torque_limits(model.n_tau)  # one per torque (a train's too)
        self.tau_lim = lim if know else np.full(m, np.inf)
        self.rate_lim = rate if know else np.full(m, np.inf)
        self.tau_prev = np.zeros(m)
        self._applied: list[np.ndarray] = []  # every torque this layer returned, for the observer
        self._surface: list[np.ndarray] = []
        self._est: list[np.ndarray] = []
        self._sat: list[bool] = []

    def _observe(self, obs) -> np.ndarray:
        """Update the observer with the newest measurement the observation holds."""
        delayed = getattr(obs, "measured", None)
        if delayed is None:
            q, u, lag = obs.q, obs.u, 0
        else:
            q, u, lag = delayed.q, delayed.u, delayed.delay_steps
        # the torque held over the step that led to this measurement (zero before the first)
        i = len(self._applied) - 1 - lag
        tau = self._applied[i] if i >= 0 else np.zeros(self.m)
        if i < -1:  # a measurement from before the run: the initial state, nothing to learn
            return self.observer.estimate
        return self.observer.update(q, u, tau)

    def track(self, obs, uc, ucdot) -> np.ndarray:
        """The torque of eq. 33 with ``τ̂d`` for ``uc``, ``u̇c``; advances the observer and (unless
        saturated) the PI integral by one plant step."""
        est = self._observe(obs)
        tau, s, eps = self.smc.compute(obs.q, obs.u, uc, ucdot, est)
        lo, hi = self.tau_prev - self.rate_lim * self.h, self.tau_prev + self.rate_lim * self.h
        clipped = np.clip(np.clip(tau, lo, hi), -self.tau_lim, self.tau_lim)
        saturated = bool(np.any(clipped != tau))
        if not saturated:  # conditional integration: the PI surface does not wind up
            self.smc.integrate(eps, self.h)
        self.tau_prev = clipped
        self._applied.append(clipped)
        self._surface.append(s)
        self._est.append(est.copy())
        self._sat.append(saturated)
        return clipped

    def compiled_layer(self) -> TorqueLayer | None:
        """This layer's compiled form (after ``reset``), while it runs this class's own law and
        observer."""
        if not (runs_own(self, DOBTorque, "track", "_observe", "disturbance_estimate")
                and type(self.smc) is SlidingModeLaw
                and runs_own(self.observer, DisturbanceObserver, "update", "reset")):
            return None
        return TorqueLayer(DOB, self.smc.gains, self.smc_settings.ucdot, alpha=self.observer.alpha,
                           own_limit=np.asarray(self.tau_lim, float),
                           own_rate=np.asarray(self.rate_lim, float))

    @staticmethod
    def compiled_records(records: dict) -> dict:
        """What :meth:`info` holds, from the compiled engine's records."""
        return {"surface": records["surface"], "tau_d_hat": records["tau_d_hat"],
                "saturated": records["saturated"]}

    def disturbance_estimate(self) -> np.ndarray:
        """The current τ̂d (reduced coordinates; N, N m)."""
        return self.observer.estimate

    def info(self) -> dict:
        empty = np.empty((0, getattr(self, "m", 0)))
        return {"surface": np.array(self._surface) if self._surface else empty,
                "tau_d_hat": np.array(self._est) if self._est else empty,
                "saturated": np.array(self._sat, dtype=bool)}
