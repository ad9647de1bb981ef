"""Desired-velocity fields that define the trajectory tasks (and serve as the APF's KPF layer).

A field maps positions (n, 2) pixel to desired velocities (n, 2) pixel/s: the uniform field,
Eqs. (29)-(30), and the limit cycle, Eq. (18), define tasks; the goal attractor and the repulsion
between balls, Eqs. (4)-(5), (19)-(21), are the KPF of the goal tasks (``baselines.apf.kpf`` and the
evaluation's velocity-error plots share them).
"""

from __future__ import annotations

import math

import numpy as np


def direction(n_theta: float) -> np.ndarray:
    """Eq. (30): unit vector (cos(n_theta pi/8), sin(n_theta pi/8))."""
    a = n_theta * math.pi / 8.0
    return np.array([math.cos(a), math.sin(a)])


def uniform_field(positions: np.ndarray, speed: float, unit: np.ndarray) -> np.ndarray:
    """Eq. (29): x_des = v e, the same everywhere. ``unit`` is the field's direction (normalised here)."""
    unit = np.asarray(unit, dtype=float)
    e = unit / np.linalg.norm(unit)
    return np.broadcast_to(speed * e, np.shape(positions)).copy()


def limit_cycle_field(
    positions: np.ndarray, centre=(5.0, 5.0), r_inner: float = 2.5, r_outer: float = 3.5, gamma: float = 1.0
) -> np.ndarray:
    """Eq. (18) with the -y_d fix of NOTES.md item 3: counter-clockwise orbit about ``centre``.

    Inside r_inner (v_i > 0) and outside r_outer (v_o < 0) a radial term pushes toward the band;
    in the band the field is the pure rotation gamma (-y_d, x_d).
    """
    d = np.asarray(positions, dtype=float) - np.asarray(centre, dtype=float)
    xd, yd = d[..., 0], d[..., 1]
    rho2 = xd * xd + yd * yd
    v_i = r_inner**2 - rho2
    v_o = r_outer**2 - rho2
    radial = np.where(v_i > 0, v_i - 1.0, np.where(v_o < 0, v_o - 1.0, 0.0))
    return gamma * np.stack([-yd + xd * radial, xd + yd * radial], axis=-1)


def attractor(positions: np.ndarray, goals: np.ndarray, a_v: float) -> np.ndarray:
    """Eq. (4)-(5), with x_goal for the printed x_aoal: x_des = -2 a_v (x_ball - x_goal)."""
    return -2.0 * a_v * (np.asarray(positions, float) - np.asarray(goals, float))


def repulsion(
    positions: np.ndarray, others: np.ndarray, r_v: float, sigma_v2: float, exclude_self: bool = True
) -> np.ndarray:
    """Eq. (20)-(21): sum over other balls i of (x_n - x_i) R(i) / sigma_v^2,
    R(i) = r_v exp(-|x_n - x_i|^2 / (2 sigma_v^2)).

    ``others`` (m, 2) are the repelling balls; with ``exclude_self`` a ball at exactly its own
    position in ``others`` (zero distance) contributes nothing, so ``others`` may include every ball.
    """
    positions, others = np.asarray(positions, float), np.asarray(others, float).reshape(-1, 2)
    if len(others) == 0:
        return np.zeros_like(positions)
    d = positions[:, None, :] - others[None, :, :]  # (n, m, 2)
    d2 = np.einsum("nmk,nmk->nm", d, d)
    r = r_v * np.exp(-d2 / (2.0 * sigma_v2))
    if exclude_self:
        r = np.where(d2 == 0.0, 0.0, r)
    return np.einsum("nm,nmk->nk", r, d) / sigma_v2


def multi_agent(
    positions: np.ndarray, goals: np.ndarray, others: np.ndarray, a_v: float, r_v: float, sigma_v2: float
) -> np.ndarray:
    """Eq. (19)-(21): attractor to each ball's goal plus repulsion from ``others`` (balls, obstacles)."""
    return attractor(positions, goals, a_v) + repulsion(positions, others, r_v, sigma_v2)
