"""The Gymnasium environments (trailersim.gym) and a policy as a controller."""

from __future__ import annotations

import dataclasses
import os
import subprocess
import sys
from pathlib import Path
from typing import ClassVar

import numpy as np
import pytest

import trailersim as ts
from trailersim.analysis.metrics import paper_indices

if os.environ.get("CI", "").strip().lower() in ("true", "1", "yes"):  # the test extra has it
    import gymnasium as gym
else:
    gym = pytest.importorskip("gymnasium")
from gymnasium.utils.env_checker import check_env  # noqa: E402

import trailersim.gym  # noqa: E402  (registers the environments)

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def feedback(x):
    """A fixed linear policy on the tracking observation: feed-forward plus error feedback."""
    return np.tanh(np.array([x[7] - 0.5 * x[0], x[8] - 0.5 * x[1] - 0.3 * x[2],
                             x[9] - 0.3 * x[3]]))


def run_episode(env, policy, seed):
    obs, _ = env.reset(seed=seed)
    rewards, observations = [], [obs]
    while True:
        obs, r, term, trunc, info = env.step(policy(obs))
        rewards.append(r)
        observations.append(obs)
        if term or trunc:
            return np.array(rewards), observations, info


def test_importing_trailersim_and_its_cli_imports_neither_gymnasium_nor_commonroad():
    code = ("import sys, trailersim, trailersim.cli; "
            "bad = {'gymnasium', 'commonroad'} & set(sys.modules); assert not bad, bad")
    subprocess.run([sys.executable, "-c", code], check=True)


#: check_env warns of the unbounded observation boxes (errors and positions are unbounded)
UNBOUNDED = pytest.mark.filterwarnings("ignore:.*Box observation space .* infinity")


@UNBOUNDED
@pytest.mark.parametrize("env_id", trailersim.gym.ENV_IDS)
def test_check_env_passes_for_every_registered_environment(env_id):
    env = gym.make(env_id, duration=1.0, render_mode="rgb_array")
    check_env(env.unwrapped, skip_render_check=False)


@UNBOUNDED
def test_check_env_passes_with_torque_actions_and_a_model_without_a_kernel():
    @dataclasses.dataclass(frozen=True)
    class HeavyCart(ts.ActiveVehicle):
        name: ClassVar[str] = "heavy_cart_gym"

        def compiled_plant(self):  # no compiled form: the readable stepper runs it
            return None

    sc = ts.Scenario.paper(vehicle=HeavyCart(ts.VehicleParams.paper().replace(m2=5.0)),
                           duration=0.5)
    for action in ("velocity", "torque"):
        env = trailersim.gym.TrackingEnv(sc, action=action)
        assert env.engine == "reference"
        check_env(env, skip_render_check=True)


def test_the_same_seed_gives_the_same_episode_and_another_seed_another():
    env = gym.make("trailersim/Tracking-v0", duration=3.0)
    r1, o1, _ = run_episode(env, feedback, seed=7)
    r2, o2, _ = run_episode(env, feedback, seed=7)
    r3, o3, _ = run_episode(env, feedback, seed=8)
    assert np.array_equal(r1, r2)
    assert all(np.array_equal(a, b) for a, b in zip(o1, o2))
    assert not np.array_equal(o1[0], o3[0])  # the initial error is drawn from the seed


@pytest.mark.parametrize("vehicle,engine", [("active", "fast"), ("active", "reference"),
                                            ("passive", "fast")])
def test_the_episode_indices_equal_those_of_simulate_with_the_policy_as_controller(vehicle,
                                                                                   engine):
    def policy(x):
        return feedback(x)[: env.action_space.shape[0]] if vehicle == "active" else np.tanh(
            np.array([x[6] - 0.5 * x[0], x[7] - 0.5 * x[1] - 0.3 * x[2]]))

    env = gym.make("trailersim/Tracking-v0", scenario=ts.Scenario.paper(vehicle=vehicle),
                   duration=8.0, engine=engine)
    rewards, _, info = run_episode(env, policy, seed=1)
    u = env.unwrapped
    assert u.engine == engine and rewards.size == 80
    res = ts.simulate(u.scenario, controller=u.policy_controller(policy))
    assert res.status == "ok" and res.engine == "fast"
    ours = u.result()
    np.testing.assert_allclose(ours.q, res.q, rtol=0, atol=1e-9)
    expected = paper_indices(res)["iae"]
    for key in ("ef", "er", "em"):
        assert info["statistics"]["iae"][key] == pytest.approx(expected[key], rel=1e-9)
    assert info["statistics"]["status"] == "ok" and info["statistics"]["length"] == 80


