"""What every trailersim environment shares: the scenario, the action, the plant, the episode.

An environment is built from a scenario (a :class:`~trailersim.Scenario` or a scenario file):
its vehicle model (any :class:`~trailersim.model.VehicleModel`, read through its sizes ``n_q``,
``n_u``, ``n_tau``), its path, disturbance and faults. One environment step holds the agent's
action for ``action_period`` seconds (default 0.1 s, the paper's MPC sample time): with the plant
at 1 ms that is 100 plant steps. The action is

- ``action="velocity"`` (default): the desired velocities ``uc`` (``[v, w1, w2]`` active,
  ``[v, w1]`` passive), normalised to ``[−1, 1]`` by :attr:`TrailerEnv.velocity_bounds`, tracked
  at the plant rate by the paper's sliding-mode torque layer (eq. 33,
  ``scenario.controller.smc``) — the cascade of Fig. 4 with the agent in the MPC's place;
- ``action="torque"``: the torques (``[τr, τl, τm]`` / ``[τr, τl]``), normalised by
  :attr:`TrailerEnv.torque_bounds`, applied through the actuator's limits (``scenario.faults``).

The plant is advanced by the steppers of :func:`trailersim.simulate`
(:mod:`trailersim.sim.stepper`): the compiled one on every vehicle with compiled dynamics, both
action kinds, or the readable one (``engine="reference"``) — the same end checks (jackknife,
collision, NaN, divergence), so an environment ends at the sample :func:`trailersim.simulate`
ends at for the same commands. An episode is one run of the scenario: it ends at
``scenario.duration`` (``truncated``) or when the run fails — jackknifed, collision, diverged,
NaN (``terminated``). At its end ``info["statistics"]`` (beside gymnasium's
``RecordEpisodeStatistics`` key ``"episode"``) holds the paper's indices (eqs. 48–49,
:func:`trailersim.analysis.metrics.paper_indices`) of the run, the same numbers
:func:`trailersim.simulate` gives for the same scenario and command sequence.
"""

from __future__ import annotations

import dataclasses
import math
import os

import gymnasium as gym
import numpy as np

from trailersim._validate import finite_real, per_entry, real_array
from trailersim.control.cascade import SlidingModeTorque
from trailersim.control.compiled import HELD, DesiredLaw
from trailersim.control.mpc_settings import MPCSettings
from trailersim.control.policy import PolicyController, command_from_action
from trailersim.control.smc import SMCSettings
from trailersim.errors import SettingsError
from trailersim.sim.result import Status
from trailersim.sim.scenario import Scenario
from trailersim.sim.setup import prepare
from trailersim.sim.stepper import ReadableStepper

__all__ = ["TrailerEnv", "ACTIONS", "ENGINES"]

ACTIONS = ("velocity", "torque")
ENGINES = ("auto", "fast", "reference")

#: Default torque bounds [N m] per actuator when the scenario has no torque limit.
DEFAULT_TORQUE_BOUND = 5.0


def load(scenario) -> Scenario:
    """A scenario from a :class:`~trailersim.Scenario`, a scenario file path or None (the
    paper's, Section 6)."""
    if scenario is None:
        return Scenario.paper()
    if isinstance(scenario, Scenario):
        return scenario
    if isinstance(scenario, (str, os.PathLike)):
        from trailersim.files.scenario import load_scenario

        return load_scenario(scenario)
    raise SettingsError(f"scenario = {scenario!r} is invalid: give a trailersim.Scenario or the "
                        "path of a scenario file")


