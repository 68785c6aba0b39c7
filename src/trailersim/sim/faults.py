"""Faults the simulation can inject: model mismatch, sensor noise and delay, actuator limits, QP
failures.

All are fields of :class:`Faults`, the ``faults`` field of a :class:`~trailersim.Scenario`; the
default ``Faults()`` injects nothing, so the paper's experiment stays the paper's. Disturbances
beyond eq. 47 are the scenario's ``disturbance`` (any :mod:`trailersim.sim.disturbance`), always
unknown to the controller unless ``SMCSettings.known_disturbance``.

- **Plant–model mismatch**: the controller's model (its M̄, C̄, N̄ in eq. 33) has every mass and
  inertia of the plant multiplied by ``model_mass_scale`` (per-field differences: set the
  scenario's ``model_params``).
- **Sensor noise**: the controllers see ``q + n_q`` and ``u + n_u``, Gaussian, independent, with the
  given standard deviations, drawn every plant step from the scenario's seed.
- **Measurement delay**: the controllers see the state of ``measurement_delay`` seconds ago
  (rounded to whole plant steps; the initial state before t = 0), at most :data:`MAX_DELAY_S`.
- **Actuator limits**: the applied torque is clipped to ``±torque_limit`` [N m] per actuator and its
  rate to ``±torque_rate_limit`` [N m/s]. With ``limits_known`` the SMC is told: it stops
  integrating its PI surface while an actuator saturates (conditional-integration anti-windup);
  otherwise it does not know.
- **QP failures**: the QP of the listed MPC steps (``qp_failures``, step indices) and a random
  fraction ``qp_failure_rate`` of the others is treated as failed, exercising the documented
  fallback (the shifted previous plan, then holding ū), which is counted and reported.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from trailersim._validate import MAX_ENTRIES, as_real, checked_replace, per_entry
from trailersim._validate import real_array as _real_array
from trailersim.errors import SettingsError

__all__ = ["Faults", "MAX_DELAY_S", "MAX_LISTED_QP_FAILURES"]

#: Longest measurement delay [s]: the delayed state is read from the run's own record (no
#: buffer), so the bound only keeps the value meaningful (ten times the longest tested delay).
MAX_DELAY_S = 10.0
#: Most MPC steps ``qp_failures`` may list (each is a set member); beyond, use the rate.
MAX_LISTED_QP_FAILURES = 100_000


def _step_index(k) -> bool:
    """An MPC step index: an integer >= 0 (or an integral float), not a bool."""
    if isinstance(k, (bool, np.bool_)) or not isinstance(k, numbers.Real):
        return False
    if isinstance(k, numbers.Integral):
        return k >= 0
    return float(k).is_integer() and k >= 0


def _vec(name: str, value, n: int, allow_none: bool = False):
    if value is None:
        if allow_none:
            return None
        raise SettingsError(f"Faults.{name} = None is invalid: give {n} numbers")
    arr = _real_array(value)
    if arr is not None:
        arr = np.atleast_1d(arr)
    if arr is None or arr.ndim != 1 or not (arr.size == 1 or n <= arr.size <= MAX_ENTRIES) or (
            not np.all(np.isfinite(arr))):
        raise SettingsError(
            f"Faults.{name} = {value!r} is invalid: give one or {n} finite numbers (a train: "
            f"one per entry, up to {MAX_ENTRIES}; docs/model.md §13.6)"
        )
    if np.any(arr < 0) or (allow_none and np.any(arr <= 0)):
        raise SettingsError(
            f"Faults.{name} = {value!r} is invalid: values must be "
            + ("> 0 (or leave it unset for no limit)" if allow_none else ">= 0")
        )
    if arr.size == 1:
        arr = np.repeat(arr, n)
    return tuple(float(x) for x in arr)


@dataclass(frozen=True)
class Faults:
    """Faults injected into one run (defaults: none).

    Attributes
    ----------
    model_mass_scale : float
        The controller's masses and inertias are the plant's times this (> 0; 1 = exact model).
    q_noise_std : tuple of 4 floats
        Standard deviation of the measurement noise on ``[x1, y1, phi, theta]`` [m, m, rad, rad].
        A train reads one per coordinate; 4 numbers are sized to it by repeating the trailer's
        (:func:`~trailersim._validate.per_entry`, docs/model.md §13.6), as every per-entry
        setting below.
    u_noise_std : tuple of 3 floats
        Standard deviation of the noise on ``[v, w1, w2]`` [m/s, rad/s, rad/s] (passive: first 2).
    measurement_delay : float
        Delay of every measurement [s] (>= 0).
    torque_limit : tuple of 3 floats or None
        Saturation of ``[tau_r, tau_l, tau_m]`` [N m] (None: no limit; passive: first 2).
    torque_rate_limit : tuple of 3 floats or None
        Rate limit of the applied torques [N m/s] (None: no limit).
    limits_known : bool
        The SMC knows the limits (anti-windup on its PI surface).
    qp_failures : tuple of int
        MPC step indices whose QP is treated as failed.
    qp_failure_rate : float
        Probability that any other MPC step's QP is treated as failed (seeded), in [0, 1).
    """

    model_mass_scale: float = 1.0
    q_noise_std: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0)
    u_noise_std: tuple[float, ...] = (0.0, 0.0, 0.0)
    measurement_delay: float = 0.0
    torque_limit: tuple[float, ...] | None = None
    torque_rate_limit: tuple[float, ...] | None = None
    limits_known: bool = False
    qp_failures: tuple[int, ...] = ()
    qp_failure_rate: float = 0.0

    def __post_init__(self) -> None:
        s = as_real(self.model_mass_scale)
        if s is None or not (math.isfinite(s) and s > 0):
            raise SettingsError(
                f"Faults.model_mass_scale = {self.model_mass_scale!r} is invalid: must be a "
                "finite number > 0 (1 = the controller's model is exact)"
            )
        object.__setattr__(self, "model_mass_scale", s)
        object.__setattr__(self, "q_noise_std", _vec("q_noise_std", self.q_noise_std, 4))
        object.__setattr__(self, "u_noise_std", _vec("u_noise_std", self.u_noise_std, 3))
        object.__setattr__(self, "torque_limit",
                           _vec("torque_limit", self.torque_limit, 3, allow_none=True))
        object.__setattr__(self, "torque_rate_limit",
                           _vec("torque_rate_limit", self.torque_rate_limit, 3, allow_none=True))
        dly = as_real(self.measurement_delay)
        if dly is None or not (math.isfinite(dly) and 0 <= dly <= MAX_DELAY_S):
            raise SettingsError(
                f"Faults.measurement_delay = {self.measurement_delay!r} is invalid: must be a "
                f"number of seconds in [0, {MAX_DELAY_S:g}]"
            )
        object.__setattr__(self, "measurement_delay", dly)
        if not isinstance(self.limits_known, bool):
            raise SettingsError(
                f"Faults.limits_known = {self.limits_known!r} is invalid: must be true or false"
            )
        try:
            items = (
                None
                if isinstance(self.qp_failures, (str, bytes, Mapping))
                else tuple(self.qp_failures)
            )
        except TypeError:  # not iterable
            items = None
        if items is not None and len(items) > MAX_LISTED_QP_FAILURES:
            raise SettingsError(
                f"Faults.qp_failures lists {len(items)} MPC steps, more than the limit of "
                f"{MAX_LISTED_QP_FAILURES}; use qp_failure_rate for failures in bulk"
            )
        if items is None or not all(_step_index(k) for k in items):
            raise SettingsError(
                f"Faults.qp_failures = {self.qp_failures!r} is invalid: give a list of MPC step "
                "indices (integers >= 0)"
            )
        object.__setattr__(self, "qp_failures", tuple(int(k) for k in items))
        r = as_real(self.qp_failure_rate)
        if r is None or not (0 <= r < 1):
            raise SettingsError(
                f"Faults.qp_failure_rate = {self.qp_failure_rate!r} is invalid: must be a "
                "probability in [0, 1)"
            )
        object.__setattr__(self, "qp_failure_rate", r)

    def replace(self, **changes) -> Faults:
        """A modified copy (validated); unknown fields are refused."""
        return checked_replace(self, changes)

    def torque_limits(self, n_tau: int) -> tuple[np.ndarray, np.ndarray]:
        """The actuators' magnitude and rate limits, one per torque (inf: none), sized to a
        vehicle with ``n_tau`` torques (:func:`~trailersim._validate.per_entry`)."""
        lim = (per_entry(self.torque_limit, n_tau) if self.torque_limit
               else np.full(n_tau, np.inf))
        rate = (per_entry(self.torque_rate_limit, n_tau) if self.torque_rate_limit
                else np.full(n_tau, np.inf))
        return lim, rate

    def model_params(self, params):
        """The controller's model parameters: masses and inertias scaled (a, b, d, l, r kept)."""
        if self.model_mass_scale == 1.0:
            return params
        k = self.model_mass_scale
        return params.replace(**{f: getattr(params, f) * k for f in
                                 ("m1", "m2", "m3", "m4", "Iw", "Itw", "J1", "J2")})
