"""Algorithm 1 for any number of balls: desired velocities in, a 10x10 height surface (mm) out.

``APFController.surface`` runs Eqs. (6), (7), (10), (11), (9) per ball and composes the balls'
surfaces by Eq. (23). Inputs in pixels and pixel/s; output clipped to the actuators' range.
A ball outside the surface, or one with nothing to correct, contributes a flat surface; NaN or inf
inputs raise ``ValueError``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from shapeball_env import units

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
    """Eqs. (6)-(11), (9), (23) per ball with precomputed constants (the hot path of every policy).

    ``baselines.apf.ppf`` holds the same equations as vectorised reference functions; a test
    checks that ``surface`` equals their composition.
    """

    def __init__(self, geometry: Geometry = Geometry(), params: APFParams = TABLE_I):
        self.geometry, self.params = geometry, params
        # Eq. (7): h_req [mm] = k_h |x_req|^2 with |x_req| in pixel/s
        self._k_h = 5.0 / (6.0 * units.G_M_S2) * (geometry.pitch_mm * 1e-3) ** 2 * 1e3
        self._k_g = -0.5 / params.sigma2
        self._cx = np.arange(geometry.rows) + 0.5
        self._cy = np.arange(geometry.cols) + 0.5

    def surface(self, positions: np.ndarray, velocities: np.ndarray, desired: np.ndarray) -> np.ndarray:
        """(rows, cols) heights in mm driving each ball n from velocities[n] toward desired[n]."""
        state = np.concatenate([np.asarray(a, dtype=float).reshape(-1, 2) for a in (positions, velocities, desired)], axis=1)
        if not np.isfinite(state).all():
            raise ValueError(f"APF got non-finite input (x, y, vx, vy, x_des, y_des per ball): {state.tolist()}")
        g, p = self.geometry, self.params
        out = np.zeros((g.rows, g.cols))
        for x, y, vx, vy, dx, dy in state.tolist():
            if not (0.0 <= x <= g.rows and 0.0 <= y <= g.cols):
                continue  # a ball off the surface gets no bump
            rx, ry = dx - vx, dy - vy  # Eq. (6)
            speed = math.hypot(rx, ry)
            h_req = min(self._k_h * speed * speed, p.h_req_max_mm)  # Eq. (7), capped
            if h_req <= 0.0:
                continue
            h_rep = p.h_rep_ratio * h_req  # Eq. (10)
            back = float(ppf.repulsor_offset_px(h_req, p)) / speed  # Eq. (11) offset along -x_req/|x_req|
            xr, yr = x - back * rx + p.alpha * vx, y - back * ry + p.alpha * vy
            gx = np.exp(self._k_g * (self._cx - xr) ** 2)  # Eq. (9) at the actuator centres
            gy = np.exp(self._k_g * (self._cy - yr) ** 2)
            np.maximum(out, np.multiply.outer(h_rep * gx, gy), out=out)  # Eq. (23)
        return np.minimum(out, g.max_height_mm, out=out)