class TrailerEnv(gym.Env):
    """The base of the trailersim environments (see the module docstring).

    Parameters
    ----------
    scenario : Scenario, str or path, optional
        The scenario (default: the paper's experiment, Section 6).
    action : {"velocity", "torque"}
        The action: desired velocities tracked by the sliding-mode layer, or torques.
    action_period : float
        Seconds an action is held [s] (one environment step); a multiple of the plant step.
    duration : float, optional
        Episode length [s] (default ``scenario.duration``).
    initial_noise : float or sequence of n_q floats
        Half-width of the uniform draw added at reset to ``scenario.initial_error``
        ([m, m, rad, rad]); 0 starts every episode from the scenario's initial error.
    randomize_seed : bool
        Draw the scenario's seed (disturbance noise, sensor noise) at reset from the
        environment's generator; False keeps ``scenario.seed``.
    engine : {"auto", "fast", "reference"}
        "auto": the compiled stepper on a vehicle with compiled dynamics, else the readable one.
    velocity_bounds, torque_bounds : sequence of floats, optional
        The command of action ±1 per channel; defaults: :meth:`default_velocity_bounds`, the
        scenario's torque limit or 5 N m.
    failure_penalty : float
        Subtracted from the reward of the step at which the run fails (jackknifed, diverged,
        NaN). That step also pays its own cost once for every step the episode had left (as if
        the failing state were held to the end), so that ending early never pays.
    render_mode : {None, "rgb_array"}
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(self, scenario=None, *, action: str = "velocity", action_period: float = 0.1,
                 duration: float | None = None, initial_noise=0.05,
                 randomize_seed: bool = True, engine: str = "auto", velocity_bounds=None,
                 torque_bounds=None, failure_penalty: float = 10.0,
                 render_mode: str | None = None) -> None:
        base = load(scenario)
        if duration is not None:
            base = base.replace(duration=duration)
        if action not in ACTIONS:
            raise SettingsError(f"action = {action!r} is invalid: choose one of {ACTIONS}")
        if engine not in ENGINES:
            raise SettingsError(f"engine = {engine!r} is invalid: choose one of {ENGINES}")
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise SettingsError(f"render_mode = {render_mode!r} is invalid: choose None or "
                                "'rgb_array'")
        model = base.model
        h = base.plant_step
        ratio = action_period / h if isinstance(action_period, (int, float)) and not isinstance(
            action_period, bool) else math.nan
        if not (math.isfinite(ratio) and ratio >= 1 - 1e-9 and abs(ratio - round(ratio)) < 1e-6):
            raise SettingsError(f"action_period = {action_period!r} s is invalid: give a positive "
                                f"multiple of the plant step {h:g} s")
        noise = real_array(initial_noise)  # (None for a str or a bool, as for other types)
        try:
            noise = np.broadcast_to(noise, (model.n_q,)).copy() if noise is not None else None
        except ValueError:  # not one or n_q numbers
            noise = None
        if noise is None or not np.all(np.isfinite(noise)) or np.any(noise < 0):
            raise SettingsError(f"initial_noise = {initial_noise!r} is invalid: give one or "
                                f"{model.n_q} finite numbers >= 0 ([m, m, rad, rad])")
        if not finite_real(failure_penalty):
            raise SettingsError(f"failure_penalty = {failure_penalty!r} is invalid: give a "
                                "finite number")
        self.base_scenario, self.action_kind, self.render_mode = base, action, render_mode
        self.action_period, self.steps_per_action = float(action_period), int(round(ratio))
        if not isinstance(randomize_seed, (bool, np.bool_)):
            raise SettingsError(f"randomize_seed = {randomize_seed!r} is invalid: give True or "
                                "False")
        self.initial_noise, self.randomize_seed = noise.copy(), bool(randomize_seed)
        self.failure_penalty = float(failure_penalty)
        given_velocity = self._bounds("velocity_bounds", velocity_bounds, model.n_u)
        given_torque = self._bounds("torque_bounds", torque_bounds, model.n_tau)
        rs = prepare(base)  # (the reference: the first expensive step, after every check)
        fast_ok = rs.plant.compiled_plant() is not None and rs.model.compiled_plant() is not None
        if engine == "fast" and not fast_ok:
            raise SettingsError(f"engine = 'fast' cannot run the vehicle {base.vehicle_name!r}: it "
                                "has no compiled dynamics (use engine='auto' or 'reference')")
        self.engine = "fast" if fast_ok and engine != "reference" else "reference"
        self.velocity_bounds = (given_velocity if given_velocity is not None
                                else self.default_velocity_bounds(base, rs))
        tl = base.faults.torque_limit
        self.torque_bounds = given_torque if given_torque is not None else (
            np.asarray(tl[: model.n_tau], dtype=float) if tl
            else np.full(model.n_tau, DEFAULT_TORQUE_BOUND))
        n_act = model.n_u if action == "velocity" else model.n_tau
        self.action_space = gym.spaces.Box(-1.0, 1.0, (n_act,), dtype=np.float32)
        self.scale = self.velocity_bounds if action == "velocity" else self.torque_bounds
        self.scenario = base
        self._st = None

    # ---------------------------------------------------------------- the tasks' hooks
    def observe(self, obs):
        """The agent's observation of a :class:`~trailersim.control.base.Observation`."""
        raise NotImplementedError

    def reward(self, x: np.ndarray, j: int, command: np.ndarray, obs) -> float:
        """The reward of reaching the true state ``x`` at sample ``j`` under ``command``, the
        agent observing ``obs`` there (``self.status_failed``: the run failed in this step, with
        ``self.remaining_steps`` steps left)."""
        raise NotImplementedError

    def success(self, x: np.ndarray, j: int, obs) -> bool:
        """The task is done at ``x`` (ends the episode as terminated)."""
        return False

    def step_info(self, x: np.ndarray, j: int) -> dict:
        """What ``info`` holds besides ``t``, ``status``, ``is_success``: ``failed`` (the run
        failed in this step) and ``remaining_steps`` (the steps it still had)."""
        return {"failed": self.status_failed, "remaining_steps": self.remaining_steps}

    # ---------------------------------------------------------------- shared machinery
    @staticmethod
    def default_velocity_bounds(sc, rs) -> np.ndarray:
        """Per input, the largest reference velocity of the run plus the MPC's bound on ū
        (eq. 26): the largest command the paper's posture controller can give
        (``max_t |u_r| + max(|ū_min|, |ū_max|)``) [m/s, rad/s, ...]."""
        ur = np.abs(rs.plant.reference_inputs(rs.u_ref)).max(axis=0)
        mpc = sc.controller.mpc if sc.controller.mpc is not None else MPCSettings()
        ub = np.maximum(np.abs(mpc.ubar_min), np.abs(mpc.ubar_max))
        ub = np.concatenate([ub, np.full(max(0, ur.size - ub.size), ub[-1])])[: ur.size]
        return ur + ub

    @staticmethod
    def _bounds(name: str, value, n: int) -> np.ndarray | None:
        """``value`` checked as ``n`` command scales (None: not given, the default applies)."""
        if value is None:
            return None
        v = real_array(value)
        if v is None or v.shape != (n,) or not np.all(np.isfinite(v)) or np.any(v <= 0):
            raise SettingsError(f"{name} = {value!r} is invalid: give {n} finite numbers > 0 "
                                "(the command of action 1, one per channel)")
        return v

    def policy_controller(self, policy) -> PolicyController:
        """``policy`` (a callable of this environment's observation) as a controller that
        :func:`trailersim.simulate` runs exactly as this environment does."""
        return PolicyController(policy, rate=self.action_period, output=self.action_kind,
                                observe=self.observe, scale=self.scale)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        base = self.base_scenario
        rng = self.np_random
        n_q = base.model.n_q  # a train's initial error sized to it (docs/model.md §13.6)
        e0 = per_entry(base.initial_error, n_q) + rng.uniform(-1.0, 1.0, n_q) * (
            self.initial_noise)
        changes = {"initial_error": tuple(float(v) for v in e0)}
        if self.randomize_seed:
            changes["seed"] = int(rng.integers(2**31 - 1))
        sc = self.scenario = base.replace(**changes)
        self._smt = None
        layer = None
        if self.action_kind == "velocity":  # the agent's uc held, tracked by eq. 33 (u̇c = 0)
            self._smt = SlidingModeTorque(sc.controller.smc or SMCSettings())
            self._smt.reset(sc)
            zero = np.zeros(sc.model.n_u)
            layer = lambda obs, cmd: self._smt.track(obs, cmd, zero)  # noqa: E731
        if self.engine == "fast":
            from trailersim.sim.compiled import CompiledStepper

            self._st = (CompiledStepper(sc, law=DesiredLaw(HELD), layer=self._smt.compiled_layer())
                        if self._smt is not None else CompiledStepper(sc))
        else:
            self._st = ReadableStepper(sc, layer=layer)
        self.j, self.status, self.done, self.status_failed = 0, Status.OK, False, False
        self.remaining_steps = 0
        self.episode_return, self.steps = 0.0, 0
        self.actions: list[np.ndarray] = []
        return self._observation(0), {}

    def _observation(self, j: int, recorded: np.ndarray | None = None):
        """The agent's observation at sample ``j`` (of the recorded state ``recorded`` after a
        failure, its non-finite entries zeroed)."""
        st = self._st
        obs = st.observation(j)
        if recorded is None:
            return self.observe(obs)
        nq = st.nq
        obs = dataclasses.replace(obs, q=recorded[:nq], u=recorded[nq:])
        out = self.observe(obs)
        if isinstance(out, dict):
            return {k: np.nan_to_num(v, nan=0.0, posinf=0.0, neginf=0.0) for k, v in out.items()}
        return np.nan_to_num(out, nan=0.0, posinf=0.0, neginf=0.0)

    def step(self, action):
        if self._st is None or self.done:
            raise RuntimeError("step() called before reset() or after the episode ended: call "
                               "reset() first")
        try:
            a = np.asarray(action, dtype=np.float64)
        except (TypeError, ValueError):
            a = None
        if a is None or a.shape != self.action_space.shape or not np.all(np.isfinite(a)):
            n = self.action_space.shape[0]
            raise SettingsError(f"action = {action!r} is invalid: give {n} finite numbers in "
                                "[-1, 1]")
        cmd = command_from_action(a, self.scale)
        st, rs = self._st, self._st.rs
        j0 = self.j
        j1 = min(j0 + self.steps_per_action, rs.N - 1)
        final = j1 == rs.N - 1
        self.actions.append(a.copy())
        end = st.advance(j0, j1 + (1 if final else 0), cmd)
        self.j = j1
        failed = end is not None and end != Status.OK
        if failed:  # the last recorded sample: the state after it may be NaN or far away
            Q, U = st.records[0], st.records[1]
            j_end = max(st.last, 0)
            x = np.concatenate([Q[j_end], U[j_end]])
        else:
            j_end, x = j1, st.x
        self.status_failed = failed
        #: the environment steps the episode still had after this one (0 unless it failed)
        self.remaining_steps = -(-(rs.N - 1 - j1) // self.steps_per_action) if failed else 0
        self.status = end if failed else Status.OK
        obs = self._observation(j_end, x if failed else None)
        reward = self.reward(x, j_end, cmd, obs)
        success = not failed and self.success(x, j_end, obs)
        terminated = failed or success
        truncated = final and not terminated
        self.done = terminated or truncated
        self.episode_return += reward
        self.steps += 1
        info = {"t": float(rs.t[j_end]), "status": self.status, "is_success": bool(success),
                **self.step_info(x, j_end)}
        if self.done:
            info["statistics"] = self.episode_statistics()
        return obs, float(reward), bool(terminated), bool(truncated), info

    def result(self):
        """The episode so far as a :class:`~trailersim.SimulationResult` (the samples
        recorded)."""
        if self._st is None:
            raise RuntimeError("result() called before reset()")
        st = self._st
        info = {}
        n = st.last + 1
        if self._smt is not None:
            if self.engine == "fast":
                info = {"uc": st.UC[:n], "surface": st.SURF[:n]}
            else:
                info = {k: np.asarray(v)[:n] for k, v in self._smt.info().items()}
        message = "completed" if self.status == Status.OK else None
        return st.result(self.status, message, info,
                         f"{type(self).__name__} policy ({self.action_kind})", 0.0)

    def episode_statistics(self) -> dict:
        """The episode's return, length, status and the paper's indices (eqs. 48–49):
        ``iae`` (∫|e| dt) and ``signed_area`` (|∫e dt|) of ``ef``, ``er``, ``em``."""
        from trailersim.analysis.metrics import paper_indices

        m = paper_indices(self.result())
        keys = ("ef", "er", "em")
        return {"return": float(self.episode_return), "length": self.steps, "status": self.status,
                "duration_s": float(self._st.rs.t[self._st.last]),
                "iae": {k: float(m["iae"][k]) for k in keys},
                "signed_area": {k: float(m["signed_area"][k]) for k in keys}}

    def render(self):
        """The bodies, their trails and the reference path, as an RGB array (H, W, 3)."""
        if self.render_mode != "rgb_array":
            return None
        if self._st is None:
            raise RuntimeError("render() called before reset()")
        from trailersim.plotting.animation import render_array

        st = self._st
        n = max(st.last + 1, 1)
        Q = st.records[0][:n] if st.last >= 0 else st.x[None, : st.nq]
        rs = st.rs
        stride = max(1, self.steps_per_action // 10)
        return render_array(self.scenario, rs.t[:n:stride], Q[::stride], rs.q_ref[:, :2],
                            float(rs.t[min(self.j, rs.N - 1)]), name=type(self).__name__)
