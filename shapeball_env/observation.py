"""The one observation layout of every shapeball env, used by the envs, the APF policies and the agents.

Vector (float32), in this order (``ObservationSpec.fields``):
  ``balls``: for each controlled ball i = 0..n-1 its position x, y (pixel) and velocity vx, vy (pixel/s);
  ``goals`` or ``desired``: for each ball its goal x, y (pixel; goal tasks with several balls) or the
  task's desired velocity at the ball (pixel/s; field tasks), where the task has one;
  ``obstacles``: the static obstacles' positions (pixel, 2 each);
  ``heights``: the actual actuator heights (mm, rows*cols, row-major: [i, j] is the actuator at
  x = i + 0.5, y = j + 0.5) if ``observe_heights``.
Goal tasks with one ball (``goal_dict``) keep the goal out of the vector: the observation is a Dict of
``observation`` (the vector), ``achieved_goal`` (ball x, y) and ``desired_goal`` (goal x, y), as
Gymnasium's goal-conditioned envs and HER expect. A PettingZoo agent's vector (``agent_space``) is its
own ball block, its own task block, the other balls' blocks (index order), obstacles, heights.

Bounds: positions within ``POSITION_MARGIN_PX`` beyond the surface, velocities within
+-``MAX_SPEED_PX_S`` (reached only when a ball falls off, on the terminal step), goals on the surface
([0, rows] x [0, cols]; the Dict goals share the position bounds), desired velocities within the task's
``max_desired_speed``, heights in [0, max_height_mm]. ``build`` clips every vector to its space.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import Any, NamedTuple

import numpy as np
from gymnasium import spaces

MAX_SPEED_PX_S = 50.0
POSITION_MARGIN_PX = 2.0
TASK_BLOCKS = (None, "goals", "desired")


class ObservationParts(NamedTuple):
    """A batch of observations taken apart (leading dimension B; pixel, pixel/s, mm)."""

    positions: np.ndarray  # (B, n, 2)
    velocities: np.ndarray  # (B, n, 2)
    goals: np.ndarray | None  # (B, n, 2): goal tasks (from the vector or the Dict's desired_goal)
    desired: np.ndarray | None  # (B, n, 2): field tasks
    obstacles: np.ndarray  # (B, k, 2)
    heights: np.ndarray | None  # (B, rows, cols) if observed


class AgentParts(NamedTuple):
    """A batch of PettingZoo agent observations taken apart (leading dimension B)."""

    position: np.ndarray  # (B, 2) own ball
    velocity: np.ndarray  # (B, 2)
    block: np.ndarray  # (B, 0 | 2): own goal or desired velocity
    others: np.ndarray  # (B, n - 1, 4): the other balls' x, y, vx, vy in index order
    obstacles: np.ndarray  # (B, k, 2)


@dataclass(frozen=True)
class ObservationSpec:
    """Layout and spaces of a shapeball observation (see the module docstring).

    ``task_block``: what the vector carries per ball besides its state (None, "goals", "desired");
    ``goal_dict``: goals live in a Dict beside the vector (one-ball goal tasks; then task_block is None);
    ``desired_speed_px_s``: bound of the desired velocity block (pixel/s)."""

    rows: int
    cols: int
    max_height_mm: float
    n_balls: int
    n_obstacles: int = 0
    task_block: str | None = None
    goal_dict: bool = False
    desired_speed_px_s: float = 0.0
    observe_heights: bool = True

    def __post_init__(self):
        if self.task_block not in TASK_BLOCKS:
            raise ValueError(f"task_block must be one of {TASK_BLOCKS}, got {self.task_block!r}")
        if self.goal_dict and self.task_block is not None:
            raise ValueError("goal_dict observations keep the goal out of the vector: task_block must be None")
        if self.n_balls < 1:
            raise ValueError(f"n_balls must be >= 1, got {self.n_balls}")

    @classmethod
    def for_task(cls, task, display_config, observe_heights: bool, dict_goals: bool) -> ObservationSpec:
        """The spec of an env over ``task`` on a display of ``display_config``; ``dict_goals``: a goal
        task's goal goes in a Dict (the one-ball envs) rather than in the vector (the multi-ball envs)."""
        goal_dict = bool(task.goal_conditioned and dict_goals)
        if task.goal_conditioned:
            block = None if goal_dict else "goals"
        else:
            block = "desired" if task.max_desired_speed() > 0 else None
        return cls(
            rows=display_config.rows,
            cols=display_config.cols,
            max_height_mm=float(display_config.max_height_mm),
            n_balls=task.n_agents,
            n_obstacles=len(task.obstacles),
            task_block=block,
            goal_dict=goal_dict,
            desired_speed_px_s=float(task.max_desired_speed()),
            observe_heights=bool(observe_heights),
        )

    @classmethod
    def of(cls, env) -> ObservationSpec:
        """The spec of a shapeball env (Gymnasium or PettingZoo, wrapped or not, vector or single)."""
        base = getattr(env, "unwrapped", env)
        while not hasattr(base, "observation_spec") and hasattr(base, "env"):  # PettingZoo's AEC wrappers
            base = base.env
        spec = getattr(base, "observation_spec", None)
        if not isinstance(spec, ObservationSpec):
            raise ValueError(f"{type(env).__name__} is not a shapeball env (it has no observation_spec)")
        return spec

    # -- layout ----------------------------------------------------------------------------------
    @property
    def block_size(self) -> int:
        """Entries of the task block per ball (0 or 2)."""
        return 0 if self.task_block is None else 2

    @cached_property
    def fields(self) -> tuple[tuple[str, int], ...]:
        """(name, number of entries) of the vector, in order; empty fields left out."""
        out = [("balls", 4 * self.n_balls)]
        if self.task_block is not None:
            out.append((self.task_block, 2 * self.n_balls))
        if self.n_obstacles:
            out.append(("obstacles", 2 * self.n_obstacles))
        if self.observe_heights:
            out.append(("heights", self.rows * self.cols))
        return tuple(out)

    @cached_property
    def slices(self) -> dict[str, slice]:
        """Where each field of ``fields`` lies in the vector."""
        out, i = {}, 0
        for name, size in self.fields:
            out[name] = slice(i, i + size)
            i += size
        return out

    @cached_property
    def size(self) -> int:
        """Entries of the vector."""
        return sum(size for _, size in self.fields)

    @property
    def agent_size(self) -> int:
        """Entries of a PettingZoo agent's vector (the global vector without the other balls' task blocks)."""
        return self.size - self.block_size * (self.n_balls - 1)

    # -- spaces ----------------------------------------------------------------------------------
    def _position_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        lo = np.full(2, -POSITION_MARGIN_PX)
        return lo, np.array([self.rows, self.cols], float) + POSITION_MARGIN_PX

    def _bounds(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """(low, high) of one ball's / obstacle's / the surface's entries of field ``name``."""
        lo_p, hi_p = self._position_bounds()
        if name == "balls":
            return np.concatenate([lo_p, [-MAX_SPEED_PX_S] * 2]), np.concatenate([hi_p, [MAX_SPEED_PX_S] * 2])
        if name == "goals":
            return np.zeros(2), np.array([self.rows, self.cols], float)
        if name == "desired":
            return np.full(2, -self.desired_speed_px_s), np.full(2, self.desired_speed_px_s)
        if name == "obstacles":
            return lo_p, hi_p
        n = self.rows * self.cols
        return np.zeros(n), np.full(n, self.max_height_mm)

    def _box(self, names_counts) -> spaces.Box:
        lo, hi = [], []
        for name, count in names_counts:
            low, high = self._bounds(name)
            lo.append(np.tile(low, count))
            hi.append(np.tile(high, count))
        return spaces.Box(
            np.concatenate(lo).astype(np.float32), np.concatenate(hi).astype(np.float32), dtype=np.float32
        )

    def _counts(self) -> list[tuple[str, int]]:
        out = [("balls", self.n_balls)]
        if self.task_block is not None:
            out.append((self.task_block, self.n_balls))
        return out + self._tail()

    def _tail(self) -> list[tuple[str, int]]:
        out = [("obstacles", self.n_obstacles)]
        return out + ([("heights", 1)] if self.observe_heights else [])

    def vector_space(self) -> spaces.Box:
        """The Box of the vector (the whole observation unless ``goal_dict``)."""
        return self._box(self._counts())

    @cached_property
    def _vector_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        box = self.vector_space()
        return box.low, box.high

    def goal_space(self) -> spaces.Box:
        lo, hi = self._position_bounds()
        return spaces.Box(lo.astype(np.float32), hi.astype(np.float32), dtype=np.float32)

    def space(self) -> spaces.Space:
        """The env's observation space: the vector's Box, or the goal Dict."""
        vec = self.vector_space()
        if not self.goal_dict:
            return vec
        goal = self.goal_space()
        return spaces.Dict({"observation": vec, "achieved_goal": goal, "desired_goal": goal})

    def agent_space(self) -> spaces.Box:
        """The Box of a PettingZoo agent's vector."""
        own = [("balls", 1)] + ([(self.task_block, 1)] if self.task_block else [])
        return self._box(own + [("balls", self.n_balls - 1)] + self._tail())

    # -- building ------------------------------------------------------------------------------
    def build(
        self,
        positions: np.ndarray,
        velocities: np.ndarray,
        obstacles: np.ndarray,
        goals: np.ndarray | None = None,
        desired: np.ndarray | None = None,
        heights: np.ndarray | None = None,
    ) -> np.ndarray | dict[str, np.ndarray]:
        """B observations from positions, velocities (B, n, 2), obstacles (k, 2) or (B, k, 2), goals or
        desired velocities (B, n, 2) where the layout has them, heights (B, rows, cols) mm if observed."""
        pos = np.asarray(positions, float)
        b = len(pos)
        parts = [np.concatenate([pos, velocities], axis=-1).reshape(b, -1)]
        if self.task_block == "goals":
            parts.append(np.asarray(goals).reshape(b, -1))
        elif self.task_block == "desired":
            parts.append(np.asarray(desired).reshape(b, -1))
        if self.n_obstacles:
            obst = np.asarray(obstacles, float).reshape(-1, 2 * self.n_obstacles)
            parts.append(obst if len(obst) == b else np.repeat(obst, b, axis=0))
        if self.observe_heights:
            parts.append(np.asarray(heights).reshape(b, -1))
        low, high = self._vector_bounds
        vec = np.clip(np.concatenate(parts, axis=1).astype(np.float32), low, high)
        if not self.goal_dict:
            return vec
        desired_goal = np.asarray(goals)[:, 0].astype(np.float32)
        return {"observation": vec, "achieved_goal": vec[:, :2].copy(), "desired_goal": desired_goal}

    def agent_vectors(self, vectors: np.ndarray) -> np.ndarray:
        """(B, n, agent size) PettingZoo agent vectors from B global vectors (B, size)."""
        vec = np.asarray(vectors)
        b, n, e, s = len(vec), self.n_balls, self.block_size, self.slices
        balls = vec[:, s["balls"]].reshape(b, n, 4)
        block = vec[:, s[str(self.task_block)]].reshape(b, n, e) if e else np.zeros((b, n, 0), vec.dtype)
        tail = vec[:, 4 * n + e * n :]
        out = []
        for i in range(n):
            others = np.delete(balls, i, axis=1).reshape(b, -1)
            out.append(np.concatenate([balls[:, i], block[:, i], others, tail], axis=1))
        return np.stack(out, axis=1)

    # -- reading -------------------------------------------------------------------------------
    def split(self, observation: Any) -> ObservationParts:
        """Observations (one or a batch; vector or goal Dict) -> named arrays with a leading B."""
        vec = np.asarray(observation["observation"] if self.goal_dict else observation, float)
        vec = vec.reshape(-1, self.size)
        b, n, s = len(vec), self.n_balls, self.slices
        balls = vec[:, s["balls"]].reshape(b, n, 4)
        goals = desired = None
        if self.goal_dict:
            goals = np.asarray(observation["desired_goal"], float).reshape(b, 1, 2)
        elif self.task_block == "goals":
            goals = vec[:, s["goals"]].reshape(b, n, 2)
        elif self.task_block == "desired":
            desired = vec[:, s["desired"]].reshape(b, n, 2)
        obstacles = vec[:, s["obstacles"]].reshape(b, -1, 2) if self.n_obstacles else np.zeros((b, 0, 2))
        heights = vec[:, s["heights"]].reshape(b, self.rows, self.cols) if self.observe_heights else None
        return ObservationParts(balls[..., :2], balls[..., 2:], goals, desired, obstacles, heights)

    def split_agent(self, observation: Any) -> AgentParts:
        """PettingZoo agent vectors (one or a batch) -> named arrays with a leading B."""
        n, e, k = self.n_balls, self.block_size, self.n_obstacles
        vec = np.asarray(observation, float).reshape(-1, self.agent_size)
        b = len(vec)
        others = vec[:, 4 + e : 4 + e + 4 * (n - 1)].reshape(b, n - 1, 4)
        obst = vec[:, 4 + e + 4 * (n - 1) : 4 + e + 4 * (n - 1) + 2 * k].reshape(b, k, 2)
        return AgentParts(vec[:, 0:2], vec[:, 2:4], vec[:, 4 : 4 + e], others, obst)
