"""Headless top-view rendering with numpy: skin heights as colour, actuator grid, balls, goals.

Image rows run from y = cols (top) to y = 0 (bottom); image columns from x = 0 to x = rows, so the
picture reads like the paper's plots. Output: uint8 (H, W, 3).
"""

from __future__ import annotations

import numpy as np

from .models.skin import interpolation_matrix

# A perceptually ordered ramp (dark blue -> teal -> yellow) for 0 .. max height.
_RAMP = np.array([[38, 34, 82], [40, 90, 140], [30, 150, 140], [110, 200, 90], [250, 230, 60]], dtype=float)


def _colour_map(v: np.ndarray) -> np.ndarray:
    x = np.clip(v, 0.0, 1.0) * (len(_RAMP) - 1)
    i = np.minimum(x.astype(int), len(_RAMP) - 2)
    t = (x - i)[..., None]
    return (_RAMP[i] * (1 - t) + _RAMP[i + 1] * t).astype(np.uint8)


class TopViewRenderer:
    """Draws a display of ``rows`` x ``cols`` pixels at ``scale`` image pixels per surface pixel."""

    def __init__(self, rows: int, cols: int, max_height_mm: float, scale: int = 48, interpolation: str = "catmull-rom"):
        self.rows, self.cols, self.scale, self.max_height_mm = rows, cols, scale, max_height_mm
        xs = (np.arange(rows * scale) + 0.5) / scale
        ys = (np.arange(cols * scale) + 0.5) / scale
        self._wx = interpolation_matrix(rows, xs, interpolation)
        self._wy = interpolation_matrix(cols, ys, interpolation)
        yy, xx = np.mgrid[0 : cols * scale, 0 : rows * scale]
        self._px_x = (xx + 0.5) / scale  # surface x of each image pixel
        self._px_y = cols - (yy + 0.5) / scale

    def render(self, heights_mm: np.ndarray, balls=(), goals=(), rings=(), ball_radius_px: float = 1 / 3) -> np.ndarray:
        """Image of the surface.

        heights_mm: (rows, cols) actuator heights; balls: [(xy_px, rgb)]; goals: [(xy_px, rgb)] drawn
        as crosshair rings; rings: [(centre_px, radius_px, rgb)] thin circles (e.g. a limit-cycle band).
        """
        surf = self._wx @ np.asarray(heights_mm, dtype=float) @ self._wy.T  # (x, y)
        img = _colour_map(surf.T[::-1] / self.max_height_mm).copy()
        s = self.scale
        img[:, ::s] = img[:, ::s] // 2 + 70  # actuator borders
        img[::s, :] = img[::s, :] // 2 + 70
        for centre, radius, rgb in rings:
            self._annulus(img, centre, radius - 0.03, radius + 0.03, rgb)
        for xy, rgb in goals:
            self._annulus(img, xy, 0.32, 0.42, rgb)
            self._cross(img, xy, 0.5, rgb)
        for xy, rgb in balls:
            self._annulus(img, xy, 0.0, ball_radius_px + 0.06, (15, 15, 15))
            self._annulus(img, xy, 0.0, ball_radius_px, rgb)
        return img

    def _window(self, xy, reach):
        s = self.scale
        x0, y0 = xy[0] * s, (self.cols - xy[1]) * s
        r = int(np.ceil(reach * s)) + 1
        cols = slice(max(int(x0) - r, 0), min(int(x0) + r, self.rows * s))
        rows = slice(max(int(y0) - r, 0), min(int(y0) + r, self.cols * s))
        return rows, cols

    def _annulus(self, img, xy, r_in, r_out, rgb):
        if not np.all(np.isfinite(xy)):
            return
        win = self._window(xy, r_out)
        d = np.hypot(self._px_x[win] - xy[0], self._px_y[win] - xy[1])
        img[win][(d >= r_in) & (d <= r_out)] = rgb

    def _cross(self, img, xy, half, rgb):
        if not np.all(np.isfinite(xy)):
            return
        win = self._window(xy, half)
        dx, dy = np.abs(self._px_x[win] - xy[0]), np.abs(self._px_y[win] - xy[1])
        w = 0.6 / self.scale
        img[win][((dx <= w) & (dy <= half)) | ((dy <= w) & (dx <= half))] = rgb
