"""Delay and saturation awareness for the cascade (docs/model.md §14.2–14.3).

- :class:`Predicted`: wraps a torque-output controller (a :class:`~trailersim.control.cascade.
  Cascade`) for a known measurement delay Δ = D plant steps. The controller sees the state
  predicted to *now* from the delayed measurement, by a Smith predictor anchored at every step:

      x̂(k) = x_m(k − D) + Σ_{j=k−D}^{k−1} δ_j,   δ_j = Φ_h(x̂(j), τ_j, τ̂d) − x̂(j),

  where Φ_h is one RK4 step of the controller's model (eq. 9 and q̇ = S u), τ_j the torques the
  controller commanded and τ̂d the disturbance estimate of its torque layer (zero without one).
  The prediction error is the model's error over Δ only — it does not drift, since every step
  re-anchors on the newest measurement. The observation also carries the delayed measurement
  (:class:`Measurement`), which a disturbance observer uses with the torques applied then.
- :class:`LimitAwareMPC`: the paper's MPC posture controller with its move bounds Δū (eq. 26)
  tightened to what the torque limits and rate limits allow in a sample
  (:func:`implied_move_bounds`).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from trailersim.control.base import Observation, check_controller
from trailersim.control.cascade import MPCPosture
from trailersim.control.mpc import MPCSettings
from trailersim.errors import SettingsError
from trailersim.model import rk4_step

__all__ = ["Measurement", "PredictedObservation", "Predicted", "LimitAwareMPC",
           "implied_accelerations", "implied_move_bounds"]


@dataclass(frozen=True)
class Measurement:
    """The measurement behind a prediction: ``q``, ``u`` as measured, ``delay_steps`` old."""

    q: np.ndarray
    u: np.ndarray
    delay_steps: int


@dataclass(frozen=True)
class PredictedObservation(Observation):
    """An :class:`~trailersim.control.base.Observation` whose ``q``, ``u`` are predicted to the
    current time; ``measured`` is what they were predicted from."""

    measured: Measurement | None = None


class Predicted:
    """A torque-output controller run on the state predicted over a known measurement delay.

    Parameters
    ----------
    controller : torque-output controller
        Run at the plant rate (a :class:`~trailersim.control.cascade.Cascade`).
    delay : float or None
        The delay to compensate [s]; None: the scenario's ``faults.measurement_delay``.

    Notes
    -----
    Cost: one RK4 step of the model per plant step. With no delay the wrapper passes the
    observation through unchanged.
    """

    output = "torque"

    def __init__(self, controller, delay: float | None = None) -> None:
        if getattr(controller, "output", None) != "torque":
            raise SettingsError(
                f"Predicted controller {type(controller).__name__} is invalid: its output must be "
                "'torque' (wrap a Cascade)")
        if delay is not None and not (isinstance(delay, (int, float)) and math.isfinite(delay)
                                      and delay >= 0 and not isinstance(delay, bool)):
            raise SettingsError(f"Predicted delay = {delay!r} is invalid: give seconds >= 0 "
                                "or None (the scenario's measurement_delay)")
        self.controller = controller
        self.delay = delay
        self.rate = 1e-3

    def reset(self, scenario) -> None:
        self.controller.reset(scenario)
        h = scenario.plant_step
        if check_controller(self.controller, h) != 1:
            raise SettingsError(
                f"Predicted controller {type(self.controller).__name__}.rate is invalid: it must "
                f"run at the plant step {h:g} s (the predictor advances one step per call)")
        self.rate = h
        self.h = h
        delay = scenario.faults.measurement_delay if self.delay is None else self.delay
        self.D = int(round(delay / h))
        self.model = scenario.make_vehicle(scenario.controller_params())
        self._steps: deque = deque()
        self._sum = None
        torque = getattr(self.controller, "torque", None)
        self._estimate = getattr(torque, "disturbance_estimate", None)

    def step(self, obs: Observation) -> np.ndarray:
        if self.D == 0:
            return self.controller.step(obs)
        nq = obs.q.shape[0]
        x_m = np.concatenate([obs.q, obs.u])
        if self._sum is None:
            self._sum = np.zeros_like(x_m)
        x_p = x_m + self._sum
        pobs = PredictedObservation(
            t=obs.t, k=obs.k, q=x_p[:nq], u=x_p[nq:], ref=obs.ref, reference=obs.reference,
            model=obs.model, disturbance=obs.disturbance, dt=obs.dt,
            measured=Measurement(obs.q, obs.u, self.D))
        tau = np.asarray(self.controller.step(pobs), dtype=float)
        tau_d = self._estimate() if self._estimate is not None else np.zeros(obs.u.shape[0])
        with np.errstate(all="ignore"):
            qn, un = rk4_step(self.model, x_p[:nq], x_p[nq:], tau, tau_d, self.h)
        delta = np.concatenate([qn, un]) - x_p
        self._steps.append(delta)
        self._sum = self._sum + delta
        if len(self._steps) > self.D:  # the measurement now covers that step
            self._sum = self._sum - self._steps.popleft()
        return tau

    def compiled_for(self, model):
        """The inner controller's compiled plan on the predicted state (after ``reset``), or
        None (the inner controller has none, or its predictor is not this class's own)."""
        if type(self).step is not Predicted.step:
            return None
        inner = getattr(self.controller, "compiled_for", None)
        plan = inner(model) if callable(inner) else None
        if plan is None or (self.D > 0 and plan.layer is None):
            return None
        return plan.with_predictor(self.D)

    def info(self) -> dict:
        inner = getattr(self.controller, "info", None)
        return dict(inner()) if callable(inner) else {}

    def __repr__(self) -> str:
        return f"Predicted({self.controller!r})"


#: Hitch angles φ − θ [rad] over which :func:`implied_accelerations` takes the worst case.
HITCH_GRID = tuple(np.linspace(-1.2, 1.2, 13))


def implied_accelerations(model, tau_limit, hitch_angles=HITCH_GRID):
    """The accelerations ``|u̇_i|`` [m/s², rad/s²] each input can reach from rest with the torques
    within ``±tau_limit`` [N m], the worst over the listed hitch angles [rad].

    From eq. 9 at u = 0, τd = 0: ``u̇ = M̄⁻¹ N̄ τ``, so channel i reaches
    ``Σ_j |(M̄⁻¹ N̄)_ij| τmax_j`` with every actuator devoted to it (docs/model.md §14.3).
    """
    lim = np.asarray(tau_limit, dtype=float)
    m = model.n_u
    best = np.full(m, np.inf)
    for hitch in hitch_angles:
        q = np.zeros(model.n_q)
        q[2] = hitch  # φ − θ = hitch with θ = 0
        Mbar, _, Nbar = model.reduced_matrices(q, np.zeros(m))
        G = np.linalg.solve(Mbar, Nbar)
        best = np.minimum(best, np.abs(G) @ lim[: G.shape[1]])
    return best


def implied_move_bounds(settings: MPCSettings, model, tau_limit, margin: float,
                        rate_limit=None) -> MPCSettings:
    """``settings`` with the move bounds Δū of eq. 26 at most ``margin`` × what the torque limits
    allow in one sample T (ū1 = v cos eφ − vr moves with v, ū2, ū3 with w1, w2): the implied
    acceleration a × T for the magnitude limits ``tau_limit`` [N m] (None: none), and, for the
    rate limits ``rate_limit`` [N m/s], ½ ȧ T² with ȧ the jerk they imply (the same map, eq. 9:
    a torque ramp from zero over the sample)."""
    T = settings.T
    m = model.n_u
    cap = np.full(m, np.inf)
    if tau_limit is not None:
        cap = np.minimum(cap, implied_accelerations(model, tau_limit) * T)
    if rate_limit is not None:
        cap = np.minimum(cap, 0.5 * implied_accelerations(model, rate_limit) * T * T)
    cap = margin * cap
    hi = tuple(min(b, c) for b, c in zip(settings.dubar_max[:m], cap)) + settings.dubar_max[m:]
    lo = tuple(max(b, -c) for b, c in zip(settings.dubar_min[:m], cap)) + settings.dubar_min[m:]
    return settings.replace(dubar_min=lo, dubar_max=hi)


class LimitAwareMPC(MPCPosture):
    """:class:`~trailersim.control.cascade.MPCPosture` told the torque limits: at ``reset`` its
    move bounds become :func:`implied_move_bounds` of the scenario's ``faults.torque_limit`` and
    ``faults.torque_rate_limit`` (unchanged without limits).

    Parameters
    ----------
    settings : MPCSettings, optional
        The MPC's settings before the limits (the paper's by default).
    margin : float
        Fraction of the implied acceleration the plan may use, in (0, 1].
    """

    def __init__(self, settings: MPCSettings | None = None, margin: float = 0.5,
                 fail_at=()) -> None:
        super().__init__(settings, fail_at=fail_at)
        if not (isinstance(margin, (int, float)) and 0 < margin <= 1):
            raise SettingsError(f"LimitAwareMPC margin = {margin!r} is invalid: give a "
                                "fraction in (0, 1]")
        self.base_settings = self.settings
        self.margin = float(margin)

    def reset(self, scenario) -> None:
        fl = scenario.faults
        self.settings = self.base_settings
        if fl.torque_limit is not None or fl.torque_rate_limit is not None:
            model = scenario.make_vehicle(scenario.controller_params())
            lim, rate = fl.torque_limits(model.n_tau)  # one per torque (a train's too)
            self.settings = implied_move_bounds(
                self.base_settings, model, lim if fl.torque_limit is not None else None,
                self.margin, rate if fl.torque_rate_limit is not None else None)
        super().reset(scenario)
