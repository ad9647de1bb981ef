"""KPF layer: desired ball velocities (pixel/s) from positions (pixel), one function per equation.

Every function takes positions of shape (n, 2) and returns desired velocities (n, 2).
A user field is any callable with that signature (see ``custom``).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

# Eqs. (4)-(5), (18)-(21), (29): the fields the tasks, their plots and the KPF share
from shapeball_env.fields import attractor, limit_cycle_field, multi_agent, repulsion, uniform_field

__all__ = [
    "Field",
    "attractor",
    "centroid",
    "custom",
    "formation",
    "limit_cycle",
    "multi_agent",
    "repulsion",
    "uniform",
]

Field = Callable[[np.ndarray], np.ndarray]


def centroid(positions: np.ndarray) -> np.ndarray:
    """Eq. (24): mean of all m balls (agent n included, NOTES.md item 7)."""
    return np.asarray(positions, float).mean(axis=0)


def formation(
    positions: np.ndarray, c_v: float, r_v: float, sigma_v2: float, others: np.ndarray | None = None
) -> np.ndarray:
    """Eq. (24)-(25): x_des = -2 c_v (x_n - x_c) + repulsion from the other balls (and ``others``)."""
    positions = np.asarray(positions, float)
    rep_from = positions if others is None else np.concatenate([positions, np.asarray(others, float).reshape(-1, 2)])
    return -2.0 * c_v * (positions - centroid(positions)) + repulsion(positions, rep_from, r_v, sigma_v2)


def uniform(speed: float, unit) -> Field:
    """Eq. (29) as a Field."""
    return lambda positions: uniform_field(positions, speed, unit)


def limit_cycle(centre=(5.0, 5.0), r_inner: float = 2.5, r_outer: float = 3.5, gamma: float = 1.0) -> Field:
    """Eq. (18) (with the -y_d fix) as a Field."""
    return lambda positions: limit_cycle_field(positions, centre, r_inner, r_outer, gamma)


def custom(fn: Callable[[np.ndarray], np.ndarray], vectorised: bool = False) -> Field:
    """Wrap a user field as a Field: ``fn`` maps one position (2,) to a velocity (2,), or with
    ``vectorised=True`` positions (n, 2) to velocities (n, 2)."""

    def field(positions: np.ndarray) -> np.ndarray:
        positions = np.asarray(positions, float).reshape(-1, 2)
        out = (
            np.asarray(fn(positions), float) if vectorised else np.stack([np.asarray(fn(q), float) for q in positions])
        )
        if out.shape != positions.shape:
            raise ValueError(f"custom field returned shape {out.shape}, expected {positions.shape}")
        return out

    return field
