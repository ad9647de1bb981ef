"""Limit-cycle trajectory (the paper's Experiment 3, Eq. 18): orbit (5, 5) in the band 2.5-3.5 pixel.

The ball starts at rest at a random radius inside the band. Reward by ``reward_type``: ``"speed"``
(default) -|x_dot - x_des| (pixel/s) minus 1 for each step outside the band; ``"band"`` (what the
paper measures: time in the band, orbits) 1 for each step in the band plus ``tangential_weight_s_per_px``
* v_t, v_t the velocity along the orbit's sense of rotation (pixel/s, counter-clockwise for gamma > 0),
clipped to +-|gamma| r_outer. ``info`` reports the orbit radius and whether it is in band.
"""

from __future__ import annotations

import numpy as np

from ..config import check_number
from ..fields import limit_cycle_field
from .base import Task

REWARD_TYPES = ("speed", "band")


class LimitCycleTask(Task):
    name = "limit_cycle"
    metric_info = {
        **Task.metric_info,
        "radius_mean": ("mean orbit radius", "pixel"),
        "radius_std": ("std of the orbit radius", "pixel"),
        "radius_min": ("min orbit radius", "pixel"),
        "radius_max": ("max orbit radius", "pixel"),
        "time_in_band": ("time in band", "fraction"),
        "orbits": ("orbits completed", "turns"),
    }

    def __init__(
        self,
        rows=10,
        cols=10,
        n_agents=1,
        obstacles=(),
        centre=(5.0, 5.0),
        r_inner=2.5,
        r_outer=3.5,
        gamma=1.0,
        band_tolerance_px=0.0,
        reward_type="speed",
        tangential_weight_s_per_px=0.2,
    ):
        super().__init__(rows, cols, n_agents, obstacles)
        self.centre = self._points(centre, "task_params.centre")
        if self.centre.shape != (1, 2):
            raise ValueError(f"task_params.centre must be one (x, y) point in pixel, got {centre!r}")
        self.centre = self.centre[0]
        self._check_inside(self.centre[None], "task_params.centre")
        self.r_inner = check_number("task_params.r_inner", r_inner, 0, low_open=True)
        self.r_outer = check_number("task_params.r_outer", r_outer, self.r_inner)
        self.gamma = check_number("task_params.gamma", gamma)
        self.band_tolerance_px = check_number("task_params.band_tolerance_px", band_tolerance_px, 0)
        if reward_type not in REWARD_TYPES:
            raise ValueError(f"task_params.reward_type must be one of {REWARD_TYPES}, got {reward_type!r}")
        self.reward_type = reward_type
        self.tangential_weight_s_per_px = check_number(
            "task_params.tangential_weight_s_per_px", tangential_weight_s_per_px, 0
        )

    def draw_batch(self, draw, options=None):
        start = self._option_points(self._check_options(options), "start", None)
        if start is not None:
            return np.broadcast_to(start, (draw.k, *start.shape)).copy(), {}
        r = draw.uniform(self.r_inner, self.r_outer, (self.n_agents,))
        a = draw.uniform(0, 2 * np.pi, (self.n_agents,))
        return self.centre + np.stack([r * np.cos(a), r * np.sin(a)], axis=-1), {}

    def field(self, positions) -> np.ndarray:
        """Eq. (18) at ``positions`` (..., 2) pixel: desired velocities (..., 2) pixel/s."""
        return limit_cycle_field(positions, self.centre, self.r_inner, self.r_outer, self.gamma)

    def desired_velocity(self, episode, positions):
        return self.field(positions)

    def max_desired_speed(self):
        # |f| grows with distance from the centre: its maximum is at a corner of the extended square.
        corners = np.array([[-2, -2], [-2, self.cols + 2], [self.rows + 2, -2], [self.rows + 2, self.cols + 2]], float)
        return float(np.linalg.norm(self.field(corners), axis=-1).max())

    def radius(self, positions):
        return np.linalg.norm(positions - self.centre, axis=-1)

    def in_band(self, positions):
        r = self.radius(positions)
        tol = self.band_tolerance_px
        return (r >= self.r_inner - tol) & (r <= self.r_outer + tol)

    def tangential_speed(self, positions, velocities) -> np.ndarray:
        """Velocity along the orbit's sense of rotation (pixel/s; 0 at the centre)."""
        d = positions - self.centre
        r = np.linalg.norm(d, axis=-1)
        tangent = np.stack([-d[..., 1], d[..., 0]], axis=-1) / np.maximum(r, 1e-9)[..., None]
        return np.sign(self.gamma) * (velocities * tangent).sum(axis=-1)

    def reward(self, episode, positions, velocities):
        if self.reward_type == "band":
            cap = abs(self.gamma) * self.r_outer
            v_t = np.clip(self.tangential_speed(positions, velocities), -cap, cap)
            return self.in_band(positions) + self.tangential_weight_s_per_px * v_t
        err = np.linalg.norm(velocities - self.field(positions), axis=-1)
        return -err - (~self.in_band(positions))

    def metrics(self, episode, positions, velocities):
        return {"orbit_radius": self.radius(positions), "in_band": self.in_band(positions)}

    def metadata(self, episode=None):
        return {
            **super().metadata(episode),
            **{k: self._plain(getattr(self, k)) for k in ("centre", "r_inner", "r_outer", "gamma")},
        }

    @classmethod
    def trajectory_metrics(cls, traj, params, *, success_radius=None, settle_window_s=1.0):
        """Totals and contacts, then the orbit radius statistics, time in band and orbits about the
        stored ``centre`` and band ``r_inner`` .. ``r_outer`` (pixel)."""
        from ..evaluation import metrics as M

        out = super().trajectory_metrics(traj, params, success_radius=success_radius, settle_window_s=settle_window_s)
        if "r_inner" in params:
            out.update(M.band_metrics(traj, params["centre"], params["r_inner"], params["r_outer"]))
        return out

    @classmethod
    def rings(cls, params):
        """The band's inner and outer circles about its centre."""
        if "r_inner" not in params:
            return []
        return [(params["centre"], params["r_inner"]), (params["centre"], params["r_outer"])]

    @classmethod
    def plots(cls, trajectories, params, out, title):
        """One agent: each policy's paths with the band; every policy's orbit radius over time
        (``orbit_radius.png``)."""
        from ..evaluation import metrics as M
        from ..evaluation import plots as P

        pngs = P.path_bundles(trajectories, out, title)
        if "r_inner" in params:
            curves = {
                n: [(t.time_s, M.orbit_radius(t.agent_positions[:, 0], params["centre"])) for t in ts]
                for n, ts in trajectories.items()
            }
            hlines = [params["r_inner"], params["r_outer"]]
            pngs.append(P.fig_over_time(curves, out / "orbit_radius.png", "orbit radius (pixel)", hlines=hlines))
        return pngs