@pytest.mark.parametrize("env_id", trailersim.gym.ENV_IDS)
def test_made_environments_record_the_episode_beside_the_statistics(env_id):
    """gym.make wraps the environments in RecordEpisodeStatistics: ``info["episode"]`` at the
    end, its return the sum of the rewards, as ``info["statistics"]["return"]`` (a float)."""
    env = gym.make(env_id, duration=0.5)
    env.reset(seed=0)
    total, steps = 0.0, 0
    while True:
        _, reward, term, trunc, info = env.step(np.zeros(env.action_space.shape,
                                                         dtype=np.float32))
        total, steps = total + reward, steps + 1
        if term or trunc:
            break
        assert "episode" not in info
    assert info["episode"]["l"] == info["statistics"]["length"] == steps == 5
    assert type(info["statistics"]["return"]) is float
    assert float(info["episode"]["r"]) == pytest.approx(total, rel=1e-12)
    assert info["statistics"]["return"] == pytest.approx(total, rel=1e-12)


@UNBOUNDED
@pytest.mark.parametrize("env_id", trailersim.gym.ENV_IDS)
def test_check_env_passes_on_the_made_environment(env_id):
    """Gymnasium's check_env and, when installed, Stable-Baselines3's, on what gym.make returns
    (SB3's looks for compute_reward on the outermost wrapper of a goal environment)."""
    env = gym.make(env_id, duration=0.5)
    check_env(env)
    try:
        from stable_baselines3.common.env_checker import check_env as sb3_check_env
    except ImportError:
        sb3_check_env = None
    if sb3_check_env is not None:
        sb3_check_env(gym.make(env_id, duration=0.5))


def test_the_made_goal_environment_offers_compute_reward_as_sb3_calls_it():
    """What SB3's check_env does with a goal environment (``_check_goal_env_compute_reward``),
    here without SB3: the step's reward from ``env.compute_reward`` on the made environment,
    alone and for a batch of two."""
    env = gym.make("trailersim/Docking-v0", duration=0.5)
    assert hasattr(env.unwrapped, "compute_reward") and hasattr(env, "compute_reward")
    assert not hasattr(gym.make("trailersim/Tracking-v0", duration=0.5), "compute_reward")
    env.reset(seed=0)
    obs, reward, _, _, info = env.step(env.action_space.sample())
    a, d = obs["achieved_goal"], obs["desired_goal"]
    assert reward == env.compute_reward(a, d, info)
    batch = env.compute_reward(np.array([a, a]), np.array([d, d]), np.array([info, info]))
    assert batch.shape == (2,) and batch[0] == reward


def test_torque_actions_run_as_a_torque_policy_through_simulate():
    env = trailersim.gym.TrackingEnv(ts.Scenario.paper(duration=2.0), action="torque",
                                     initial_noise=0.0)

    def policy(x):
        return np.array([0.2, 0.25, -0.1]) + 0.05 * np.tanh(x[:3])

    _, _, info = run_episode(env, policy, seed=0)
    res = ts.simulate(env.scenario, controller=env.policy_controller(policy))
    np.testing.assert_allclose(env.result().q, res.q, rtol=0, atol=1e-12)
    assert info["statistics"]["iae"]["er"] == pytest.approx(paper_indices(res)["iae"]["er"],
                                                         rel=1e-12)


def test_an_environment_from_a_scenario_file_and_bad_options():
    env = trailersim.gym.TrackingEnv(str(EXAMPLES / "paper.toml"), duration=1.0)
    assert env.scenario.path == ts.Scenario.paper().path
    with pytest.raises(ts.SettingsError, match="action = 'force' is invalid"):
        trailersim.gym.TrackingEnv(action="force")
    with pytest.raises(ts.SettingsError, match="action_period = 0.0015"):
        trailersim.gym.TrackingEnv(action_period=0.0015)
    with pytest.raises(ts.SettingsError, match="velocity_bounds"):
        trailersim.gym.TrackingEnv(velocity_bounds=[1.0, -1.0, 1.0])
    with pytest.raises(ts.SettingsError, match="initial_noise = 'wide' is invalid"):
        trailersim.gym.TrackingEnv(initial_noise="wide")
    with pytest.raises(ts.SettingsError, match="initial_noise"):
        trailersim.gym.TrackingEnv(initial_noise=[0.1, 0.1])
    with pytest.raises(ts.SettingsError, match="torque_bounds = 'big' is invalid"):
        trailersim.gym.TrackingEnv(torque_bounds="big")
    env.reset(seed=0)
    with pytest.raises(ts.SettingsError, match=r"action = .* is invalid: give 3 finite"):
        env.step(np.zeros(2))
    with pytest.raises(ts.SettingsError, match=r"action = .* is invalid"):
        env.step(np.array([0.0, np.nan, 0.0]))
    assert trailersim.gym.TrackingEnv(action="torque").engine == "fast"  # both action kinds


