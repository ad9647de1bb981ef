"""Position control around static obstacle balls (the paper's multi-agent Experiment 2, Fig. 2c).

The same goal reward as ``PositionTask`` minus ``collision_penalty`` for each step the ball is
closer than ``clearance_px`` (1 pixel) to an obstacle. Default obstacle: one ball at (5, 5).
"""

from __future__ import annotations

import numpy as np

from ..config import check_number
from .position import PositionTask


class ObstacleTask(PositionTask):
    name = "obstacle"

    def __init__(
        self, rows=10, cols=10, n_agents=1, obstacles=((5.0, 5.0),), clearance_px=1.0, collision_penalty=1.0, **kwargs
    ):
        if len(obstacles) == 0:
            raise ValueError("ObstacleTask needs at least one obstacle")
        super().__init__(rows, cols, n_agents, obstacles, **kwargs)
        self.clearance_px = check_number("task_params.clearance_px", clearance_px, 0)
        self.collision_penalty = check_number("task_params.collision_penalty", collision_penalty, 0)

    def metadata(self, episode=None):
        return {**super().metadata(episode), "clearance_px": self._plain(self.clearance_px)}

    def goal_reward(self, achieved, desired):
        achieved = np.asarray(achieved, dtype=np.float64)
        gaps = np.linalg.norm(achieved[..., None, :] - self.obstacles, axis=-1).min(axis=-1)
        return super().goal_reward(achieved, desired) - self.collision_penalty * (gaps < self.clearance_px)
