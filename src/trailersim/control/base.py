"""The controller protocol: what :func:`trailersim.simulate` runs, and what it hands a controller.

A controller is any object with

- ``rate`` [s]: the time between two calls of :meth:`~Controller.step` (read after ``reset``; an
  integer multiple of the scenario's plant step);
- ``output``: ``"velocity"`` (the command is the desired velocities ``uc``, shape (n_u,), tracked
  by the scenario's torque layer — the paper's sliding-mode controller by default) or
  ``"torque"`` (the command is applied to the vehicle directly, shape (n_tau,));
- ``reset(scenario)``: called once before a run, with the :class:`~trailersim.sim.Scenario`;
- ``step(obs)``: returns the command as an array, given an :class:`Observation`;
- optionally ``info()``: a dict of the controller's own records (arrays), which the result keeps
  as ``result.info``.

The shape follows do-mpc's ``make_step`` and Gymnasium's ``step``: the simulator owns the plant and
composes; a controller never integrates the vehicle. The paper's two-level controller (Fig. 4) is
one implementation, :class:`~trailersim.control.cascade.Cascade`, and the default.

A controller that cannot go on raises :class:`ControllerFailure` (the run ends with its status and
message, keeping what ran); any other exception, or a non-finite command, ends the run with status
``"controller_failed"``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np

from trailersim.errors import SettingsError

__all__ = ["OUTPUTS", "Controller", "ControllerFailure", "Observation", "ReferenceSample",
           "check_controller", "check_methods", "calls_in_run"]

#: The kinds of command a controller may return.
OUTPUTS = ("velocity", "torque")


@dataclass(frozen=True)
class ReferenceSample:
    """The reference at one instant.

    Attributes
    ----------
    q : ndarray, shape (4,)
        Reference configuration ``[xr, yr, φr, θr]`` [m, m, rad, rad] (eqs. 10-16).
    u : ndarray, shape (n_u,)
        Reference velocities of the model's inputs (``[vr, w1r, w2r]`` active, ``[vr, w1r]``
        passive) [m/s, rad/s, rad/s].
    u_dot : ndarray, shape (n_u,)
        Their time derivatives [m/s², rad/s², rad/s²].
    trailer : ndarray, shape (2,)
        The reference trailer point ``K_r`` [m].
    """

    q: np.ndarray
    u: np.ndarray
    u_dot: np.ndarray
    trailer: np.ndarray


@dataclass(frozen=True)
class Observation:
    """What a controller sees at a call.

    Attributes
    ----------
    t : float
        Time [s].
    k : int
        Index of the plant step (``t = k · plant_step``).
    q : ndarray, shape (n_q,)
        Measured configuration (with the scenario's sensor noise and delay) [m, m, rad, rad].
    u : ndarray, shape (n_u,)
        Measured velocities.
    ref : ReferenceSample
        The reference at ``t``.
    reference : ReferenceTrajectory
        The whole reference, for controllers that look ahead (``reference.at(times)``).
    model : VehicleModel
        The controller's model of the vehicle (differs from the plant under model mismatch).
    disturbance : ndarray, shape (n_u,)
        The true disturbance in the model's reduced coordinates: an oracle, for the paper's
        "known disturbance" law only; a realistic controller ignores it.
    dt : float
        The plant step [s].
    """

    t: float
    k: int
    q: np.ndarray
    u: np.ndarray
    ref: ReferenceSample
    reference: Any
    model: Any
    disturbance: np.ndarray
    dt: float


@runtime_checkable
class Controller(Protocol):
    """The protocol a controller implements (see the module docstring)."""

    rate: float
    output: str

    def reset(self, scenario) -> None: ...

    def step(self, obs: Observation) -> np.ndarray: ...


class ControllerFailure(Exception):
    """Raised by a controller to end the run with ``status`` and ``message`` (the result keeps
    everything up to the failing instant)."""

    def __init__(self, status: str, message: str) -> None:
        super().__init__(message)
        self.status = status
        self.message = message


def calls_in_run(scenario, rate: float) -> int:
    """How many times a controller of ``rate`` [s] is called in a run of ``scenario``: at
    t = 0, rate, 2 rate, … before the run's last sample, the last call covering what is left
    when ``rate`` does not divide the run (``ceil(n_steps / steps per call)``)."""
    per_call = max(int(round(rate / scenario.plant_step)), 1)
    return -(-scenario.n_steps // per_call)


def check_methods(controller) -> None:
    """``controller`` has the protocol's methods (before anything calls them); one-line
    :class:`~trailersim.errors.SettingsError` naming the missing one."""
    name = type(controller).__name__
    for attr in ("reset", "step"):
        if not callable(getattr(controller, attr, None)):
            raise SettingsError(
                f"controller {name} has no method {attr}(): a controller needs rate, output, "
                "reset(scenario) and step(obs) (trailersim.control.base)"
            )


def check_controller(controller, plant_step: float) -> int:
    """Check ``controller`` against the protocol after its ``reset``; return its rate in plant
    steps. One-line :class:`~trailersim.errors.SettingsError` naming what is wrong."""
    name = type(controller).__name__
    check_methods(controller)
    output = getattr(controller, "output", None)
    if output not in OUTPUTS:
        raise SettingsError(
            f"controller {name}.output = {output!r} is invalid: choose one of {OUTPUTS}"
        )
    rate = getattr(controller, "rate", None)
    ok = isinstance(rate, (int, float)) and not isinstance(rate, bool) and math.isfinite(rate) \
        and rate > 0
    ratio = rate / plant_step if ok else math.nan
    if not ok or abs(ratio - round(ratio)) > 1e-9 * max(ratio, 1.0) or round(ratio) < 1:
        raise SettingsError(
            f"controller {name}.rate = {rate!r} s is invalid: give a positive integer multiple of "
            f"the plant step {plant_step:g} s"
        )
    return int(round(ratio))
