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
from shapeball_env.config import DisplayConfig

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
    def of(cls, display_config: DisplayConfig) -> Geometry:
        """The geometry of any backend's display (only the shared ``DisplayConfig`` fields)."""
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
        # Eq. (9) factorised per axis: exp(k (c - x)^2) = exp(k c^2) * exp(-2 k c x) * exp(k x^2)
        k = -0.5 / params.sigma2
        self._k_g = k
        cx, cy = np.arange(geometry.rows) + 0.5, np.arange(geometry.cols) + 0.5
        self._ex, self._mx = np.exp(k * cx * cx), -2.0 * k * cx
        self._ey, self._my = np.exp(k * cy * cy), -2.0 * k * cy
        # A repulsor centre further than 10 sigma beyond the surface is clamped there: its bump is below
        # e^-50 of h_rep at every actuator either way, and the factorised exps stay finite (no 0 x inf).
        self._reach = 10.0 * math.sqrt(params.sigma2)
        self._offset = float(ppf.repulsor_offset_px(1.0, params)) if params.offset == "consistent" else None

    def _offset_px(self, h_req_mm: float) -> float:
        """Eq. (11)'s [.]^(1/2) term for one ball (as ppf.repulsor_offset_px)."""
        if self._offset is not None:
            return self._offset
        return math.sqrt(-2.0 * self.params.sigma2 * math.log(h_req_mm / self.params.literal_reference_mm))

    def surface(self, positions: np.ndarray, velocities: np.ndarray, desired: np.ndarray) -> np.ndarray:
        """(rows, cols) heights in mm driving each ball n from velocities[n] toward desired[n]."""
        g, p = self.geometry, self.params
        balls = [np.asarray(a, dtype=float).reshape(-1, 2).tolist() for a in (positions, velocities, desired)]
        out = None
        for (x, y), (vx, vy), (dx, dy) in zip(*balls):
            if not all(map(math.isfinite, (x, y, vx, vy, dx, dy))):
                raise ValueError(f"APF got non-finite input (positions, velocities, desired velocities): {balls}")
            if not (0.0 <= x <= g.rows and 0.0 <= y <= g.cols):
                continue  # a ball off the surface gets no bump
            rx, ry = dx - vx, dy - vy  # Eq. (6)
            speed = math.hypot(rx, ry)
            h_req = min(self._k_h * speed * speed, p.h_req_max_mm)  # Eq. (7), capped
            if h_req <= 0.0:
                continue
            h_rep = p.h_rep_ratio * h_req  # Eq. (10)
            back = self._offset_px(h_req) / speed  # Eq. (11) offset along -x_req/|x_req|
            xr, yr = x - back * rx + p.alpha * vx, y - back * ry + p.alpha * vy
            xr, yr = min(max(xr, -self._reach), g.rows + self._reach), min(max(yr, -self._reach), g.cols + self._reach)
            scale = h_rep * math.exp(self._k_g * (xr * xr + yr * yr))  # Eq. (9) at the actuator centres
            bump = np.multiply.outer(scale * self._ex * np.exp(self._mx * xr), self._ey * np.exp(self._my * yr))
            out = bump if out is None else np.maximum(out, bump, out=out)  # Eq. (23)
        if out is None:
            return np.zeros((g.rows, g.cols))
        return np.minimum(out, g.max_height_mm, out=out)
