"""Uniform velocity field (the paper's step-response Experiment 1, Eqs. 29-30).

Each episode draws a speed v (pixel/s) and direction; options ``speed``, ``n_theta`` (Eq. 30) or
``angle`` (rad) and ``start`` fix them. The ball starts upstream of the centre so it crosses the
surface; leaving the surface ends the episode without penalty. Reward: -|x_dot - x_des| / v.
"""

from __future__ import annotations

import math

import numpy as np

from ..fields import direction, uniform_field
from .base import Task


class VelocityFieldTask(Task):
    name = "velocity_field"
    lost_is_failure = False

    def __init__(self, rows=10, cols=10, n_agents=1, obstacles=(), speed=None, n_theta=None,
                 speed_range=(2.0, 8.0), upstream_px=3.5, jitter_px=1.0):
        super().__init__(rows, cols, n_agents, obstacles)
        if speed_range[0] <= 0 or speed_range[1] < speed_range[0]:
            raise ValueError("speed_range must be (low, high) with 0 < low <= high")
        self.speed, self.n_theta, self.speed_range = speed, n_theta, speed_range
        self.upstream_px, self.jitter_px = upstream_px, jitter_px
        self.v, self.unit = 4.0, np.array([1.0, 0.0])

    def reset(self, rng, options=None):
        options = options or {}
        self.v = float(options.get("speed", self.speed if self.speed is not None else rng.uniform(*self.speed_range)))
        if self.v <= 0:
            raise ValueError("speed must be > 0")
        if "angle" in options:
            self.unit = np.array([math.cos(options["angle"]), math.sin(options["angle"])])
        else:
            n_theta = options.get("n_theta", self.n_theta)
            self.unit = direction(n_theta) if n_theta is not None else direction(rng.uniform(0, 16))
        start = self._option_points(options, "start", None)
        if start is None:
            centre = np.array([self.rows / 2, self.cols / 2])
            normal = np.array([-self.unit[1], self.unit[0]])
            base = centre - self.upstream_px * self.unit
            start = np.stack([base + normal * rng.uniform(-self.jitter_px, self.jitter_px) for _ in range(self.n_agents)])
        return start

    def desired_velocity(self, positions):
        return uniform_field(positions, self.v, self.unit)

    def max_desired_speed(self):
        return float(self.speed if self.speed is not None else self.speed_range[1])

    def reward(self, positions, velocities):
        return -np.linalg.norm(velocities - self.desired_velocity(positions), axis=-1) / self.v

    def metrics(self, positions, velocities):
        return {"field_speed": self.v, "field_direction": self.unit.copy(),
                "speed_along_field": velocities @ self.unit}
