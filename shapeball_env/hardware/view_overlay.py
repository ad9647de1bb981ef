"""The live view's picture: the camera frame with what the host believes drawn on it, and the
commanded surface beside it.

On the frame (through the calibration: homography, parallax of the ball centre, lens): each tracked
ball as a magenta ring and cross (``TRACKED_BGR``), its velocity as a yellow arrow (where it will be
in ``ARROW_S`` s), each goal as a green cross. The panel on the right: the command (mm, the colour
map from 0 to the height limit, its scale beside it) with the tracked balls and the goals at their
surface positions, on axes in surface pixels (x right, y up). Below: a strip of each ball's speed
(pixel/s) and distance to its goal (pixel) over the last ``HISTORY_S`` s (``history``), then lines of
text (loop timing). Positions in surface pixels, velocities pixel/s.
"""

from __future__ import annotations

import cv2
import numpy as np

from .hardware_config import HardwareConfig
from .homography import add_parallax, apply_homography, distort_points

TRACKED_BGR = (255, 0, 255)
VELOCITY_BGR = (0, 230, 255)
GOAL_BGR = (0, 220, 0)
ARROW_S = 0.5
HISTORY_S = 10.0
STRIP_PX = 150
AXIS_BGR = (170, 170, 170)
BACKGROUND = 16
# one colour per ball in the strip (never the tracked marker's magenta)
BALL_BGR = [(0, 165, 255), (255, 200, 0), (90, 90, 255), (230, 230, 230), (0, 220, 220)]
TEXT_ROW_PX = 16


class SurfaceToImage:
    """Surface pixel -> camera image pixel for points ``z_mm`` above the flat skin (the inverse of the
    tracker's chain: parallax, inverse homography, lens distortion)."""

    def __init__(self, hw: HardwareConfig):
        cal, cam = hw.calibration, hw.camera
        self.H_inv = np.linalg.inv(np.array(cal.homography, float))
        self.camera_xy_px, self.camera_height_mm = cal.camera_xy_px, cal.camera_height_mm
        self.K = None if cam.camera_matrix is None else np.array(cam.camera_matrix, float)
        self.D = None if cam.dist_coeffs is None else np.array(cam.dist_coeffs, float)

    def __call__(self, xy_px: np.ndarray, z_mm: float = 0.0) -> np.ndarray:
        xy = np.asarray(xy_px, float).reshape(-1, 2)
        if self.camera_height_mm and z_mm:
            xy = add_parallax(xy, z_mm, self.camera_xy_px, self.camera_height_mm)
        return distort_points(apply_homography(self.H_inv, xy), self.K, self.D)


def _cross(img, uv, size, colour, thickness=1):
    u, v = (int(round(c)) for c in uv)
    cv2.line(img, (u - size, v), (u + size, v), colour, thickness, cv2.LINE_AA)
    cv2.line(img, (u, v - size), (u, v + size), colour, thickness, cv2.LINE_AA)


