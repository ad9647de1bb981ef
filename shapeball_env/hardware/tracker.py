"""Ball detection by colour in camera frames (OpenCV), and the tracker that turns detections into
surface positions and velocities.

``ColourRange``: one or more HSV boxes (OpenCV scale: H 0-179, S and V 0-255); red wraps around
hue 0, so its range is two boxes. ``detect_balls`` thresholds each colour, keeps connected blobs
whose area lies within ``area_tolerance`` of the expected ball area and that fill their bounding
box like a disc (pi/4 +- 0.2), and returns the sub-pixel
centroid (image moments) of the blob closest to the previous position. ``BallTracker`` maps the
centroids to surface pixels (undistortion, homography, parallax; see ``homography``) and estimates
velocities with the paper's filter (Eqs. 26-28) at the camera rate, one filter per ball, restarted
when a ball reappears.
"""

from __future__ import annotations

import colorsys
from collections.abc import Callable
from dataclasses import dataclass
from typing import cast

import cv2
import numpy as np

from ..config import BALL_COLOURS
from ..sensing import WeightedVelocityFilter
from .homography import apply_homography, correct_parallax, undistort_points


@dataclass(frozen=True)
class ColourRange:
    """HSV boxes [(lo (h, s, v), hi (h, s, v)), ...] whose union is the colour."""

    boxes: tuple[tuple[tuple[int, int, int], tuple[int, int, int]], ...]

    @property
    def is_white(self) -> bool:
        """A low-saturation colour: located by value, not saturation."""
        return max(hi[1] for _, hi in self.boxes) < 100

    def mask(self, hsv: np.ndarray) -> np.ndarray:
        m = None
        for lo, hi in self.boxes:
            part = cv2.inRange(hsv, np.array(lo, np.uint8), np.array(hi, np.uint8))
            m = part if m is None else cv2.bitwise_or(m, part)
        return cast(np.ndarray, m)

    def to_list(self) -> list:
        return [[list(lo), list(hi)] for lo, hi in self.boxes]

    @classmethod
    def from_list(cls, boxes) -> ColourRange:
        return cls(cast(tuple, tuple((tuple(int(v) for v in lo), tuple(int(v) for v in hi)) for lo, hi in boxes)))

    @classmethod
    def around_hue(cls, hue: float, half_width: float, s_min: int, v_min: int) -> ColourRange:
        """Boxes for hue +- half_width (OpenCV units), split in two where they wrap past 0 or 179."""
        lo, hi = hue - half_width, hue + half_width
        boxes = []
        if lo < 0:
            boxes.append(((int(round(lo + 180)), s_min, v_min), (179, 255, 255)))
            lo = 0
        if hi > 179:
            boxes.append(((0, s_min, v_min), (int(round(hi - 180)), 255, 255)))
            hi = 179
        boxes.append(((int(round(lo)), s_min, v_min), (int(round(hi)), 255, 255)))
        return cls(tuple(boxes))


def hsv_of(rgb: tuple[int, int, int]) -> tuple[float, float, float]:
    """OpenCV-scale HSV (H 0-179, S, V 0-255) of an RGB colour."""
    h, s, v = colorsys.rgb_to_hsv(*(c / 255 for c in rgb))
    return h * 180.0, s * 255.0, v * 255.0


def default_range(colour: str, half_width: float = 10.0) -> ColourRange:
    """A starting range for a named ball colour (``config.BALL_COLOURS``): hue +- half_width at
    saturation and value >= 110; white: saturation <= 50 and value >= 200."""
    h, s, v = hsv_of(BALL_COLOURS[colour])
    if s < 60:
        return ColourRange((((0, 0, 200), (179, 50, 255)),))
    return ColourRange.around_hue(h, half_width, 110, 110)


@dataclass
class Detection:
    """Per-ball image centroids (n, 2) image pixels (NaN where not found) and found flags (n,)."""

    centroids: np.ndarray
    found: np.ndarray


def detect_balls(
    frame_bgr: np.ndarray,
    ranges: list[ColourRange],
    expected_area_px: np.ndarray | float,
    area_tolerance: float = 0.5,
    previous: np.ndarray | None = None,
) -> Detection:
    """Find each colour's ball. ``expected_area_px``: ball area in image pixels (scalar or per ball);
    a blob counts when its area is within [1 - tol, 1 + tol] times it."""
    hsv = cv2.cvtColor(frame_bgr, cv2.COLOR_BGR2HSV)
    n = len(ranges)
    areas = np.broadcast_to(np.asarray(expected_area_px, dtype=float), (n,))
    out = np.full((n, 2), np.nan)
    found = np.zeros(n, dtype=bool)
    kernel = np.ones((3, 3), np.uint8)
    for i, rng in enumerate(ranges):
        mask = cv2.morphologyEx(rng.mask(hsv), cv2.MORPH_OPEN, kernel)
        count, labels, stats, centroids = cv2.connectedComponentsWithStats(mask, connectivity=8)
        best, best_score = -1, np.inf
        for k in range(1, count):
            area = stats[k, cv2.CC_STAT_AREA]
            if not (1 - area_tolerance) * areas[i] <= area <= (1 + area_tolerance) * areas[i]:
                continue
            fill = area / max(stats[k, cv2.CC_STAT_WIDTH] * stats[k, cv2.CC_STAT_HEIGHT], 1)
            if abs(fill - np.pi / 4) > 0.2:  # not disc-like (a frame, a stripe, a square patch)
                continue
            if previous is not None and np.all(np.isfinite(previous[i])):
                score = float(np.hypot(*(centroids[k] - previous[i])))
            else:
                score = abs(area - areas[i])
            if score < best_score:
                best, best_score = k, score
        if best > 0:
            out[i], found[i] = _refine(hsv, labels, stats[best], best, rng.is_white), True
    return Detection(out, found)


