"""Train a linear policy on trailersim/Tracking-v0 with the cross-entropy method (numpy only),
then run it through ``simulate`` beside the paper's controller.

    pip install 'trailersim[gym]'
    python examples/gym_cem.py [--iterations 10] [--duration 20]

The policy maps the tracking observation (the posture error of eq. 17, the measured and the
reference velocities, docs/gym.md) through ``tanh(W x + b)`` to the desired velocities, tracked
by the paper's sliding-mode layer. Stable-Baselines3 (PPO, SAC) trains on the same environment;
this example needs nothing beyond NumPy.
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np

import trailersim as ts
import trailersim.gym  # noqa: F401  (registers the environments)
from trailersim.analysis.metrics import paper_indices

STEPS = [0]  # environment steps taken


def episode_return(env, policy, seed: int = 0) -> float:
    obs, _ = env.reset(seed=seed)
    total = 0.0
    while True:
        obs, r, term, trunc, _ = env.step(policy(obs))
        total += r
        STEPS[0] += 1
        if term or trunc:
            return total


def linear(W):
    return lambda x: np.tanh(W[:, :-1] @ x + W[:, -1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--iterations", type=int, default=15)
    ap.add_argument("--duration", type=float, default=20.0, help="training episode length [s]")
    ap.add_argument("--population", type=int, default=24)
    ap.add_argument("--std", type=float, default=0.1, help="initial spread of the weights")
    args = ap.parse_args()

    env = gym.make("trailersim/Tracking-v0", duration=args.duration, initial_noise=0.0)
    n_obs, n_act = env.observation_space.shape[0], env.action_space.shape[0]
    rng = np.random.default_rng(0)
    env.action_space.seed(0)
    rand = np.mean([episode_return(env, lambda x: env.action_space.sample()) for _ in range(10)])
    print(f"random actions: return {rand:9.3f} (mean of 10 episodes of {args.duration:g} s)")
    # start from the feed-forward policy (a = u_r / bound: the reference velocities, the last
    # n_u entries of the observation) and search the feedback around it
    mean, std = np.zeros((n_act, n_obs + 1)), np.full((n_act, n_obs + 1), args.std)
    mean[:, n_obs - n_act: n_obs] = np.eye(n_act)
    t0, steps0 = time.perf_counter(), STEPS[0]
    for it in range(args.iterations):
        pop = mean + std * rng.standard_normal((args.population, *mean.shape))
        returns = np.array([episode_return(env, linear(W)) for W in pop])
        elite = pop[np.argsort(returns)[-5:]]
        mean, std = elite.mean(axis=0), elite.std(axis=0) + 0.02
        print(f"iteration {it + 1:2d}: best {returns.max():9.3f}, "
              f"mean policy {episode_return(env, linear(mean)):9.3f}")
    print(f"trained in {time.perf_counter() - t0:.1f} s ({STEPS[0] - steps0} environment steps)")

    # the learned policy as a controller, on the paper's scenario (80 s, the paper's initial
    # error), beside the paper's MPC + SMC
    paper_env = gym.make("trailersim/Tracking-v0", initial_noise=0.0, randomize_seed=False)
    sc = ts.Scenario.paper()
    learned = ts.simulate(sc, controller=paper_env.unwrapped.policy_controller(linear(mean)))
    paper = ts.simulate(sc)
    print(f"\n{'controller':24s} {'status':>8s} {'ef (IAE)':>9s} {'er (IAE)':>9s}")
    for name, res in (("paper (MPC + SMC)", paper), ("CEM linear policy + SMC", learned)):
        iae = paper_indices(res)["iae"]
        print(f"{name:24s} {res.status:>8s} {iae['ef']:9.2f} {iae['er']:9.2f}")


if __name__ == "__main__":
    main()
