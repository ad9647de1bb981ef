"""Recorded episodes and their file format (``.npz``), written atomically.

One episode of T control steps is stored as one ``.npz`` archive (``numpy.savez_compressed``) with
these arrays (``n`` = all balls, agents first then static obstacles; ``m`` = controlled agents):

=================  ===================  =====================================================
key                shape / dtype        meaning (units)
=================  ===================  =====================================================
format             () str               ``"shapeball-trajectory/1"``
meta               () str               JSON: policy, env id, seed, episode index, task name and
                                        parameters (field speed/direction, orbit centre/band,
                                        goals, obstacles), control_period_s, rows, cols,
                                        max_height_mm, n_agents, has_success
time_s             (T+1,) float64       time since reset (s); index 0 is the state after reset
positions          (T+1, n, 2) float64  ball positions (pixel)
velocities         (T+1, n, 2) float64  ball velocities (pixel/s)
visible            (T+1, n) bool        ball seen by the backend
heights_mm         (T+1, rows, cols)    actual actuator heights (mm)
actions            (T, ...) float32     the policy's raw action (the env's action space units)
commands_mm        (T, rows, cols)      validated, clipped height command applied (mm)
rewards            (T, m) float64       reward per agent per step
lost               (T+1, m) bool        agent has left the surface (cumulative)
success            (T+1, m) bool        task's success flag per agent (all False if has_success
                                        is false)
desired_velocity   (T+1, m, 2) float64  the task's desired velocity at each agent (pixel/s);
                                        NaN where the task has no field
goals              (m, 2) float64       goals (pixel); shape (0, 2) for field tasks
obstacles          (k, 2) float64       static obstacle positions (pixel)
true_velocities    (T+1, n, 2) float64  optional (displays with camera-like sensing): the true ball
                                        velocities beside the sensed ``velocities`` (pixel/s)
=================  ===================  =====================================================

``save`` writes to a temporary file in the destination folder and renames it into place with
``os.replace``, so a reader never sees a half-written archive.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..atomic_file import write_atomically

FORMAT = "shapeball-trajectory/1"
_ARRAYS = (
    "time_s",
    "positions",
    "velocities",
    "visible",
    "heights_mm",
    "actions",
    "commands_mm",
    "rewards",
    "lost",
    "success",
    "desired_velocity",
    "goals",
    "obstacles",
)


@dataclass
class Trajectory:
    """One recorded episode; see the module docstring for each array's shape and unit."""

    time_s: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    visible: np.ndarray
    heights_mm: np.ndarray
    actions: np.ndarray
    commands_mm: np.ndarray
    rewards: np.ndarray
    lost: np.ndarray
    success: np.ndarray
    desired_velocity: np.ndarray
    goals: np.ndarray
    obstacles: np.ndarray
    meta: dict[str, Any] = field(default_factory=dict)
    true_velocities: np.ndarray | None = None

    @property
    def n_agents(self) -> int:
        return int(self.lost.shape[1])

    @property
    def n_steps(self) -> int:
        return int(len(self.time_s) - 1)

    @property
    def agent_positions(self) -> np.ndarray:
        """(T+1, m, 2) positions of the controlled balls (pixel)."""
        return self.positions[:, : self.n_agents]

    @property
    def agent_velocities(self) -> np.ndarray:
        """(T+1, m, 2) velocities of the controlled balls (pixel/s)."""
        return self.velocities[:, : self.n_agents]

    @property
    def task(self) -> dict[str, Any]:
        return self.meta.get("task", {})

    def save(self, path: str | os.PathLike) -> Path:
        """Write atomically to ``path`` (``.npz`` appended if missing); returns the final path."""
        path = Path(path)
        if path.suffix != ".npz":
            path = path.with_name(path.name + ".npz")
        path.parent.mkdir(parents=True, exist_ok=True)
        arrays: dict[str, Any] = {k: np.asarray(getattr(self, k)) for k in _ARRAYS}
        if self.true_velocities is not None:
            arrays["true_velocities"] = np.asarray(self.true_velocities)
        meta = np.array(json.dumps(_jsonable(self.meta)))
        return write_atomically(path, lambda f: np.savez_compressed(f, format=np.array(FORMAT), meta=meta, **arrays))

    @classmethod
    def load(cls, path: str | os.PathLike) -> Trajectory:
        with np.load(path, allow_pickle=False) as z:
            fmt = str(z["format"]) if "format" in z else None
            if fmt != FORMAT:
                raise ValueError(f"{path}: not a {FORMAT} file (format={fmt!r})")
            true = z["true_velocities"] if "true_velocities" in z else None
            return cls(**{k: z[k] for k in _ARRAYS}, meta=json.loads(str(z["meta"])), true_velocities=true)


def save_all(trajectories: list[Trajectory], folder: str | os.PathLike, stem: str) -> list[Path]:
    """Save ``trajectories`` as ``folder/stem_000.npz``, ``stem_001.npz``, ..."""
    return [t.save(Path(folder) / f"{stem}_{i:03d}.npz") for i, t in enumerate(trajectories)]


def load_all(folder: str | os.PathLike, pattern: str = "*.npz") -> list[Trajectory]:
    return [Trajectory.load(p) for p in sorted(Path(folder).glob(pattern))]


def _jsonable(x):
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, np.generic):
        return x.item()
    return x
