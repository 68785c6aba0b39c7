"""The wrapper ``gymnasium.make`` puts around the trailersim environments (outermost, after
gymnasium's own): episode statistics in ``info["episode"]``, and for the goal-conditioned task
its ``compute_reward`` reachable on the made environment, where Stable-Baselines3's
``check_env`` and goal-conditioned code look for it (gymnasium's wrappers do not forward it).
"""

from __future__ import annotations

from gymnasium.wrappers import RecordEpisodeStatistics

__all__ = ["GoalEpisodeStatistics"]


class GoalEpisodeStatistics(RecordEpisodeStatistics):
    """:class:`gymnasium.wrappers.RecordEpisodeStatistics` that also offers the wrapped goal
    environment's ``compute_reward(achieved_goal, desired_goal, info)`` (vectorised, as the
    environment's own)."""

    def compute_reward(self, achieved_goal, desired_goal, info):
        return self.env.unwrapped.compute_reward(achieved_goal, desired_goal, info)