def _refine(hsv: np.ndarray, labels: np.ndarray, stat: np.ndarray, label: int, white: bool) -> np.ndarray:
    """Sub-pixel centroid: saturation-weighted (value-weighted for white) mean over the blob dilated
    by 2 pixels, so that anti-aliased edge pixels count by their coverage."""
    x, y, w, h = (int(v) for v in stat[:4])
    x0, y0 = max(x - 3, 0), max(y - 3, 0)
    x1, y1 = min(x + w + 3, hsv.shape[1]), min(y + h + 3, hsv.shape[0])
    blob = (labels[y0:y1, x0:x1] == label).astype(np.uint8)
    region = cv2.dilate(blob, np.ones((5, 5), np.uint8)).astype(bool)
    weight = hsv[y0:y1, x0:x1, 2 if white else 1].astype(np.float64) * region
    if white:
        weight = np.maximum(
            weight - np.median(weight[region & ~blob.astype(bool)]) if (region & ~blob.astype(bool)).any() else weight,
            0,
        )
    total = weight.sum()
    vv, uu = np.mgrid[y0:y1, x0:x1]
    return np.array([(weight * uu).sum() / total, (weight * vv).sum() / total])


class BallTracker:
    """Detections -> surface positions (pixel) and Eq. (26-28) velocities (pixel/s) per frame."""

    def __init__(
        self,
        ranges: list[ColourRange],
        homography: np.ndarray,
        expected_area_px: np.ndarray | float,
        rate_hz: float,
        ball_radius_mm: float,
        camera_xy_px=None,
        camera_height_mm: float | None = None,
        camera_matrix: np.ndarray | None = None,
        dist_coeffs: np.ndarray | None = None,
        area_tolerance: float = 0.5,
    ):
        self.ranges, self.H = list(ranges), np.asarray(homography, dtype=float)
        self.expected_area_px, self.area_tolerance = expected_area_px, area_tolerance
        self.ball_radius_mm = ball_radius_mm
        self.camera_xy_px, self.camera_height_mm = camera_xy_px, camera_height_mm
        self.K, self.D = camera_matrix, dist_coeffs
        self.rate_hz = rate_hz
        n = len(ranges)
        self._filters = [WeightedVelocityFilter(rate_hz) for _ in range(n)]
        self.positions = np.full((n, 2), np.nan)
        self.velocities = np.zeros((n, 2))
        self.visible = np.zeros(n, dtype=bool)
        self._centroids: np.ndarray | None = None
        # optional callable (n, 2) px -> (n,) mm for the parallax height
        self.skin_height_mm: Callable[[np.ndarray], np.ndarray] | None = None

    def set_rate(self, rate_hz: float) -> None:
        """Camera rate (Hz) of the velocity filter; restarts the filters."""
        self.rate_hz = float(rate_hz)
        self._filters = [WeightedVelocityFilter(self.rate_hz) for _ in self.ranges]
        self.velocities[:] = 0.0

    def reset(self) -> None:
        for f in self._filters:
            f.reset()
        self.velocities[:] = 0.0
        self._centroids = None

    def update(self, frame_bgr: np.ndarray) -> None:
        det = detect_balls(frame_bgr, self.ranges, self.expected_area_px, self.area_tolerance, self._centroids)
        found = det.found
        pts = undistort_points(det.centroids[found], self.K, self.D)
        xy = apply_homography(self.H, pts)
        if self.camera_height_mm and len(xy):
            z = np.full(len(xy), self.ball_radius_mm)
            if self.skin_height_mm is not None:
                z = z + self.skin_height_mm(xy)
            xy = correct_parallax(xy, z, self.camera_xy_px, self.camera_height_mm)
        new_pos = self.positions.copy()
        new_pos[found] = xy
        for i in range(len(self.ranges)):
            if found[i]:
                if not self.visible[i]:
                    self._filters[i].reset()
                self.velocities[i] = self._filters[i].update(new_pos[i][None])[0]
        self.positions, self.visible = new_pos, found.copy()
        if self._centroids is None:
            self._centroids = det.centroids.copy()
        else:
            self._centroids[found] = det.centroids[found]
