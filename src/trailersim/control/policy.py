"""A policy as a controller: any callable ``obs -> action`` behind the controller protocol.

A learned (or hand-written) policy maps an observation vector to an action in ``[-1, 1]``; the
:class:`PolicyController` turns the simulator's :class:`~trailersim.control.base.Observation`
into that vector (``observe``), calls the policy every ``rate`` seconds and scales its action
into the command (``scale``): desired velocities, tracked by the scenario's torque layer (the
paper's sliding-mode law, eq. 33), or torques. It is what a Gymnasium environment of
:mod:`trailersim.gym` does on every step, so a policy trained there runs unchanged through
:func:`trailersim.simulate` (``env.unwrapped.policy_controller(policy)`` builds the matching one).
"""

from __future__ import annotations

import math

import numpy as np

from trailersim.control.base import OUTPUTS, Observation
from trailersim.errors import SettingsError

__all__ = ["PolicyController", "tracking_observation", "command_from_action"]


def tracking_observation(obs: Observation, velocity_scale) -> np.ndarray:
    """The observation vector of the tracking task (``trailersim/Tracking-v0``).

    ``[qe (n_q), u / velocity_scale (n_u), u_r / velocity_scale (n_u)]``, float32: the posture
    error of eq. 17 in the reference frame (``[ex, ey, eφ, eθ]`` [m, m, rad, rad], angles wrapped;
    of the measured configuration), the measured velocities and the reference velocities, both
    divided by the command bounds.
    """
    qe = obs.model.posture_error(obs.q, obs.ref.q)
    return np.concatenate([qe, obs.u / velocity_scale, obs.ref.u / velocity_scale]).astype(
        np.float32)


def command_from_action(action, scale: np.ndarray) -> np.ndarray:
    """The command of a normalised action: ``scale · clip(action, −1, 1)`` (float64)."""
    a = np.asarray(action, dtype=np.float64)
    return scale * np.clip(a, -1.0, 1.0)


class PolicyController:
    """Any callable ``policy(x) -> action`` as a controller of the protocol.

    Parameters
    ----------
    policy : callable
        Maps what ``observe`` returns to an action of shape (n_u,) for ``output="velocity"``
        or (n_tau,) for ``"torque"``, in ``[-1, 1]`` (clipped).
    rate : float
        Seconds between two calls [s] (default 0.1, the paper's MPC sample time); a multiple of
        the plant step.
    output : {"velocity", "torque"}
        The command: desired velocities (tracked by the scenario's sliding-mode torque layer at
        the plant rate) or torques (applied within the actuator's limits).
    observe : callable, optional
        ``observe(obs: Observation) -> x``; default: :func:`tracking_observation` with
        ``velocity_scale``.
    scale : array_like, optional
        The command of action 1 per channel ([m/s, rad/s, ...] or [N m]); default ones.
    velocity_scale : array_like, optional
        Divides the velocities in the default observation; default ``scale`` for velocity output,
        ones for torque output.

    Examples
    --------
    >>> import numpy as np, trailersim as ts
    >>> ff = ts.PolicyController(lambda x: x[-3:], scale=np.ones(3))   # feed-forward: a = u_r
    >>> ts.simulate(ts.Scenario.paper(duration=1.0), controller=ff).status
    'ok'
    """

    def __init__(self, policy, *, rate: float = 0.1, output: str = "velocity", observe=None,
                 scale=None, velocity_scale=None) -> None:
        if not callable(policy):
            raise SettingsError(f"PolicyController policy = {policy!r} is invalid: give a "
                                "callable obs -> action")
        if output not in OUTPUTS:
            raise SettingsError(f"PolicyController output = {output!r} is invalid: choose one "
                                f"of {OUTPUTS}")
        if isinstance(rate, bool) or not isinstance(rate, (int, float)) or not (
                math.isfinite(rate) and rate > 0):
            raise SettingsError(f"PolicyController rate = {rate!r} is invalid: give a positive "
                                "number of seconds (a multiple of the plant step)")
        if observe is not None and not callable(observe):
            raise SettingsError(f"PolicyController observe = {observe!r} is invalid: give a "
                                "callable Observation -> policy input")
        self.policy, self.rate, self.output = policy, float(rate), output
        self._observe, self._scale, self._vscale = observe, scale, velocity_scale

    def reset(self, scenario) -> None:
        model = scenario.model
        n = model.n_u if self.output == "velocity" else model.n_tau
        self.scale = self._vector("scale", self._scale, n)
        if self._observe is not None:
            self.observe = self._observe
        else:
            vs = self._vscale if self._vscale is not None else (
                self.scale if self.output == "velocity" else None)
            vscale = self._vector("velocity_scale", vs, model.n_u)
            self.observe = lambda obs: tracking_observation(obs, vscale)
        self.n = n

    @staticmethod
    def _vector(name: str, value, n: int) -> np.ndarray:
        if value is None:
            return np.ones(n)
        try:
            v = np.broadcast_to(np.asarray(value, dtype=float), (n,)).copy()
        except (TypeError, ValueError):  # not numbers, or not one or n of them
            v = np.full(n, np.nan)
        if not np.all(np.isfinite(v)) or np.any(v <= 0):
            raise SettingsError(f"PolicyController {name} = {value!r} is invalid: give {n} "
                                "finite numbers > 0 (one per channel)")
        return v

    def step(self, obs: Observation) -> np.ndarray:
        """The policy's action on ``observe(obs)``, scaled into the command."""
        return command_from_action(self.policy(self.observe(obs)), self.scale)

    def __repr__(self) -> str:
        name = getattr(self.policy, "__name__", type(self.policy).__name__)
        return f"PolicyController({name}, {self.output})"

