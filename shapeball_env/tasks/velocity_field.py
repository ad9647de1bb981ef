"""Uniform velocity field (the paper's step-response Experiment 1, Eqs. 29-30).

Each episode draws a speed v (pixel/s) and direction; options ``speed``, ``n_theta`` (Eq. 30) or
``angle`` (rad) and ``start`` fix them. An option ``speed`` must lie in (0, the observation bound]
(``speed`` if given, else ``speed_range[1]``): widen ``speed_range`` to ask for more. The ball starts
upstream of the centre so it crosses the surface; leaving the surface ends the episode without penalty.
Reward: -|x_dot - x_des| / v.
"""

from __future__ import annotations

import math

import numpy as np

from ..config import check_number
from ..fields import direction
from .base import Task


class VelocityFieldTask(Task):
    name = "velocity_field"
    lost_is_failure = False
    metric_info = {
        **Task.metric_info,
        "rise_time": ("10-90 % rise time toward v", "s"),
        "rise_time_ss": ("10-90 % rise time toward u_ss", "s"),
        "steady_speed_ratio": ("steady speed / v", "ratio"),
        "peak_speed": ("peak speed along the field", "pixel/s"),
        "direction_error_deg": ("direction error", "deg"),
        "mean_direction_error_deg": ("direction error of the mean trajectory", "deg"),
    }

    option_keys = ("speed", "n_theta", "angle", "start")

    def __init__(
        self,
        rows=10,
        cols=10,
        n_agents=1,
        obstacles=(),
        speed=None,
        n_theta=None,
        speed_range=(2.0, 8.0),
        upstream_px=3.5,
        jitter_px=1.0,
    ):
        super().__init__(rows, cols, n_agents, obstacles)
        if not isinstance(speed_range, (tuple, list)) or len(speed_range) != 2:
            raise ValueError(f"task_params.speed_range must be (low, high) in pixel/s, got {speed_range!r}")
        low = check_number("task_params.speed_range[0]", speed_range[0], 0, low_open=True)
        high = check_number("task_params.speed_range[1]", speed_range[1], low)
        self.speed_range = (low, high)
        self.speed = None if speed is None else check_number("task_params.speed", speed, 0, low_open=True)
        self.n_theta = None if n_theta is None else check_number("task_params.n_theta", n_theta)
        half = 0.5 * min(rows, cols)
        self.jitter_px = check_number("task_params.jitter_px", jitter_px, 0, half)
        self.upstream_px = check_number("task_params.upstream_px", upstream_px, 0, half - self.jitter_px)

    def episode_shapes(self):
        return {"speed": (), "direction": (2,)}

    def draw_batch(self, draw, options=None):
        options = self._check_options(options)
        v = None
        if "speed" in options:
            v = check_number("options['speed']", options["speed"], 0, self.max_desired_speed(), low_open=True)
        unit = None
        if "angle" in options:
            a = check_number("options['angle']", options["angle"])
            unit = np.array([math.cos(a), math.sin(a)])
        n_theta = options.get("n_theta", self.n_theta)
        if unit is None and n_theta is not None:
            unit = direction(check_number("options['n_theta']", n_theta))
        start = self._option_points(options, "start", None)
        # every option is valid: draw the rest and commit
        k = draw.k
        if v is not None:
            speeds = np.full(k, float(v))
        elif self.speed is not None:
            speeds = np.full(k, float(self.speed))
        else:
            speeds = draw.uniform(*self.speed_range)
        if unit is None:
            angles = draw.uniform(0, 16) * (math.pi / 8.0)  # Eq. (30) with n_theta uniform in [0, 16)
            units = np.stack([np.cos(angles), np.sin(angles)], axis=1)
        else:
            units = np.broadcast_to(unit / np.linalg.norm(unit), (k, 2)).copy()
        if start is None:
            centre = np.array([self.rows / 2, self.cols / 2])
            normals = np.stack([-units[:, 1], units[:, 0]], axis=1)
            base = centre - self.upstream_px * units
            offsets = draw.uniform(-self.jitter_px, self.jitter_px, (self.n_agents,))
            starts = base[:, None, :] + normals[:, None, :] * offsets[:, :, None]
        else:
            starts = np.broadcast_to(start, (k, *start.shape)).copy()
        return starts, {"speed": speeds, "direction": units}

    def desired_velocity(self, episode, positions):
        """Eq. (29): v e at every ball."""
        v = np.asarray(episode["speed"])[:, None, None] * np.asarray(episode["direction"])[:, None, :]
        return np.broadcast_to(v, np.shape(positions)).copy()

    def max_desired_speed(self):
        return float(self.speed if self.speed is not None else self.speed_range[1])

    def reward(self, episode, positions, velocities):
        err = np.linalg.norm(velocities - self.desired_velocity(episode, positions), axis=-1)
        return -err / np.asarray(episode["speed"])[:, None]

    def metadata(self, episode=None):
        out = super().metadata(episode)
        for key, stored in (("speed", "field_speed"), ("direction", "field_direction")):
            if episode and key in episode:
                out[stored] = self._plain(np.asarray(episode[key]))
        return out

    @classmethod
    def trajectory_metrics(cls, traj, params, *, success_radius=None, settle_window_s=1.0):
        """Totals and contacts, then rise times, steady speed, peak speed and direction error along the
        episode's field (stored ``field_speed`` pixel/s, ``field_direction``)."""
        from ..evaluation import metrics as M

        out = super().trajectory_metrics(traj, params, success_radius=success_radius, settle_window_s=settle_window_s)
        if "field_speed" in params:
            out.update(M.field_metrics(traj, params["field_speed"], params["field_direction"]))
        return out

    @classmethod
    def bundle_metrics(cls, trajs, params):
        """success_rate where reported and, where all episodes share the field's direction, the
        direction error of their normalised mean trajectory (deg)."""
        from ..evaluation import metrics as M

        out = super().bundle_metrics(trajs, params)
        if "field_direction" in params and len(trajs) > 1:
            dirs = np.array([t.task["field_direction"] for t in trajs])
            if np.allclose(dirs, dirs[0]):
                out["mean_direction_error_deg"] = M.direction_error_deg(
                    [t.agent_positions[:, 0] for t in trajs], dirs[0]
                )
        return out

    @classmethod
    def plots(cls, trajectories, params, out, title):
        """One agent: each policy's paths; every policy's speed along the field / v over time
        (``speed_along_field.png``)."""
        from ..evaluation import metrics as M
        from ..evaluation import plots as P

        pngs = P.path_bundles(trajectories, out, title)
        if "field_direction" in params:
            curves = {
                n: [
                    (
                        t.time_s,
                        M.speed_along(t.agent_velocities[:, 0], t.task["field_direction"]) / t.task["field_speed"],
                    )
                    for t in ts
                ]
                for n, ts in trajectories.items()
            }
            pngs.append(
                P.fig_over_time(curves, out / "speed_along_field.png", "speed along field / v", hlines=[0.1, 0.9])
            )
        return pngs

    def metrics(self, episode, positions, velocities):
        unit = np.asarray(episode["direction"])
        return {
            "field_speed": np.asarray(episode["speed"]).copy(),
            "field_direction": unit.copy(),
            "speed_along_field": (velocities * unit[:, None, :]).sum(axis=-1),
        }
