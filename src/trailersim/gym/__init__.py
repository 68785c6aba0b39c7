"""Gymnasium environments of trailersim (``pip install 'trailersim[gym]'``; docs/gym.md).

Importing this package registers

- ``trailersim/Tracking-v0`` (:class:`TrackingEnv`): follow a scenario's path with the tractor
  and the trailer point; reward from the paper's error indices (eq. 48) and the effort;
- ``trailersim/Docking-v0`` (:class:`DockingEnv`): bring the trailer point to a goal pose, a
  goal-conditioned dict observation with ``compute_reward`` (as highway-env's ``parking-v0``).

Both are built from any scenario (``gymnasium.make("trailersim/Tracking-v0", scenario=...)``, a
:class:`~trailersim.Scenario` or a scenario file): vehicle, path, disturbance, faults. The action
is the desired velocities, tracked by the paper's sliding-mode torque layer, or
(``action="torque"``) the torques. Importing :mod:`trailersim` itself never imports gymnasium.

Examples
--------
>>> import gymnasium, trailersim.gym
>>> env = gymnasium.make("trailersim/Tracking-v0", duration=1.0)
>>> obs, info = env.reset(seed=0)
>>> obs.shape, env.action_space.shape
((10,), (3,))
"""

from __future__ import annotations

import gymnasium

from trailersim.gym.core import TrailerEnv
from trailersim.gym.tasks import DockingEnv, TrackingEnv, docking_scenario

__all__ = ["TrailerEnv", "TrackingEnv", "DockingEnv", "docking_scenario", "ENV_IDS"]

#: The registered environments.
ENV_IDS = ("trailersim/Tracking-v0", "trailersim/Docking-v0")



def _statistics(entry_point: str) -> tuple:
    """The episode statistics (``info["episode"]``: return ``r``, length ``l``, time ``t``)
    every environment made by ``gymnasium.make`` records, outermost."""
    from gymnasium.envs.registration import WrapperSpec

    return (WrapperSpec(name="RecordEpisodeStatistics", entry_point=entry_point,
                        kwargs={"buffer_length": 100, "stats_key": "episode"}),)


for _id, _cls, _wrapper in zip(
        ENV_IDS, ("TrackingEnv", "DockingEnv"),
        ("gymnasium.wrappers:RecordEpisodeStatistics",
         "trailersim.gym.wrappers:GoalEpisodeStatistics")):
    if _id not in gymnasium.registry:
        gymnasium.register(id=_id, entry_point=f"trailersim.gym.tasks:{_cls}",
                           additional_wrappers=_statistics(_wrapper))
