"""Formation control (the paper's Sec. II-G, Eqs. 24-25, Fig. 2d): three balls form an equilateral
triangle about their centroid.

The balls start at rest near three of the four corners (which three, their order and a small
jitter are drawn per episode; option ``start`` (3, 2) fixes them). Rewards from the triangle's side
lengths s_01, s_12, s_20 (pixel) against ``target_side_px``, by ``reward_type``:
  ``"own_sides"`` (default): ball i gets -mean(|s_ij - target|) over its own two sides, pixel (the
  mean of the individual rewards is -mean over all three sides);
  ``"side_error"`` (what the paper measures): every ball gets -max_k |s_k - target| (the side
  error, pixel) plus ``formation_bonus`` for each step all three sides are within
  ``side_tolerance_px`` (in formation), so reaching it sooner earns more.
Success of ball i: both its sides within ``side_tolerance_px`` of the target. ``info`` reports
``side_lengths`` (3,) pixel, ``triangle_area`` pixel^2, ``side_error`` (max |s - target|, pixel)
and ``centroid`` (2,) pixel.

Default target: the equilibrium of the Table II formation field (Eq. 25 with c_v = 1.5, r_v = 150,
sigma_v^2 = 1.96), side about 4.12 pixel (area 7.36 pixel^2), NOTES.md item 5; the paper reports
3.8 pixel (``PAPER_SIDE_PX``) and area 6.25 pixel^2.
"""

from __future__ import annotations

import math

import numpy as np

from ..config import check_number
from .base import Task

PAPER_SIDE_PX = 3.8
REWARD_TYPES = ("own_sides", "side_error")
PAPER_AREA_PX2 = 6.25


def equilateral_side(c_v: float, r_v: float, sigma_v2: float) -> float:
    """Side (pixel) of the equilateral triangle at rest in the three-ball field of Eq. (25).

    At a vertex the centroid attractor (Eq. 24) pulls in by 2 c_v s / sqrt(3) and the two repulsors
    (Eqs. 20-21) push out by sqrt(3) s r_v exp(-s^2 / (2 sigma_v^2)) / sigma_v^2; they balance at
    s^2 = -2 sigma_v^2 ln(2 c_v sigma_v^2 / (3 r_v))."""
    ratio = 2.0 * c_v * sigma_v2 / (3.0 * r_v)
    if not 0.0 < ratio < 1.0:
        raise ValueError(f"no equilibrium triangle: need 0 < 2 c_v sigma_v^2 / (3 r_v) < 1, got {ratio:.4g}")
    return math.sqrt(-2.0 * sigma_v2 * math.log(ratio))


FORMATION_SIDE_PX = equilateral_side(1.5, 150.0, 1.96)  # Table II, ~4.124 pixel


def side_lengths(positions: np.ndarray) -> np.ndarray:
    """(..., 3) side lengths |p0 - p1|, |p1 - p2|, |p2 - p0| (pixel) of triangles (..., 3, 2)."""
    p = np.asarray(positions, dtype=float)
    return np.linalg.norm(p - np.roll(p, -1, axis=-2), axis=-1)


def triangle_area(positions: np.ndarray) -> np.ndarray:
    """(...) area (pixel^2) of triangles (..., 3, 2)."""
    p = np.asarray(positions, dtype=float)
    a, b = p[..., 1, :] - p[..., 0, :], p[..., 2, :] - p[..., 0, :]
    return 0.5 * np.abs(a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0])


