"""A coasting ball's loss of speed on a simulator against the loss model (``models.rolling_losses``).

The ball is launched rolling at ``speed_px_s`` along x on a plane skin rising along x at
``slope_deg`` (0: flat) and coasts for ``duration_s`` with the given dissipation and, on the same
backend and preset, without any; the speed it lost to the losses is the difference of the two runs
(the slope's own acceleration cancels). The model: along the slope, du/dt = a_g - c u - k g cos(theta)
with k = (3/5) b / r, so the lossy speed is u(t) = (u0 - w) exp(-c t) + w, w = (a_g - k g cos theta) / c,
and the lossless one u0 + a_g t. ``loss_ratio`` is the least-squares factor of the measured speed loss
on the model's over the control periods after the first (1: the simulator loses what the model says).
Units: pixel, pixel/s, s, degrees.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from .. import units
from ..analytic import AnalyticDisplay
from ..config import NO_DISSIPATION, Dissipation, SimConfig, display_config
from ..display import BallSpec
from ..models.rolling_losses import HOLLOW_FACTOR, rolling_factor
from ..sim.sim_display import SimDisplay


def plane_heights_mm(config: SimConfig, slope_deg: float) -> np.ndarray:
    """Actuator heights (mm) of a plane rising along x at ``slope_deg``, 0 mm at the first row."""
    rise = math.tan(math.radians(slope_deg)) * (np.arange(config.rows) + 0.5) * config.pitch_mm
    return np.repeat(rise[:, None], config.cols, axis=1)


def coast(
    backend: str,
    config: SimConfig,
    start_px: tuple[float, float],
    speed_px_s: float,
    slope_deg: float,
    steps: int,
    analytic: dict | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """(times s since the launch, speeds along x pixel/s) of a ball launched at ``speed_px_s`` along x,
    per control period, on ``backend`` ("pybullet" or "analytic", with ``AnalyticConfig`` fields ``analytic``)."""
    if backend not in ("pybullet", "analytic"):
        raise ValueError(f"backend must be 'pybullet' or 'analytic', got {backend!r}")
    d: SimDisplay | AnalyticDisplay = (
        SimDisplay(config, [BallSpec()])
        if backend == "pybullet"
        else AnalyticDisplay(config, [BallSpec()], None, analytic)
    )
    try:
        d.reset(np.array([start_px]), seed=0)
        d.advance()  # at rest on the flat skin: in contact, so that PyBullet lifts it onto the plane
        d.set_actual_heights_mm(plane_heights_mm(config, slope_deg))
        d.set_ball_velocities_px_s(np.array([[speed_px_s, 0.0]]))
        ts, us = [d.state().timestamp], [speed_px_s]
        for _ in range(steps):
            s = d.advance()
            ts.append(s.timestamp)
            us.append(float(s.velocities[0, 0]))
    finally:
        d.close()
    return np.array(ts) - ts[0], np.array(us)


def model_loss_px_s(config: SimConfig, speed_px_s: float, slope_deg: float, ts: np.ndarray) -> np.ndarray:
    """The model's speed lost to the losses after ``ts`` (s): lossless minus lossy speed (pixel/s)."""
    d, th = config.dissipation, math.radians(slope_deg)
    a_g = -HOLLOW_FACTOR * units.G_M_S2 * math.sin(th) * math.cos(th)  # along x, rising slope
    a_g_px = units.m_to_px(a_g, config.pitch_mm)
    k_px = units.m_to_px(rolling_factor(d.rolling_resistance_mm, config.ball_diameter_mm / 2), config.pitch_mm)
    k_px *= units.G_M_S2 * math.cos(th) * math.copysign(1.0, speed_px_s)
    c = d.damping_per_s
    if c > 0:
        w = (a_g_px - k_px) / c
        lossy = (speed_px_s - w) * np.exp(-c * ts) + w
    else:
        lossy = speed_px_s + (a_g_px - k_px) * ts
    return speed_px_s + a_g_px * ts - lossy


def loss_ratio(
    backend: str,
    preset: str,
    dissipation: Dissipation,
    slope_deg: float = 0.0,
    speed_px_s: float = -2.0,
    start_px: tuple[float, float] = (8.0, 5.0),
    duration_s: float = 1.5,
    analytic: dict | None = None,
    **fields,
) -> float:
    """Measured / model speed lost to ``dissipation`` by a coasting ball (see the module docstring);
    ``fields``: ``SimConfig`` fields over the preset."""
    cfg = display_config(preset, actuator_tau_s=0.0, dissipation=dissipation, **fields)
    steps = int(round(duration_s / cfg.control_period_s))
    lossless_cfg = dataclasses.replace(cfg, dissipation=NO_DISSIPATION)
    ts, lossy = coast(backend, cfg, start_px, speed_px_s, slope_deg, steps, analytic)
    _, lossless = coast(backend, lossless_cfg, start_px, speed_px_s, slope_deg, steps, analytic)
    measured, model = (lossless - lossy)[1:], model_loss_px_s(cfg, speed_px_s, slope_deg, ts)[1:]
    return float(measured @ model / (model @ model))
