"""Train PPO (Stable-Baselines3) on trailersim/Tracking-v0 within a wall-time budget, then compare
the learned policy with the feed-forward policy on held-out seeds.

    pip install 'trailersim[rl]'      # Stable-Baselines3, with PyTorch (some 2.5 GB on Linux)
    python examples/train_ppo.py [--minutes 30] [--steps N] [--duration 20] [--eval-seeds 20]

PPO with its defaults (``MlpPolicy``, seed 0) on two environments stepped in worker processes,
their observations and rewards normalised by ``VecNormalize`` as the Stable-Baselines3 docs advise
for unbounded observations (docs/gym.md); PyTorch on one thread, so that the two cores go to the
environments and the update in turn. Training stops when the budget is spent. The learning curve
(every rollout: steps, minutes, the mean return of the last episodes) goes to ``--curve``.

Evaluation: ``--eval-seeds`` episodes reset with seeds (10,000 on) that training never reset
with (PPO's ``seed=0`` resets its two environments with 0 and 1, their later episodes drawn from
those streams: the initial error and the disturbance's seed), each run
with the learned policy (deterministic, the observations normalised with the training's
statistics, frozen) and with the feed-forward policy (``a = u_r / velocity_bounds``: the
reference velocities, the last ``n_u`` entries of the observation, no feedback); the table gives
each one's status and IAE of ef and er (``info["statistics"]``), and the policy that wins on
each seed. Not run by the tests or CI (it needs PyTorch, and half an hour).
"""

from __future__ import annotations

import argparse
import csv
import time

import gymnasium as gym
import numpy as np

import trailersim.gym  # noqa: F401  (registers the environments)

ENV = "trailersim/Tracking-v0"
EVAL_SEED0 = 10_000  # the held-out reset seeds


def make_env(duration: float):
    return lambda: gym.make(ENV, duration=duration)


def episode(env, policy, seed: int) -> dict:
    obs, _ = env.reset(seed=seed)
    while True:
        obs, _, term, trunc, info = env.step(policy(obs))
        if term or trunc:
            stats = info["statistics"]
            return {"status": str(stats["status"]), "ef": stats["iae"]["ef"],
                    "er": stats["iae"]["er"], "return": stats["return"]}


def draw_curve(rows: list[dict], path: str, minutes: float) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    done = [r for r in rows if r["mean_return"] != ""]
    fig, ax = plt.subplots(figsize=(6.4, 3.2), layout="constrained")
    ax.plot([r["steps"] for r in done], [r["mean_return"] for r in done])
    ax.set_xlabel("environment steps")
    ax.set_ylabel("mean episode return")
    ax.set_title(f"PPO on {ENV} ({minutes:g} min budget)")
    ax.grid(alpha=0.3)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=30.0, help="training budget [min]")
    ap.add_argument("--steps", type=int, default=None,
                    help="stop after this many environment steps instead (the same seed and "
                         "steps, the same policy; the budget still bounds the time)")
    ap.add_argument("--duration", type=float, default=20.0, help="episode length [s]")
    ap.add_argument("--eval-seeds", type=int, default=20)
    ap.add_argument("--curve", default="ppo_curve.csv", help="learning curve (CSV)")
    ap.add_argument("--figure", default=None, help="also draw the learning curve (PNG)")
    ap.add_argument("--save", default=None, help="also save the model (zip) and its statistics")
    args = ap.parse_args()
    if not 0 < args.minutes <= 600:
        ap.error(f"--minutes = {args.minutes} is invalid: give 0 < minutes <= 600")
    if args.steps is not None and not 1 <= args.steps <= 10**8:
        ap.error(f"--steps = {args.steps} is invalid: give 1 to 100,000,000")
    if not 1 <= args.eval_seeds <= 1000:
        ap.error(f"--eval-seeds = {args.eval_seeds} is invalid: give 1 to 1000")

    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.vec_env import SubprocVecEnv, VecMonitor, VecNormalize

    torch.set_num_threads(1)
    venv = VecNormalize(VecMonitor(SubprocVecEnv([make_env(args.duration)] * 2)),
                        norm_obs=True, norm_reward=True)
    model = PPO("MlpPolicy", venv, seed=0, device="cpu", verbose=0)
    budget = 60.0 * args.minutes
    t0 = time.perf_counter()
    rows: list[dict] = []

    class Budget(BaseCallback):
        def _on_step(self) -> bool:
            return time.perf_counter() - t0 < budget

        def _on_rollout_end(self) -> None:
            returns = [e["r"] for e in self.model.ep_info_buffer]
            rows.append({"steps": self.num_timesteps,
                         "minutes": round((time.perf_counter() - t0) / 60.0, 2),
                         "mean_return": round(float(np.mean(returns)), 3) if returns else ""})
            print(f"{rows[-1]['minutes']:6.1f} min  {self.num_timesteps:8d} steps  "
                  f"mean return of the last episodes {rows[-1]['mean_return']}", flush=True)

    model.learn(total_timesteps=args.steps or 10**9, callback=Budget())
    trained = time.perf_counter() - t0
    steps = model.num_timesteps
    with open(args.curve, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=["steps", "minutes", "mean_return"])
        w.writeheader()
        w.writerows(rows)
    if args.figure:
        draw_curve(rows, args.figure, args.minutes)
    if args.save:
        model.save(args.save)
        venv.save(args.save + ".vecnormalize.pkl")
    print(f"trained {steps} environment steps in {trained / 60:.1f} min "
          f"({steps / trained:.0f} steps/s); curve in {args.curve}")
    venv.training = False  # the statistics frozen for the evaluation

    def learned(obs):
        action, _ = model.predict(venv.normalize_obs(obs[None, :]), deterministic=True)
        return action[0]

    env = gym.make(ENV, duration=args.duration)
    n_u = env.action_space.shape[0]

    def feed_forward(obs):  # the reference velocities over the bounds, no feedback
        return np.clip(obs[-n_u:], -1.0, 1.0)

    print(f"\n{'seed':>6s} {'policy':>13s} {'status':>10s} {'IAE ef':>9s} {'IAE er':>9s}")
    wins = {"ef": 0, "er": 0}
    totals = {"ppo": {"ef": [], "er": []}, "ff": {"ef": [], "er": []}}
    for seed in range(EVAL_SEED0, EVAL_SEED0 + args.eval_seeds):
        ff, ppo = episode(env, feed_forward, seed), episode(env, learned, seed)
        for name, r in (("feed-forward", ff), ("PPO", ppo)):
            print(f"{seed:6d} {name:>13s} {r['status']:>10s} {r['ef']:9.3f} {r['er']:9.3f}")
        for k in wins:
            wins[k] += ppo[k] < ff[k] and ppo["status"] == "ok"
            totals["ppo"][k].append(ppo[k])
            totals["ff"][k].append(ff[k])
    n = args.eval_seeds
    print(f"\nmean over {n} held-out seeds: feed-forward ef {np.mean(totals['ff']['ef']):.3f}, "
          f"er {np.mean(totals['ff']['er']):.3f}; PPO ef {np.mean(totals['ppo']['ef']):.3f}, "
          f"er {np.mean(totals['ppo']['er']):.3f}")
    print(f"PPO lower (and ok) on {wins['ef']} of {n} seeds in ef, {wins['er']} of {n} in er")


if __name__ == "__main__":
    main()