class FormationTask(Task):
    name = "formation"
    n_agents_required = 3
    formation = True
    metric_info = {
        **Task.metric_info,
        "time_to_formation": ("time to formation", "s"),
        "side_error": ("side error", "pixel"),
        "area_error": ("area error", "pixel^2"),
        "side_mean": ("mean side", "pixel"),
        "area_mean": ("mean area", "pixel^2"),
    }

    def __init__(
        self,
        rows=10,
        cols=10,
        n_agents=3,
        obstacles=(),
        target_side_px=FORMATION_SIDE_PX,
        side_tolerance_px=0.5,
        corner_margin_px=1.5,
        jitter_px=0.25,
        start=None,
        reward_type="own_sides",
        formation_bonus=1.0,
    ):
        if n_agents != self.n_agents_required:
            raise ValueError(f"the formation task needs exactly 3 balls, got {n_agents}")
        super().__init__(rows, cols, n_agents, obstacles)
        self.target_side_px = check_number("task_params.target_side_px", target_side_px, 0, low_open=True)
        self.side_tolerance_px = check_number("task_params.side_tolerance_px", side_tolerance_px, 0, low_open=True)
        self.corner_margin_px = self._check_margin(corner_margin_px, "task_params.corner_margin_px")
        self.jitter_px = check_number("task_params.jitter_px", jitter_px, 0, self.corner_margin_px)
        if self.jitter_px >= self.corner_margin_px:
            raise ValueError("need 0 <= task_params.jitter_px < corner_margin_px (starts stay on the surface)")
        self.start = self._option_points(None, "start", start)
        if reward_type not in REWARD_TYPES:
            raise ValueError(f"task_params.reward_type must be one of {REWARD_TYPES}, got {reward_type!r}")
        self.reward_type = reward_type
        self.formation_bonus = check_number("task_params.formation_bonus", formation_bonus, 0)

    def corners(self) -> np.ndarray:
        """(4, 2) the start corners, ``corner_margin_px`` in from each edge (pixel)."""
        m = self.corner_margin_px
        return np.array([[m, m], [self.rows - m, m], [self.rows - m, self.cols - m], [m, self.cols - m]])

    def draw_batch(self, draw, options=None):
        start = self._option_points(self._check_options(options), "start", self.start)
        if start is not None:
            return np.broadcast_to(start, (draw.k, *start.shape)).copy(), {}
        chosen = np.argsort(draw.random((4,)), axis=1)[:, :3]  # three of the four corners, in random order
        jitter = draw.uniform(-self.jitter_px, self.jitter_px, (3, 2))
        return self.corners()[chosen] + jitter, {}

    def side_errors(self, positions) -> np.ndarray:
        """(..., 3) |s - target| per side (pixel), side k joining balls k and k+1 (mod 3)."""
        return np.abs(side_lengths(positions) - self.target_side_px)

    def reward(self, episode, positions, velocities):
        e = self.side_errors(positions)
        if self.reward_type == "side_error":
            shared = -e.max(axis=-1) + self.formation_bonus * (e < self.side_tolerance_px).all(axis=-1)
            return np.repeat(shared[..., None], self.n_agents, axis=-1)
        # ball i owns sides i (to i+1) and i-1 (from i-1)
        return -0.5 * (e + np.roll(e, 1, axis=-1))

    def success(self, episode, positions, velocities):
        ok = self.side_errors(positions) < self.side_tolerance_px
        return ok & np.roll(ok, 1, axis=-1)

    def metadata(self, episode=None):
        return {
            **super().metadata(episode),
            "target_side": self._plain(self.target_side_px),
            "formation_tolerance_px": self._plain(self.side_tolerance_px),
        }

    @classmethod
    def trajectory_metrics(cls, traj, params, *, success_radius=None, settle_window_s=1.0):
        """Totals and contacts, then (three balls) time_to_formation, side and area errors against the
        stored ``target_side`` (pixel; area: the equilateral one unless ``target_area`` is stored)."""
        from ..evaluation import metrics as M

        out = super().trajectory_metrics(traj, params, success_radius=success_radius, settle_window_s=settle_window_s)
        side = params.get("target_side")
        if side and traj.n_agents == 3:
            area = params.get("target_area", M.equilateral_area(side))
            tol = params.get("formation_tolerance_px", 0.5)
            out.update(M.formation_metrics(traj, side, area, tol, settle_window_s))
        return out

    @classmethod
    def plots(cls, trajectories, params, out, title):
        """Three balls: each policy's side lengths and area over time (``formation_<policy>.png``)."""
        from ..evaluation import plots as P

        first = next(iter(trajectories.values()))[0]
        if not params.get("target_side") or first.n_agents != 3:
            return []
        return [
            P.fig_formation(
                ts, out / f"formation_{P.safe_name(name)}.png", params["target_side"], params.get("target_area", np.nan)
            )
            for name, ts in trajectories.items()
        ]

    def metrics(self, episode, positions, velocities):
        return {
            "side_lengths": side_lengths(positions),
            "triangle_area": triangle_area(positions),
            "side_error": self.side_errors(positions).max(axis=-1),
            "centroid": np.mean(positions, axis=-2),
        }