def _text(img, text, org, scale=0.4, colour=(220, 220, 220), anchor="left"):
    (w, h), _ = cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, scale, 1)
    x, y = org
    x = {"left": x, "right": x - w, "centre": x - w // 2}[anchor]
    cv2.putText(img, text, (int(x), int(y + h // 2)), cv2.FONT_HERSHEY_SIMPLEX, scale, colour, 1, cv2.LINE_AA)


def _nice_top(v: float) -> float:
    """The smallest of 1, 2, 5 x 10^k at or above v (an axis' upper end), at least 1."""
    if not np.isfinite(v) or v <= 1.0:
        return 1.0
    k = 10 ** np.floor(np.log10(v))
    return float(next(m * k for m in (1, 2, 5, 10) if m * k >= v))


def surface_panel(
    command_mm: np.ndarray,
    max_height_mm: float,
    positions: np.ndarray,
    visible: np.ndarray,
    goals: np.ndarray | None,
    height_px: int,
) -> np.ndarray:
    """The command as a colour map on axes in surface pixels, with its scale in mm (BGR, ``height_px`` tall)."""
    rows, cols = command_mm.shape
    top, bottom, left, gap, bar = 20, 34, 36, 14, 16
    cell = (height_px - top - bottom) / cols
    pw, ph = int(round(rows * cell)), int(round(cols * cell))
    width = left + pw + gap + bar + 46
    out = np.full((height_px, width, 3), BACKGROUND, np.uint8)
    level = np.clip(command_mm / max_height_mm * 255, 0, 255).astype(np.uint8)
    heat = cv2.applyColorMap(np.flipud(level.T), cv2.COLORMAP_VIRIDIS)
    panel = cv2.resize(heat, (pw, ph), interpolation=cv2.INTER_NEAREST)

    def on_panel(xy):
        return int(round(xy[0] * cell)), int(round((cols - xy[1]) * cell))

    for p, vis in zip(positions, visible):
        if np.all(np.isfinite(p)):
            cv2.circle(panel, on_panel(p), max(int(cell / 3), 3), TRACKED_BGR if vis else (120, 120, 120), 2)
    for g in [] if goals is None else goals:
        _cross(panel, on_panel(g), max(int(cell / 4), 3), GOAL_BGR, 2)
    out[top : top + ph, left : left + pw] = panel
    cv2.rectangle(out, (left - 1, top - 1), (left + pw, top + ph), AXIS_BGR, 1)
    step = max(1, int(np.ceil(max(rows, cols) / 5)))
    for x in range(0, rows + 1):
        u = left + int(round(x * cell))
        cv2.line(out, (u, top + ph), (u, top + ph + (5 if x % step == 0 else 2)), AXIS_BGR, 1)
        if x % step == 0:
            _text(out, str(x), (u, top + ph + 12), anchor="centre")
    for y in range(0, cols + 1):
        v = top + ph - int(round(y * cell))
        cv2.line(out, (left - (5 if y % step == 0 else 2), v), (left - 1, v), AXIS_BGR, 1)
        if y % step == 0:
            _text(out, str(y), (left - 8, v), anchor="right")
    _text(out, "x (px)", (left + pw // 2, top + ph + 26), anchor="centre")
    _text(out, "y (px)", (4, 8))
    # the colour scale: 0 mm at the bottom, the height limit at the top
    bx = left + pw + gap
    ramp = np.linspace(255, 0, ph).astype(np.uint8).reshape(-1, 1)
    out[top : top + ph, bx : bx + bar] = cv2.resize(
        cv2.applyColorMap(ramp, cv2.COLORMAP_VIRIDIS), (bar, ph), interpolation=cv2.INTER_NEAREST
    )
    cv2.rectangle(out, (bx - 1, top - 1), (bx + bar, top + ph), AXIS_BGR, 1)
    for k in range(5):
        mm = max_height_mm * k / 4
        v = top + ph - int(round(ph * k / 4))
        cv2.line(out, (bx + bar, v), (bx + bar + 4, v), AXIS_BGR, 1)
        _text(out, f"{mm:g}", (bx + bar + 7, v))
    _text(out, "mm", (bx + bar // 2, top + ph + 12), anchor="centre")
    return out


def strip_chart(
    width_px: int,
    times_s: np.ndarray,
    values: np.ndarray,
    title: str,
    history_s: float = HISTORY_S,
    height_px: int = STRIP_PX,
) -> np.ndarray:
    """``values`` (k, n balls) against ``times_s`` (k,) s before now, over the last ``history_s`` s
    (NaN: unknown, a gap in the line), on axes from 0 to a round top."""
    out = np.full((height_px, width_px, 3), BACKGROUND, np.uint8)
    top, bottom, left, right = 20, 26, 46, 12
    pw, ph = width_px - left - right, height_px - top - bottom
    values = np.asarray(values, float).reshape(len(times_s), -1)
    finite = values[np.isfinite(values)]
    y_top = _nice_top(float(finite.max()) * 1.05 if finite.size else 0.0)
    cv2.rectangle(out, (left - 1, top - 1), (left + pw, top + ph), AXIS_BGR, 1)
    _text(out, title, (left, 9))
    for k in range(3):
        v = top + ph - int(round(ph * k / 2))
        cv2.line(out, (left - 4, v), (left - 1, v), AXIS_BGR, 1)
        if k:
            cv2.line(out, (left, v), (left + pw - 1, v), (50, 50, 50), 1)
        _text(out, f"{y_top * k / 2:g}", (left - 7, v), anchor="right")
    n_ticks = int(history_s // 2)
    for k in range(n_ticks + 1):
        t = -history_s + k * history_s / n_ticks
        u = left + int(round(pw * (t + history_s) / history_s))
        cv2.line(out, (u, top + ph), (u, top + ph + 4), AXIS_BGR, 1)
        _text(
            out,
            f"{t:g} s" if k == n_ticks else f"{t:g}",
            (u, top + ph + 12),
            anchor="right" if k == n_ticks else "centre",
        )

    times_s = np.asarray(times_s, float)
    xs = left + np.round(pw * (np.clip(times_s, -history_s, 0) + history_s) / history_s)
    shown = times_s >= -history_s
    for k in range(values.shape[1]):
        y = values[:, k]
        ys = top + ph - np.round(ph * np.clip(np.nan_to_num(y / y_top), 0, 1))
        ok = shown & np.isfinite(y)
        # one polyline per run of known values (an unknown one is a gap)
        edges = np.flatnonzero(np.diff(np.r_[0, ok.astype(np.int8), 0]))
        runs = [np.c_[xs[a:b], ys[a:b]].astype(np.int32) for a, b in zip(edges[::2], edges[1::2])]
        cv2.polylines(out, runs, False, BALL_BGR[k % len(BALL_BGR)], 2, cv2.LINE_AA)
    return out


def draw_view(
    frame_bgr: np.ndarray,
    to_image: SurfaceToImage,
    ball_z_mm: float,
    positions: np.ndarray,
    velocities: np.ndarray,
    visible: np.ndarray,
    goals: np.ndarray | None,
    command_mm: np.ndarray,
    max_height_mm: float,
    lines: list[str],
    history: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
    history_s: float = HISTORY_S,
) -> np.ndarray:
    """The annotated frame | surface panel, the strip of ``history`` = (times s before now (k,),
    speeds pixel/s (k, n), distances to goal pixel (k, n)) below, then ``lines`` of text (BGR)."""
    img = frame_bgr.copy()
    for p, v, vis in zip(positions, velocities, visible):
        if not np.all(np.isfinite(p)):
            continue
        uv = to_image(p, ball_z_mm)[0]
        colour = TRACKED_BGR if vis else (120, 120, 120)
        cv2.circle(img, tuple(int(round(c)) for c in uv), 12, colour, 2, cv2.LINE_AA)
        _cross(img, uv, 5, colour)
        if vis and np.all(np.isfinite(v)) and np.linalg.norm(v) > 0.05:
            tip = to_image(p + ARROW_S * np.asarray(v), ball_z_mm)[0]
            cv2.arrowedLine(
                img,
                tuple(int(round(c)) for c in uv),
                tuple(int(round(c)) for c in tip),
                VELOCITY_BGR,
                2,
                cv2.LINE_AA,
                tipLength=0.25,
            )
    for g in [] if goals is None else goals:
        _cross(img, to_image(g, ball_z_mm)[0], 8, GOAL_BGR, 2)
    out = np.hstack([img, surface_panel(command_mm, max_height_mm, positions, visible, goals, img.shape[0])])
    if history is not None:
        t, speed, dist = history
        half = out.shape[1] // 2
        out = np.vstack(
            [
                out,
                np.hstack(
                    [
                        strip_chart(half, t, speed, "speed (px/s)", history_s),
                        strip_chart(out.shape[1] - half, t, dist, "distance to goal (px)", history_s),
                    ]
                ),
            ]
        )
    text = np.full((TEXT_ROW_PX * len(lines) + 6, out.shape[1], 3), BACKGROUND, np.uint8)
    for k, line in enumerate(lines):
        cv2.putText(
            text, line, (6, TEXT_ROW_PX * (k + 1)), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (230, 230, 230), 1, cv2.LINE_AA
        )
    return np.vstack([out, text])