def test_docking_goal_reward_is_the_vectorised_compute_reward():
    env = gym.make("trailersim/Docking-v0", duration=2.0)
    u = env.unwrapped
    obs, _ = env.reset(seed=0)
    path_end = u.scenario.path.evaluate(u.scenario.path.duration)[0]
    # the goal is the trailer pose at the end of the lane change: K one hitch length behind P
    assert obs["desired_goal"][:2] == pytest.approx(path_end - [u.scenario.params.d, 0.0],
                                                    abs=1e-6)
    goals, achieved, rewards, infos = [], [], [], []
    for _ in range(5):
        obs, r, term, trunc, info = env.step(np.array([0.5, 0.0, 0.0]))
        achieved.append(obs["achieved_goal"])
        goals.append(obs["desired_goal"])
        rewards.append(r)
        infos.append(info)
    vec = u.compute_reward(np.array(achieved), np.array(goals), infos)
    np.testing.assert_allclose(vec, rewards, rtol=1e-12)
    assert u.compute_reward(goals[0], goals[0], {}) == 0.0
    assert u.compute_reward(goals[0], goals[0], {"failed": True}) == -u.failure_penalty
    assert u.is_success(goals[0], goals[0]) and not u.is_success(achieved[0], goals[0])


def test_render_draws_the_bodies():
    env = gym.make("trailersim/Tracking-v0", duration=1.0, render_mode="rgb_array")
    env.reset(seed=0)
    first = env.render()
    for _ in range(5):
        env.step(np.zeros(3, dtype=np.float32))
    img = env.render()
    assert img.dtype == np.uint8 and img.ndim == 3 and img.shape[2] == 3
    assert img.shape == first.shape and not np.array_equal(img, first)  # the bodies moved
    assert (img < 100).any(axis=2).mean() > 0.002  # dark pixels: outlines, wheels, text


def test_a_short_cross_entropy_search_improves_the_return_over_random_actions():
    """Smoke training: the cross-entropy method over a linear policy (numpy only, about 150
    episodes of 5 s, 1-2 s): its return is better than half that of uniform random actions."""
    sc = ts.Scenario.paper(duration=5.0, initial_error=(0.0, 0.0, 0.0, 0.0))
    env = trailersim.gym.TrackingEnv(sc, initial_noise=0.0)
    n_obs, n_act = env.observation_space.shape[0], env.action_space.shape[0]
    rng = np.random.default_rng(0)

    def episode_return(policy):
        rewards, _, _ = run_episode(env, policy, seed=0)
        return rewards.sum()

    env.action_space.seed(0)
    random_return = np.mean([episode_return(lambda x: env.action_space.sample())
                             for _ in range(10)])
    mean, std = np.zeros((n_act, n_obs + 1)), np.full((n_act, n_obs + 1), 0.3)
    for _ in range(6):
        pop = mean + std * rng.standard_normal((24, *mean.shape))
        returns = np.array([episode_return(lambda x, W=W: np.tanh(W[:, :-1] @ x + W[:, -1]))
                            for W in pop])
        elite = pop[np.argsort(returns)[-5:]]
        mean, std = elite.mean(axis=0), elite.std(axis=0) + 0.02
    learned = episode_return(lambda x: np.tanh(mean[:, :-1] @ x + mean[:, -1]))
    assert random_return < -2.0 and learned > 0.5 * random_return, (learned, random_return)


def test_policy_controller_bad_input():
    with pytest.raises(ts.SettingsError, match="policy = 3 is invalid"):
        ts.PolicyController(3)
    with pytest.raises(ts.SettingsError, match="output = 'force' is invalid"):
        ts.PolicyController(lambda x: x, output="force")
    for scale in ([1.0, 0.0, 1.0], [1.0, 2.0], "one"):
        pc = ts.PolicyController(lambda x: x[-3:], scale=scale)
        with pytest.raises(ts.SettingsError, match="scale = .* is invalid: give 3 finite"):
            pc.reset(ts.Scenario.paper(duration=1.0))


def test_the_bench_case_steps_the_fast_engine_100_plant_steps_per_environment_step():
    from trailersim.bench.suite import gym_steps

    r = gym_steps(n_steps=300, repeats=1)
    assert r["engine"] == "fast" and r["plant_steps_per_env_step"] == 100
    assert r["cpu_s_median"] > 0 and 0 < r["s_median"] < 60


