"""Point-to-point position control (the paper's Experiment 2): bring each ball to its goal.

Reward per step: ``dense`` -distance to goal (pixel); ``sparse`` -1 until within success_radius.
Success: within ``success_radius`` (0.5 pixel) of the goal.
"""

from __future__ import annotations

import numpy as np

from ..config import check_number
from .base import Task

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

    def draw_batch(self, draw, options=None):
        options = self._check_options(options)
        start = self._option_points(options, "start", self.start)
        goal = self._option_points(options, "goal", self.goal)
        if start is not None and goal is None:
            for i, s in enumerate(start):
                self._check_goal_reachable(s, f"start {s.tolist()} of ball {i}")
        k, far = draw.k, self.min_start_goal_distance
        if start is None:
            # with no goal given, each start leaves room for a goal far enough from it
            room = None if goal is not None else (lambda i, q, worlds: self._far_corners(q) >= far)
            starts = self._sample_points_batch(
                draw, self.n_agents, self.margin, self.obstacles, self.obstacle_gap, room
            )
        else:
            starts = np.broadcast_to(start, (k, *start.shape)).copy()
        if goal is None:
            avoid = np.concatenate([np.broadcast_to(self.obstacles, (k, *self.obstacles.shape)), starts], axis=1)

            def far_from_start(i, q, worlds):  # each goal far enough from its own start to make a task
                return np.linalg.norm(q - starts[worlds, i, None, :], axis=-1) >= far

            goals = self._sample_points_batch(
                draw, self.n_agents, self.margin, avoid, max(self.obstacle_gap, 1.0), far_from_start,
                "lower task_params.min_start_goal_distance, obstacle_gap or margin",
            )  # fmt: skip
        else:
            goals = np.broadcast_to(goal, (k, *goal.shape)).copy()
        return starts, {"goals": goals}

    def _far_corners(self, q: np.ndarray) -> np.ndarray:
        """Distance (pixel) from each point q (..., 2) to the farthest corner of the sampling area."""
        m = self.margin
        dx = np.maximum(np.abs(q[..., 0] - m), np.abs(q[..., 0] - (self.rows - m)))
        dy = np.maximum(np.abs(q[..., 1] - m), np.abs(q[..., 1] - (self.cols - m)))
        return np.hypot(dx, dy)

    def _check_goal_reachable(self, q: np.ndarray, what: str) -> None:
        if float(self._far_corners(q)) < self.min_start_goal_distance:
            raise ValueError(
                f"no goal can be drawn task_params.min_start_goal_distance = {self.min_start_goal_distance:g} "
                f"pixel from {what} (the farthest is {float(self._far_corners(q)):.3g}); give a goal or lower it"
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
