"""What every env checks and builds before the batch core runs: the balls of a task's display
(agents first, then the task's static obstacles) and validated height commands (shape, finiteness,
clipped to the actuator range), of one world or of a batch."""

from __future__ import annotations

from typing import Any

import numpy as np

from ..config import BALL_COLOURS, OBSTACLE_COLOUR
from ..display import BallSpec


def ball_specs(n_agents: int, n_obstacles: int) -> list[BallSpec]:
    colours = [c for c in BALL_COLOURS if c != OBSTACLE_COLOUR]
    if n_agents > len(colours):
        raise ValueError(f"at most {len(colours)} controlled balls are supported, got {n_agents}")
    return [BallSpec(colours[i]) for i in range(n_agents)] + [BallSpec(OBSTACLE_COLOUR, static=True)] * n_obstacles


def validate_heights(
    action: Any, shape: tuple[int, ...], max_mm: float, what: str = "action"
) -> tuple[np.ndarray, int]:
    """(heights clipped to [0, max_mm], number of clipped entries); ValueError on bad shape/NaN/inf."""
    a = np.asarray(action, dtype=np.float64)
    if a.shape != shape:
        raise ValueError(f"{what} must have shape {shape} (actuator heights in mm), got {a.shape}")
    if not np.all(np.isfinite(a)):
        bad = "NaN" if np.isnan(a).any() else "inf"
        raise ValueError(f"{what} contains {bad} at actuator(s) {np.argwhere(~np.isfinite(a))[:5].tolist()}")
    clipped = np.clip(a, 0.0, max_mm)
    return clipped, int(np.count_nonzero(clipped != a))


def validate_batch(actions: Any, shape: tuple[int, ...], max_mm: float) -> tuple[np.ndarray, np.ndarray]:
    """``validate_heights`` of a (B, rows, cols) batch: (heights clipped to [0, max_mm], clipped
    entries per world (B,)); the ValueError names the worlds with NaN or inf."""
    a = np.asarray(actions, dtype=np.float64)
    if a.shape != shape:
        raise ValueError(f"actions must have shape {shape} (num_envs x actuator heights in mm), got {a.shape}")
    finite = np.isfinite(a)
    if not finite.all():
        bad = np.flatnonzero(~finite.all(axis=tuple(range(1, a.ndim))))
        what = "NaN" if np.isnan(a).any() else "inf"
        raise ValueError(
            f"actions contain {what} in world(s) {bad[:10].tolist()} at actuator(s) "
            f"{np.argwhere(~finite[bad[0]])[:5].tolist()} of world {bad[0]}"
        )
    clipped = np.clip(a, 0.0, max_mm)
    return clipped, np.count_nonzero(clipped != a, axis=tuple(range(1, a.ndim))).astype(np.int64)