@pytest.mark.parametrize("engine", ["fast", "reference"])
def test_a_jackknife_ends_the_episode_as_simulate_ends_the_run_and_costs_the_steps_left(engine):
    env = trailersim.gym.TrackingEnv(ts.Scenario.paper(duration=10.0), engine=engine)

    def spin(x):  # the hitch motor turned hard one way: the trailer folds
        return np.array([0.5, 0.0, 1.0])

    rewards, _, info = run_episode(env, spin, seed=0)
    assert info["status"] == "jackknifed" and info["failed"]
    assert info["remaining_steps"] == 100 - rewards.size > 0
    assert rewards[-1] < -env.failure_penalty + (1 + info["remaining_steps"]) * rewards[-2]
    res = ts.simulate(env.scenario, controller=env.policy_controller(spin))
    assert res.status == "jackknifed"
    ours = env.result()
    assert ours.status == "jackknifed" and ours.t.size == res.t.size
    np.testing.assert_allclose(ours.q, res.q, rtol=0, atol=1e-9)
    assert info["statistics"]["iae"]["er"] == pytest.approx(paper_indices(res)["iae"]["er"],
                                                             rel=1e-9)


def test_reaching_the_docking_goal_ends_the_episode_as_a_success():
    # a goal 2.5 cm ahead of the start (the straight line's reference at the run's end, 0.5 s)
    sc = ts.Scenario.paper(path=ts.paths.StraightLine(speed=0.05), duration=0.5,
                           initial_error=(0.0, 0.0, 0.0, 0.0))
    env = trailersim.gym.DockingEnv(sc, initial_noise=0.0)
    obs, _ = env.reset(seed=0)
    gap = obs["achieved_goal"][:2] - obs["desired_goal"][:2]
    assert np.hypot(*gap) == pytest.approx(0.025, abs=1e-6)
    obs, reward, terminated, truncated, info = env.step(np.zeros(3, dtype=np.float32))
    assert terminated and not truncated and info["is_success"] and info["status"] == "ok"
    assert info["statistics"]["length"] == 1
    assert reward == pytest.approx(env.compute_reward(obs["achieved_goal"],
                                                      obs["desired_goal"], info))


def _episode(env, actions, seed=0):
    """Replay ``actions`` (then zeros) to the episode's end: (return, status, the lowest reward
    of a step that did not fail)."""
    env.reset(seed=seed)
    total, i, lowest = 0.0, 0, 0.0
    while True:
        a = actions[i] if i < len(actions) else np.zeros(env.action_space.shape)
        _, r, term, trunc, info = env.step(a)
        total += r
        i += 1
        if not info["failed"]:
            lowest = min(lowest, r)
        if term or trunc:
            return total, info["status"], lowest


def test_failing_never_pays_against_any_way_of_surviving():
    """Adversarial action sequences on Tracking-v0: from the same state (the same prefix of
    actions), a continuation that jackknifes scores below every continuation that survives,
    however badly; and over the whole set, every failing episode below every surviving one."""
    env = trailersim.gym.TrackingEnv(ts.Scenario.paper(duration=10.0), initial_noise=0.0,
                                     randomize_seed=False)
    n = env.action_space.shape[0]
    rng = np.random.default_rng(3)
    steps = 100
    continuations = {
        "spin": [np.array([0.5, 0.0, 1.0])] * steps,  # the hitch motor hard over: it folds
        "zero": [np.zeros(n)] * steps,  # stop: the reference runs away
        "random": list(rng.uniform(-0.3, 0.3, (steps, n))),
        "bang": list(rng.choice([-0.15, 0.15], (steps, n))),
        "forward": [np.array([0.6, 0.0, 0.0])] * steps,
    }
    failing, surviving, lowest = [], [], 0.0
    for k in (0, 20, 50):
        prefix = list(rng.uniform(-0.2, 0.2, (k, n)))
        out = {name: _episode(env, prefix + c[: steps - k]) for name, c in continuations.items()}
        lowest = min([lowest] + [low for _, _, low in out.values()])
        fails = {name: r for name, (r, st, _) in out.items() if st != "ok"}
        lives = {name: r for name, (r, st, _) in out.items() if st == "ok"}
        assert "spin" in fails and len(lives) >= 3, out
        assert max(fails.values()) < min(lives.values()), (k, out)
        failing += fails.values()
        surviving += lives.values()
    assert max(failing) < min(surviving)
    # the bound is the worst a surviving step can cost: no step of these episodes exceeded it
    assert -lowest <= env.worst_step_cost


@pytest.mark.parametrize("args,field", [(["--minutes", "0"], "--minutes = 0.0"),
                                        (["--eval-seeds", "0"], "--eval-seeds = 0")])
def test_the_ppo_example_refuses_a_bad_budget_before_it_needs_pytorch(args, field):
    """examples/train_ppo.py (Stable-Baselines3, not installed by the test extra) checks its
    budget and evaluation size before it imports PyTorch: one line, exit 2."""
    r = subprocess.run([sys.executable, str(EXAMPLES / "train_ppo.py"), *args],
                       capture_output=True, text=True, timeout=120,
                       env={**os.environ, "MPLBACKEND": "Agg"})
    assert r.returncode == 2, r.stderr
    assert field in r.stderr.splitlines()[-1] and "Traceback" not in r.stderr
