"""Algorithm 1 for any number of balls: desired velocities in, a 10x10 height surface (mm) out.

``APFController.surface`` runs Eqs. (6), (7), (10), (11), (9) per ball and composes the balls'
surfaces by Eq. (23). Inputs in pixels and pixel/s; output clipped to the actuators' range.
A ball outside the surface, or one with nothing to correct, contributes a flat surface; NaN or inf
inputs raise ``ValueError``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import ppf
from .params import TABLE_I, APFParams


@dataclass(frozen=True)
class Geometry:
    """The display as the controller needs it: actuator grid, pitch (mm), height limit (mm)."""

    rows: int = 10
    cols: int = 10
    pitch_mm: float = 60.0
    max_height_mm: float = 20.0

    @classmethod
    def of(cls, display_config) -> "Geometry":
        c = display_config
        return cls(c.rows, c.cols, c.pitch_mm, c.max_height_mm)


class APFController:
    def __init__(self, geometry: Geometry = Geometry(), params: APFParams = TABLE_I):
        self.geometry, self.params = geometry, params

    def surface(self, positions: np.ndarray, velocities: np.ndarray, desired: np.ndarray) -> np.ndarray:
        """(rows, cols) heights in mm driving each ball n from velocities[n] toward desired[n]."""
        positions = _finite(positions, "ball positions")
        velocities = _finite(velocities, "ball velocities")
        desired = _finite(desired, "desired velocities")
        g, p = self.geometry, self.params
        x_req = ppf.required_velocity(desired, velocities)
        h_req = ppf.required_height_mm(np.linalg.norm(x_req, axis=-1), g.pitch_mm, p.h_req_max_mm)
        on = (positions[:, 0] >= 0) & (positions[:, 0] <= g.rows) & (positions[:, 1] >= 0) & (positions[:, 1] <= g.cols)
        h_req = np.where(on, h_req, 0.0)
        h_rep = ppf.repulsor_peak_mm(h_req, p.h_rep_ratio)
        x_rep = ppf.repulsor_position(positions, velocities, x_req, h_req, p)
        surfaces = ppf.gaussian_surface_mm(x_rep, h_rep, p.sigma2, g.rows, g.cols)
        return np.clip(ppf.compose_max(surfaces), 0.0, g.max_height_mm)


def _finite(x, what: str) -> np.ndarray:
    a = np.asarray(x, dtype=float).reshape(-1, 2)
    if not np.all(np.isfinite(a)):
        raise ValueError(f"APF got non-finite {what}: {a.tolist()}")
    return a
