"""The tasks: tracking a path (``trailersim/Tracking-v0``) and docking at a goal pose
(``trailersim/Docking-v0``, goal-conditioned in the manner of highway-env's ``parking-v0``).

Both run one scenario per episode (:mod:`trailersim.gym.core`); they differ in what the agent
sees and what it is paid for.
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np

from trailersim._validate import finite_real, real_array
from trailersim.control.policy import tracking_observation
from trailersim.errors import SettingsError
from trailersim.gym.core import TrailerEnv, load
from trailersim.paths import LaneChange
from trailersim.reference import ReferenceTrajectory
from trailersim.sim.scenario import Scenario

__all__ = ["TrackingEnv", "DockingEnv", "docking_scenario"]

TWO_PI = 2.0 * math.pi


class TrackingEnv(TrailerEnv):
    """Follow the scenario's reference with the tractor point P and the trailer point K.

    Observation (float32, ``n_q + 2 n_u``): :func:`~trailersim.control.policy.tracking_observation`
    — the measured posture error of eq. 17 ``[ex, ey, eφ, eθ]`` [m, m, rad, rad], the measured
    velocities and the reference velocities divided by :attr:`velocity_bounds`.

    Reward of a step: minus the integrand of the paper's indices (eq. 48, ``ef + er``, world-frame
    errors of P and K, wrapped heading errors) at the state reached, times the step, over 100;
    minus ``effort_weight`` times the step times ``|action|²``::

        r = −Δt [100 (|ex1| + |ey1| + |ex2| + |ey2|) + 10 (|eφ| + |eθ|)] / 100 − c Δt |a|²

    so that without effort the return approximates ``−(ef + er) / 100`` of the run. At a failure
    the step pays its own cost, then :attr:`worst_step_cost` (or its own cost, if larger) for
    every step the episode had left, and ``failure_penalty``: failing from any state costs more
    than any way of surviving from it to the end. Other parameters:
    :class:`~trailersim.gym.core.TrailerEnv`.
    """

    def __init__(self, scenario=None, *, effort_weight: float = 0.01, **kwargs) -> None:
        if not (finite_real(effort_weight) and effort_weight >= 0):
            raise SettingsError(f"effort_weight = {effort_weight!r} is invalid: give a finite "
                                "number >= 0")
        super().__init__(scenario, **kwargs)
        self.effort_weight = float(effort_weight)
        sc = self.base_scenario
        m = sc.model
        #: The largest cost a step that does not fail can have: P within the divergence bound B
        #: of its reference (|ex1| + |ey1| <= √2 B), the last cart's K within B + 2 Σ d_i of its
        #: own, the angles wrapped (|e| <= π), every action entry within [−1, 1].
        bound_p = math.sqrt(2.0) * sc.divergence_bound
        bound_k = math.sqrt(2.0) * (sc.divergence_bound + 2.0 * sum(m.hitch_lengths))
        dt = self.action_period
        self.worst_step_cost = (dt * (100.0 * (bound_p + bound_k) + 10.0 * 2.0 * math.pi) / 100.0
                                + self.effort_weight * dt * self.action_space.shape[0])
        n = m.n_q + 2 * m.n_u
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (n,), dtype=np.float32)

    def observe(self, obs):
        return tracking_observation(obs, self.velocity_bounds)

    def errors(self, x: np.ndarray, j: int) -> np.ndarray:
        """World-frame errors of the true state at sample ``j``:
        ``[ex1, ey1, eφ, ex2, ey2, eθ]`` [m, m, rad, m, m, rad] (metrics.error_signals; the
        angles wrapped to [−π, π])."""
        rs = self._st.rs
        q = x[: self._st.nq]
        k = self._st.plant.trailer_point(q)
        qr = rs.q_ref[j]
        kr = rs.trailer_ref[j]
        return np.array([q[0] - qr[0], q[1] - qr[1], math.remainder(q[2] - qr[2], TWO_PI),
                         k[0] - kr[0], k[1] - kr[1], math.remainder(q[-1] - qr[-1], TWO_PI)])

    def reward(self, x, j, command, obs) -> float:
        ex1, ey1, ephi, ex2, ey2, eth = self.errors(x, j)
        a = command / self.scale
        dt = self.action_period
        cost = dt * (100.0 * (abs(ex1) + abs(ey1) + abs(ex2) + abs(ey2))
                     + 10.0 * (abs(ephi) + abs(eth))) / 100.0
        if self.status_failed:  # every step it cut short, at the worst a surviving one costs
            cost = cost + self.remaining_steps * max(self.worst_step_cost, cost) + (
                self.failure_penalty)
        return -cost - self.effort_weight * dt * float(a @ a)


def docking_scenario() -> Scenario:
    """The default docking scenario: the paper's active vehicle on a 1 m lane change
    (:class:`~trailersim.paths.LaneChange`, 0.2 m/s, 2 m long after 0.5 m straight; 15 s), from
    the start of the path without initial error; the goal is its end."""
    path = LaneChange(speed=0.2, offset=1.0, length=2.0, start_x=0.5)
    return Scenario.paper(path=path, duration=path.duration, initial_error=(0.0, 0.0, 0.0, 0.0))


class DockingEnv(TrailerEnv):
    """Bring the trailer point K to a goal pose: the reference's pose at the end of the
    scenario's path (a bay at the end of a route), from the start of the path, within the
    episode (``scenario.duration``, or ``duration``).

    Goal-conditioned as highway-env's ``parking-v0``: a dict observation with

    - ``observation`` (float32): ``[x1, y1, cos φ, sin φ, cos θ, sin θ, u / velocity_bounds]``
      (measured; positions [m]);
    - ``achieved_goal``: ``[x2, y2, cos θ, sin θ]`` of K (measured);
    - ``desired_goal``: the same of the goal pose;

    and :meth:`compute_reward` ``(achieved_goal, desired_goal, info)``, vectorised, for hindsight
    relabelling: ``−(|achieved − desired| · weights)^p`` (``p = 0.5``); where ``info["failed"]``,
    that counted ``1 + info["remaining_steps"]`` times and minus ``failure_penalty``. The
    episode ends as a success (``terminated``, ``info["is_success"]``) when K is within
    ``goal_tolerance[0]`` [m] of the goal and the heading within ``goal_tolerance[1]`` [rad];
    the reference's timing does not bind here (the divergence bound of the scenario is raised
    to ``divergence_bound``, 1000 m by default).
    Other parameters: :class:`~trailersim.gym.core.TrailerEnv`.
    """

    def __init__(self, scenario=None, *, reward_weights=(1.0, 1.0, 0.1, 0.1),
                 reward_power: float = 0.5, goal_tolerance=(0.05, 0.1),
                 divergence_bound: float = 1000.0, **kwargs) -> None:
        w = real_array(reward_weights)
        if w is None or w.shape != (4,) or not np.all(np.isfinite(w)) or np.any(w < 0):
            raise SettingsError(f"reward_weights = {reward_weights!r} is invalid: give 4 finite "
                                "numbers >= 0 (x2, y2, cos θ, sin θ)")
        tol = real_array(goal_tolerance)
        if tol is None or tol.shape != (2,) or not np.all(np.isfinite(tol)) or np.any(tol <= 0):
            raise SettingsError(f"goal_tolerance = {goal_tolerance!r} is invalid: give 2 numbers "
                                "> 0 (distance [m], heading [rad])")
        if not (finite_real(reward_power) and 0 < reward_power <= 2):
            raise SettingsError(f"reward_power = {reward_power!r} is invalid: give a number in "
                                "(0, 2]")
        if not (finite_real(divergence_bound) and divergence_bound > 0):
            raise SettingsError(f"divergence_bound = {divergence_bound!r} is invalid: give a "
                                "finite distance > 0 [m]")
        sc = docking_scenario() if scenario is None else load(scenario)
        sc = sc.replace(divergence_bound=max(sc.divergence_bound, float(divergence_bound)))
        super().__init__(sc, **kwargs)
        self.reward_weights, self.reward_power, self.goal_tolerance = w, float(reward_power), tol
        m = self.base_scenario.model
        n_obs = 2 + 2 * (m.n_q - 2) + m.n_u
        box = gym.spaces.Box
        self.observation_space = gym.spaces.Dict({
            "observation": box(-np.inf, np.inf, (n_obs,), dtype=np.float32),
            "achieved_goal": box(-np.inf, np.inf, (4,), dtype=np.float32),
            "desired_goal": box(-np.inf, np.inf, (4,), dtype=np.float32)})
        end = getattr(sc.path, "duration", None)
        end = float(end) if end is not None else self.base_scenario.duration
        r = ReferenceTrajectory(sc.path, sc.params, planner=sc.planner, duration=end).at(
            np.array([end]))
        #: The goal ``[x2, y2, cos θ, sin θ]``: the reference trailer pose at the end of the
        #: path (of the run, for a path without an end) [m, m, -, -].
        self.goal = np.array([r.x2[0], r.y2[0], math.cos(r.theta[0]), math.sin(r.theta[0])])


    def observe(self, obs):
        q = obs.q
        k = obs.model.trailer_point(q)
        ang = q[2:]
        state = np.concatenate([q[:2], np.column_stack([np.cos(ang), np.sin(ang)]).ravel(),
                                obs.u / self.velocity_bounds])
        return {"observation": state.astype(np.float32),
                "achieved_goal": np.array([k[0], k[1], math.cos(q[3]), math.sin(q[3])],
                                          dtype=np.float32),
                "desired_goal": self.goal.astype(np.float32)}

    def compute_reward(self, achieved_goal, desired_goal, info):
        """``−(|achieved − desired| · weights)^p``, and at a failure that times ``1 +
        remaining_steps`` minus ``failure_penalty``; any leading shape (``info`` a dict, or one
        dict per goal pair)."""
        d = np.abs(np.asarray(achieved_goal, dtype=float) - np.asarray(desired_goal, dtype=float))
        # one sum in a fixed order, so a batch gives each pair the reward its step gave (a
        # matrix product sums in a BLAS-chosen order and differs in the last bit)
        weighted = sum(d[..., k] * w for k, w in enumerate(self.reward_weights))
        r = -np.power(weighted, self.reward_power)
        infos = [info] if isinstance(info, dict) else list(np.ravel(info))
        failed = np.array([bool(i.get("failed", False)) for i in infos], dtype=float)
        left = np.array([float(i.get("remaining_steps", 0)) for i in infos])
        if isinstance(info, dict):
            failed, left = failed[0], left[0]
        else:
            failed, left = failed.reshape(np.shape(r)), left.reshape(np.shape(r))
        return r * (1.0 + failed * left) - self.failure_penalty * failed

    def is_success(self, achieved_goal, desired_goal) -> np.ndarray:
        """K within ``goal_tolerance[0]`` of the goal and the heading within
        ``goal_tolerance[1]`` (any leading shape)."""
        a, g = np.asarray(achieved_goal, dtype=float), np.asarray(desired_goal, dtype=float)
        dist = np.hypot(a[..., 0] - g[..., 0], a[..., 1] - g[..., 1])
        dth = np.abs(np.arctan2(a[..., 3] * g[..., 2] - a[..., 2] * g[..., 3],
                                a[..., 2] * g[..., 2] + a[..., 3] * g[..., 3]))
        return (dist <= self.goal_tolerance[0]) & (dth <= self.goal_tolerance[1])

    def reward(self, x, j, command, obs) -> float:
        info = self.step_info(x, j)
        return float(self.compute_reward(obs["achieved_goal"], obs["desired_goal"], info))

    def success(self, x, j, obs) -> bool:
        return bool(self.is_success(obs["achieved_goal"], obs["desired_goal"]))
