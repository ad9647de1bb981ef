"""What a task is: starts, goals, rewards, success and termination as functions of ball state.

Tasks know nothing of PyBullet or serial ports; one task serves the single-ball env, the multi-ball
envs and the hardware. Positions in pixels, velocities in pixel/s, time in seconds.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any, Mapping

import numpy as np


class Task(ABC):
    """A task over ``n_agents`` controlled balls and fixed ``obstacles`` (k, 2) pixel.

    ``goal_conditioned`` tasks expose ``goals`` (n_agents, 2) pixel after ``reset``; field tasks
    expose ``desired_velocity``. ``lost_is_failure`` says whether a ball leaving the surface is a
    failure (penalised) or the natural end of the episode (a ball crossing a uniform field).
    """

    name: str = "task"
    goal_conditioned: bool = False
    lost_is_failure: bool = True

    def __init__(self, rows: int = 10, cols: int = 10, n_agents: int = 1, obstacles=()):
        self.rows, self.cols, self.n_agents = rows, cols, n_agents
        self.obstacles = np.asarray(obstacles, dtype=float).reshape(-1, 2)
        self.goals: np.ndarray | None = None

    @abstractmethod
    def reset(self, rng: np.random.Generator, options: Mapping[str, Any] | None = None) -> np.ndarray:
        """Draw this episode's parameters and return the agents' start positions (n_agents, 2)."""

    @abstractmethod
    def reward(self, positions: np.ndarray, velocities: np.ndarray) -> np.ndarray:
        """(n_agents,) reward of each agent for the state after a step (before any loss penalty)."""

    def success(self, positions: np.ndarray, velocities: np.ndarray) -> np.ndarray | None:
        """(n_agents,) bool, or None where the task has no notion of success."""
        return None

    def desired_velocity(self, positions: np.ndarray) -> np.ndarray | None:
        """The task's desired velocity (n_agents, 2) at ``positions``, or None."""
        return None

    def max_desired_speed(self) -> float:
        """Upper bound of |desired_velocity| over the surface and 2 pixel beyond it (pixel/s)."""
        return 0.0

    def metrics(self, positions: np.ndarray, velocities: np.ndarray) -> dict[str, Any]:
        """Task-specific numbers for ``info`` (e.g. distance to goal, clearance, orbit radius)."""
        return {}

    # -- helpers shared by tasks --
    def _option_points(self, options, key, default) -> np.ndarray | None:
        value = (options or {}).get(key, default)
        if value is None:
            return None
        pts = np.asarray(value, dtype=float).reshape(-1, 2)
        if pts.shape[0] != self.n_agents:
            raise ValueError(f"option {key!r} needs {self.n_agents} point(s), got {pts.shape[0]}")
        self._check_inside(pts, key)
        return pts

    def _check_inside(self, pts: np.ndarray, what: str) -> None:
        if not np.all(np.isfinite(pts)) or np.any(pts < 0) or np.any(pts[:, 0] > self.rows) or np.any(pts[:, 1] > self.cols):
            raise ValueError(f"{what} must lie on the surface [0, {self.rows}] x [0, {self.cols}] pixel, got {pts.tolist()}")

    def _sample_points(self, rng: np.random.Generator, n: int, margin: float, avoid: np.ndarray, min_gap: float) -> np.ndarray:
        """n points uniform in the surface less ``margin``, each >= min_gap from ``avoid`` and each other."""
        pts: list[np.ndarray] = []
        for _ in range(10000):
            q = rng.uniform([margin, margin], [self.rows - margin, self.cols - margin])
            others = np.concatenate([avoid.reshape(-1, 2), np.array(pts).reshape(-1, 2)])
            if len(others) == 0 or np.min(np.linalg.norm(others - q, axis=1)) >= min_gap:
                pts.append(q)
                if len(pts) == n:
                    return np.array(pts)
        raise RuntimeError("could not place points with the requested gaps; lower min_gap or margin")
