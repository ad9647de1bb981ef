"""What a task is: starts, goals, rewards, success and termination as functions of ball state.

Tasks know nothing of PyBullet or serial ports; one task serves the single-ball env, the multi-ball
envs and the hardware. Positions in pixels, velocities in pixel/s, time in seconds.
"""

from __future__ import annotations

import warnings
from abc import ABC, abstractmethod
from collections.abc import Mapping
from typing import Any

import numpy as np

from ..config import check_number

MAX_DRAWS = 10000  # random draws any sampling loop may take before it gives up with a clear error


class Task(ABC):
    """A task over ``n_agents`` controlled balls and fixed ``obstacles`` (k, 2) pixel.

    A task object holds only its fixed parameters. ``draw`` returns an episode's start positions and
    its per-episode parameters (``episode``: arrays named in ``episode_shapes``, e.g. ``goals``
    (n_agents, 2) pixel); the batch core keeps them for B worlds in arrays with a leading B, and
    every scoring method is a pure function of them and the balls' state (B, n_agents, 2).
    ``goal_conditioned`` tasks have ``goals``; field tasks a ``desired_velocity``. ``lost_is_failure``
    says whether a ball leaving the surface is a failure (penalised) or the natural end of the
    episode (a ball crossing a uniform field). ``option_keys`` are the ``draw`` options the task
    accepts; ``draw`` validates every option before it draws anything.
    """

    name: str = "task"
    goal_conditioned: bool = False
    lost_is_failure: bool = True
    option_keys: tuple[str, ...] = ("start",)

    def __init__(self, rows: int = 10, cols: int = 10, n_agents: int = 1, obstacles=()):
        self.rows, self.cols, self.n_agents = rows, cols, n_agents
        self.obstacles = self._points(obstacles, "task_params.obstacles")
        self._check_inside(self.obstacles, "task_params.obstacles")

    def episode_shapes(self) -> dict[str, tuple[int, ...]]:
        """Name -> shape (without the leading B) of each per-episode parameter ``draw`` returns."""
        return {}

    @abstractmethod
    def draw(
        self, rng: np.random.Generator, options: Mapping[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """One episode: the agents' start positions (n_agents, 2) pixel and its parameters."""

    @abstractmethod
    def reward(self, episode: Mapping[str, np.ndarray], positions: np.ndarray, velocities: np.ndarray) -> np.ndarray:
        """(B, n_agents) reward of each agent for the state after a step (before any loss penalty);
        positions (B, n_agents, 2) pixel, velocities (B, n_agents, 2) pixel/s."""

    def success(self, episode, positions: np.ndarray, velocities: np.ndarray) -> np.ndarray | None:
        """(B, n_agents) bool, or None where the task has no notion of success."""
        return None

    def desired_velocity(self, episode, positions: np.ndarray) -> np.ndarray | None:
        """The task's desired velocity (B, n_agents, 2) pixel/s at ``positions``, or None."""
        return None

    def max_desired_speed(self) -> float:
        """Upper bound of |desired_velocity| over the surface and 2 pixel beyond it (pixel/s)."""
        return 0.0

    def metrics(self, episode, positions: np.ndarray, velocities: np.ndarray) -> dict[str, np.ndarray]:
        """Task-specific numbers for ``info``, each with a leading B (distance to goal, clearance, ...)."""
        return {}

    # -- helpers shared by tasks --
    def _check_options(self, options) -> Mapping[str, Any]:
        """``options`` as a mapping (ValueError otherwise); unknown keys are ignored with a warning (API
        checkers such as PettingZoo's pass made-up options)."""
        if options is None:
            return {}
        if not isinstance(options, Mapping):
            raise ValueError(
                f"reset options must be a dict (keys {list(self.option_keys)}), got {type(options).__name__}"
            )
        unknown = sorted(set(options) - set(self.option_keys), key=str)
        if unknown:
            warnings.warn(
                f"ignoring unknown reset option(s) {unknown} for task {self.name!r}; valid: {list(self.option_keys)}",
                stacklevel=5,
            )
        return options

    def _option_points(self, options, key, default) -> np.ndarray | None:
        """Option (or parameter default) ``key``: n_agents points on the surface, or None."""
        value = options.get(key, default) if options else default
        if value is None:
            return None
        what = f"options[{key!r}]" if options and key in options else f"task_params.{key}"
        pts = self._points(value, what)
        if pts.shape[0] != self.n_agents:
            raise ValueError(f"{what} needs {self.n_agents} point(s), got {pts.shape[0]}")
        self._check_inside(pts, what)
        return pts

    @staticmethod
    def _points(value, what: str) -> np.ndarray:
        """(k, 2) float points from ``value``; ValueError naming ``what`` if it is not numbers in pairs."""
        try:
            pts = np.asarray(value, dtype=float)
        except (TypeError, ValueError):
            raise ValueError(f"{what} must be (x, y) points in pixel, got {value!r}") from None
        if pts.size % 2:
            raise ValueError(f"{what} must be (x, y) points in pixel, got {value!r}")
        return pts.reshape(-1, 2)

    def _check_inside(self, pts: np.ndarray, what: str) -> None:
        if (
            not np.all(np.isfinite(pts))
            or np.any(pts < 0)
            or np.any(pts[:, 0] > self.rows)
            or np.any(pts[:, 1] > self.cols)
        ):
            raise ValueError(
                f"{what} must lie on the surface [0, {self.rows}] x [0, {self.cols}] pixel, got {pts.tolist()}"
            )

    def _sample_points(
        self, rng: np.random.Generator, n: int, margin: float, avoid: np.ndarray, min_gap: float
    ) -> np.ndarray:
        """n points uniform in the surface less ``margin``, each >= min_gap from ``avoid`` and each other."""
        pts: list[np.ndarray] = []
        for _ in range(MAX_DRAWS):
            q = rng.uniform([margin, margin], [self.rows - margin, self.cols - margin])
            others = np.concatenate([avoid.reshape(-1, 2), np.array(pts).reshape(-1, 2)])
            if len(others) == 0 or np.min(np.linalg.norm(others - q, axis=1)) >= min_gap:
                pts.append(q)
                if len(pts) == n:
                    return np.array(pts)
        raise ValueError(
            f"could not place {n} point(s) {min_gap:g} pixel apart and from {len(avoid)} other(s) in "
            f"{MAX_DRAWS} draws; lower task_params.obstacle_gap or margin"
        )

    def _check_placeable(self, n: int, margin: float, avoid: np.ndarray, min_gap: float, what: str) -> None:
        """ValueError unless n points >= min_gap apart and from ``avoid`` fit in the surface less
        ``margin`` (greedy on a 0.05 pixel grid: what random placement can find in practice)."""
        xs = np.arange(margin, self.rows - margin + 1e-9, 0.05)
        ys = np.arange(margin, self.cols - margin + 1e-9, 0.05)
        grid = np.stack(np.meshgrid(xs, ys, indexing="ij"), axis=-1).reshape(-1, 2)
        free = np.ones(len(grid), bool)
        for q in avoid.reshape(-1, 2):
            free &= np.linalg.norm(grid - q, axis=1) >= min_gap
        for _ in range(n):
            if not free.any():
                raise ValueError(
                    f"{what}: {n} point(s) {min_gap:g} pixel apart (and from the {len(avoid)} "
                    f"obstacle(s)) do not fit in the {self.rows} x {self.cols} surface less a "
                    f"{margin:g} pixel margin"
                )
            q = grid[np.argmax(free)]
            free &= np.linalg.norm(grid - q, axis=1) >= min_gap

    def _check_margin(self, margin, name: str = "task_params.margin") -> float:
        """A margin from the edges (pixel) that leaves some of the surface."""
        return check_number(name, margin, 0, 0.5 * min(self.rows, self.cols) - 1e-6)
