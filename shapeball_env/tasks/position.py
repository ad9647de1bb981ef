"""Point-to-point position control (the paper's Experiment 2): bring each ball to its goal.

Reward per step: ``dense`` -distance to goal (pixel); ``sparse`` -1 until within success_radius.
Success: within ``success_radius`` (0.5 pixel) of the goal.
"""

from __future__ import annotations

import numpy as np

from .base import Task

PAPER_START = (2.0, 8.0)
PAPER_GOAL = (8.0, 2.0)


class PositionTask(Task):
    name = "position"
    goal_conditioned = True

    def __init__(self, rows=10, cols=10, n_agents=1, obstacles=(), start=None, goal=None, margin=1.0,
                 min_start_goal_distance=3.0, obstacle_gap=1.5, success_radius=0.5, reward_type="dense"):
        super().__init__(rows, cols, n_agents, obstacles)
        if reward_type not in ("dense", "sparse"):
            raise ValueError(f"reward_type must be 'dense' or 'sparse', got {reward_type!r}")
        if success_radius <= 0 or margin < 0:
            raise ValueError("success_radius must be > 0 and margin >= 0")
        self.start, self.goal = start, goal
        self.margin, self.min_start_goal_distance = margin, min_start_goal_distance
        self.obstacle_gap, self.success_radius, self.reward_type = obstacle_gap, success_radius, reward_type

    def reset(self, rng, options=None):
        start = self._option_points(options, "start", self.start)
        goal = self._option_points(options, "goal", self.goal)
        if start is None:
            start = self._sample_points(rng, self.n_agents, self.margin, self.obstacles, self.obstacle_gap)
        if goal is None:
            avoid = np.concatenate([self.obstacles, start])
            goal = self._sample_points(rng, self.n_agents, self.margin, avoid, max(self.obstacle_gap, 1.0))
            # keep each goal far enough from its own start to make the episode a task
            for i in range(self.n_agents):
                while np.linalg.norm(goal[i] - start[i]) < self.min_start_goal_distance:
                    goal[i] = self._sample_points(rng, 1, self.margin, np.concatenate([avoid, np.delete(goal, i, 0)]),
                                                  max(self.obstacle_gap, 1.0))[0]
        self.goals = goal
        return start

    def distance(self, positions):
        return np.linalg.norm(positions - self.goals, axis=-1)

    def reward(self, positions, velocities):
        return self.goal_reward(positions, self.goals)

    def goal_reward(self, achieved, desired) -> np.ndarray:
        """Vectorised reward over leading dimensions (``compute_reward`` for HER relabelling)."""
        return goal_reward(achieved, desired, self.reward_type, self.success_radius)

    def success(self, positions, velocities):
        return self.distance(positions) < self.success_radius

    def metrics(self, positions, velocities):
        out = {"distance_to_goal": self.distance(positions)}
        if len(self.obstacles):
            gaps = np.linalg.norm(positions[:, None, :] - self.obstacles[None, :, :], axis=-1)
            out["obstacle_clearance"] = gaps.min(axis=1)
        return out


def goal_reward(achieved, desired, reward_type: str, success_radius: float) -> np.ndarray:
    """Vectorised goal reward over leading dimensions (also used by ``compute_reward`` for HER)."""
    d = np.linalg.norm(np.asarray(achieved) - np.asarray(desired), axis=-1)
    if reward_type == "sparse":
        return -(d >= success_radius).astype(np.float64)
    return -d
