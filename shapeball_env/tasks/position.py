"""Point-to-point position control (the paper's Experiment 2): bring each ball to its goal.

Reward per step: ``dense`` -distance to goal (pixel); ``sparse`` -1 until within success_radius.
Success: within ``success_radius`` (0.5 pixel) of the goal.
"""

from __future__ import annotations

import numpy as np

from ..config import check_number
from .base import MAX_DRAWS, Task

PAPER_START = (2.0, 8.0)
PAPER_GOAL = (8.0, 2.0)


class PositionTask(Task):
    name = "position"
    goal_conditioned = True

    option_keys = ("start", "goal")

    def __init__(
        self,
        rows=10,
        cols=10,
        n_agents=1,
        obstacles=(),
        start=None,
        goal=None,
        margin=1.0,
        min_start_goal_distance=3.0,
        obstacle_gap=1.5,
        success_radius=0.5,
        reward_type="dense",
    ):
        super().__init__(rows, cols, n_agents, obstacles)
        if reward_type not in ("dense", "sparse"):
            raise ValueError(f"task_params.reward_type must be 'dense' or 'sparse', got {reward_type!r}")
        self.success_radius = check_number("task_params.success_radius", success_radius, 0, low_open=True)
        self.margin = self._check_margin(margin)
        self.obstacle_gap = check_number("task_params.obstacle_gap", obstacle_gap, 0)
        d = check_number("task_params.min_start_goal_distance", min_start_goal_distance, 0)
        diagonal = float(np.hypot(rows - 2 * self.margin, cols - 2 * self.margin))
        if d >= diagonal:
            raise ValueError(
                f"task_params.min_start_goal_distance must be below {diagonal:.3g} pixel (the diagonal of "
                f"the {rows} x {cols} surface less the {self.margin:g} pixel margin), got {d:g}"
            )
        self.min_start_goal_distance, self.reward_type = d, reward_type
        self.start = self._option_points(None, "start", start)
        self.goal = self._option_points(None, "goal", goal)
        self._check_placeable(n_agents, self.margin, self.obstacles, self.obstacle_gap, "starts")
        self._check_placeable(
            2 * n_agents, self.margin, self.obstacles, max(self.obstacle_gap, 1.0), "starts and goals"
        )

    def episode_shapes(self):
        return {"goals": (self.n_agents, 2)}

    def draw(self, rng, options=None):
        options = self._check_options(options)
        start = self._option_points(options, "start", self.start)
        goal = self._option_points(options, "goal", self.goal)
        if start is not None and goal is None:
            for i, s in enumerate(start):
                self._check_goal_reachable(s, f"start {s.tolist()} of ball {i}")
        for _ in range(MAX_DRAWS):
            s = (
                start
                if start is not None
                else self._sample_points(rng, self.n_agents, self.margin, self.obstacles, self.obstacle_gap)
            )
            if (
                start is not None
                or goal is not None
                or all(self._far_corner(q) >= self.min_start_goal_distance for q in s)
            ):
                break
        start = s
        if goal is None:
            avoid = np.concatenate([self.obstacles, start])
            goal = self._sample_points(rng, self.n_agents, self.margin, avoid, max(self.obstacle_gap, 1.0))
            # keep each goal far enough from its own start to make the episode a task
            for i in range(self.n_agents):
                for _ in range(MAX_DRAWS):
                    if np.linalg.norm(goal[i] - start[i]) >= self.min_start_goal_distance:
                        break
                    goal[i] = self._sample_points(
                        rng, 1, self.margin, np.concatenate([avoid, np.delete(goal, i, 0)]), max(self.obstacle_gap, 1.0)
                    )[0]
                else:
                    raise ValueError(
                        f"no goal at least task_params.min_start_goal_distance = "
                        f"{self.min_start_goal_distance:g} pixel from start {start[i].tolist()} in "
                        f"{MAX_DRAWS} draws; lower it"
                    )
        return start, {"goals": goal}

    def _far_corner(self, q: np.ndarray) -> float:
        """Distance (pixel) from q to the farthest corner of the sampling area."""
        m = self.margin
        xs, ys = (m, self.rows - m), (m, self.cols - m)
        return max(float(np.hypot(x - q[0], y - q[1])) for x in xs for y in ys)

    def _check_goal_reachable(self, q: np.ndarray, what: str) -> None:
        if self._far_corner(q) < self.min_start_goal_distance:
            raise ValueError(
                f"no goal can be drawn task_params.min_start_goal_distance = {self.min_start_goal_distance:g} "
                f"pixel from {what} (the farthest is {self._far_corner(q):.3g}); give a goal or lower it"
            )

    @staticmethod
    def distance(episode, positions) -> np.ndarray:
        """(B, n) distance (pixel) of each ball to its goal."""
        return np.linalg.norm(positions - episode["goals"], axis=-1)

    def reward(self, episode, positions, velocities):
        return self.goal_reward(positions, episode["goals"])

    def goal_reward(self, achieved, desired) -> np.ndarray:
        """Vectorised reward over leading dimensions (``compute_reward`` for HER relabelling)."""
        return goal_reward(achieved, desired, self.reward_type, self.success_radius)

    def success(self, episode, positions, velocities):
        return self.distance(episode, positions) < self.success_radius

    def metrics(self, episode, positions, velocities):
        out = {"distance_to_goal": self.distance(episode, positions)}
        if len(self.obstacles):
            gaps = np.linalg.norm(positions[..., None, :] - self.obstacles, axis=-1)
            out["obstacle_clearance"] = gaps.min(axis=-1)
        return out

    def metadata(self, episode=None):
        return {**super().metadata(episode), "success_radius": self._plain(self.success_radius)}


def goal_reward(achieved, desired, reward_type: str, success_radius: float) -> np.ndarray:
    """Vectorised goal reward over leading dimensions (also used by ``compute_reward`` for HER)."""
    d = np.linalg.norm(np.asarray(achieved) - np.asarray(desired), axis=-1)
    if reward_type == "sparse":
        return -(d >= success_radius).astype(np.float64)
    return -d
