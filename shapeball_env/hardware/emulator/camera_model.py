"""The emulator's camera: a pinhole view of the display rendered with OpenCV.

A static background (dark skin, actuator grid, four ArUco markers DICT_4X4_50 ids 0-3 just outside
the surface corners, at known surface positions) is drawn in a top view and warped once by the
surface -> image homography. Each frame adds the balls as anti-aliased discs at sub-pixel centres,
seen with the parallax of their centre above the skin (``homography.add_parallax``), then applies
optional lens distortion (OpenCV model: ``k1`` alone, or the full ``dist_coeffs``) and Gaussian
pixel noise. ``view_of_plane`` renders any flat texture (a calibration board) through the same lens.
"""

from __future__ import annotations

import cv2
import numpy as np

from ...config import BALL_COLOURS
from ..calibration import ARUCO_DICT, MARKER_SIDE_PX, marker_corners_surface
from ..homography import add_parallax, apply_homography, undistort_points


class CameraModel:
    """Renders (height, width, 3) BGR frames of the display."""

    def __init__(
        self,
        rows: int,
        cols: int,
        pitch_mm: float,
        ball_radius_mm: float,
        width: int = 480,
        height: int = 400,
        camera_height_mm: float = 1000.0,
        tilt: float = 0.04,
        k1: float = 0.0,
        noise_std: float = 0.0,
        seed: int = 0,
        dist_coeffs=None,
    ):
        self.rows, self.cols, self.pitch_mm = rows, cols, pitch_mm
        self.ball_radius_mm = ball_radius_mm
        self.width, self.height = width, height
        self.camera_height_mm = camera_height_mm
        self.camera_xy_px = np.array([rows / 2, cols / 2])
        self.noise_std = noise_std
        self._rng = np.random.default_rng(seed)
        self._noise = (
            np.rint(self._rng.normal(0.0, noise_std, (8, height, width, 3))).astype(np.int16) if noise_std > 0 else None
        )
        # surface -> image: the display fills ~72 % of the frame's height (markers fit); slight keystone (tilt)
        s = 0.72 * min(width / rows, height / cols)
        cx, cy = width / 2, height / 2
        hw, hh = rows * s / 2, cols * s / 2
        surf = np.array([[0, 0], [rows, 0], [rows, cols], [0, cols]], dtype=np.float64)
        img = np.array(
            [
                [cx - hw * (1 + tilt), cy + hh],
                [cx + hw * (1 + tilt), cy + hh],
                [cx + hw * (1 - tilt), cy - hh],
                [cx - hw * (1 - tilt), cy - hh],
            ]
        )
        self.H_surface_to_image = cv2.getPerspectiveTransform(surf.astype(np.float32), img.astype(np.float32))
        self.H_image_to_surface = np.linalg.inv(self.H_surface_to_image)
        self.H_image_to_surface /= self.H_image_to_surface[2, 2]
        f = float(max(width, height))
        self.camera_matrix = np.array([[f, 0, cx], [0, f, cy], [0, 0, 1.0]])
        self.dist_coeffs = np.array([k1, 0.0, 0.0, 0.0, 0.0] if dist_coeffs is None else dist_coeffs, dtype=float)
        self.distorts = bool(np.any(self.dist_coeffs))
        self._background = self._draw_background()
        self._maps = self._distortion_maps() if self.distorts else None

    # -- static parts -------------------------------------------------------------------------------
    def _draw_background(self) -> np.ndarray:
        m, s = 1.5, 40  # top view: margin (surface pixels) and image pixels per surface pixel
        W, Hh = int((self.rows + 2 * m) * s), int((self.cols + 2 * m) * s)
        top = np.full((Hh, W, 3), 25, np.uint8)

        def to_top(x, y):
            return ((x + m) * s, (self.cols + m - y) * s)

        x0, y0 = to_top(0, self.cols)
        x1, y1 = to_top(self.rows, 0)
        cv2.rectangle(top, (int(x0), int(y0)), (int(x1), int(y1)), (70, 70, 70), -1)
        for i in range(self.rows + 1):
            u = int(to_top(i, 0)[0])
            cv2.line(top, (u, int(y0)), (u, int(y1)), (85, 85, 85), 1)
        for j in range(self.cols + 1):
            v = int(to_top(0, j)[1])
            cv2.line(top, (int(x0), v), (int(x1), v), (85, 85, 85), 1)
        dictionary = cv2.aruco.getPredefinedDictionary(ARUCO_DICT)
        side = int(MARKER_SIDE_PX * s)
        for k, corners in marker_corners_surface(self.rows, self.cols).items():
            u, v = (int(round(c)) for c in to_top(*corners[0]))
            quiet = side // 4
            cv2.rectangle(
                top,
                (int(u) - quiet, int(v) - quiet),
                (int(u) + side + quiet, int(v) + side + quiet),
                (255, 255, 255),
                -1,
            )
            top[int(v) : int(v) + side, int(u) : int(u) + side] = cv2.cvtColor(
                cv2.aruco.generateImageMarker(dictionary, k, side), cv2.COLOR_GRAY2BGR
            )
        # top view pixel centre (u, v) -> surface; a shape drawn from pixel index k starts at k - 0.5
        top_to_surface = np.array([[1 / s, 0, 0.5 / s - m], [0, -1 / s, self.cols + m - 0.5 / s], [0, 0, 1]])
        warp = self.H_surface_to_image @ top_to_surface
        return cv2.warpPerspective(top, warp, (self.width, self.height), flags=cv2.INTER_AREA, borderValue=(20, 20, 20))

    def _distortion_maps(self):
        """For each pixel of the distorted frame, where it lies in the ideal (pinhole) render."""
        v, u = np.mgrid[0 : self.height, 0 : self.width].astype(np.float64)
        pts = np.stack([u.ravel(), v.ravel()], axis=1)
        ideal = undistort_points(pts, self.camera_matrix, self.dist_coeffs).reshape(self.height, self.width, 2)
        return cv2.convertMaps(ideal[..., 0].astype(np.float32), ideal[..., 1].astype(np.float32), cv2.CV_16SC2)

    def _lens(self, ideal: np.ndarray) -> np.ndarray:
        """An ideal (pinhole) render through the lens, with the camera's noise."""
        frame = ideal
        if self._maps is not None:
            frame = cv2.remap(frame, self._maps[0], self._maps[1], cv2.INTER_LINEAR, borderValue=(20, 20, 20))
        if self._noise is not None:  # noise_std > 0: a frame of a pre-drawn bank (fresh normals per frame cost ~6 ms)
            noise = self._noise[self._rng.integers(len(self._noise))]
            frame = cv2.add(frame, noise, dtype=cv2.CV_8U)  # saturating
        return frame

    def view_of_plane(self, texture_bgr: np.ndarray, texture_to_image: np.ndarray) -> np.ndarray:
        """A frame of a flat texture whose pixel (u, v) the ideal pinhole sees at
        ``texture_to_image`` (3x3 homography, e.g. K [r1 r2 t] scaled), through the lens."""
        ideal = cv2.warpPerspective(
            texture_bgr, texture_to_image, (self.width, self.height), flags=cv2.INTER_AREA, borderValue=(20, 20, 20)
        )
        return self._lens(ideal)

    # -- per frame ----------------------------------------------------------------------------------
    def ball_image_points(self, positions_px: np.ndarray, height_mm: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Ideal-image centres (n, 2) and radii (n,) in image pixels of balls at surface positions."""
        apparent = add_parallax(positions_px, height_mm, self.camera_xy_px, self.camera_height_mm)
        centres = apply_homography(self.H_surface_to_image, apparent)
        r_px = (
            self.ball_radius_mm
            / self.pitch_mm
            * self.camera_height_mm
            / (self.camera_height_mm - np.asarray(height_mm, float))
        )
        ex = apply_homography(self.H_surface_to_image, apparent + np.stack([r_px, np.zeros_like(r_px)], 1))
        ey = apply_homography(self.H_surface_to_image, apparent + np.stack([np.zeros_like(r_px), r_px], 1))
        radii = 0.5 * (np.linalg.norm(ex - centres, axis=1) + np.linalg.norm(ey - centres, axis=1))
        return centres, radii

    def render(
        self, positions_px: np.ndarray, skin_height_mm: np.ndarray, colours: list[str], visible: np.ndarray
    ) -> np.ndarray:
        """Frame with balls (centre at skin_height_mm + radius) whose ``visible`` is True."""
        frame = self._background.copy()
        z = np.asarray(skin_height_mm, float) + self.ball_radius_mm
        centres, radii = self.ball_image_points(np.asarray(positions_px, float), z)
        shift = 4
        for c, r, colour, vis in zip(centres, radii, colours, visible):
            if not vis or not np.all(np.isfinite(c)):
                continue
            rgb = BALL_COLOURS[colour]
            cv2.circle(
                frame,
                (int(round(c[0] * 2**shift)), int(round(c[1] * 2**shift))),
                int(round(r * 2**shift)),
                (rgb[2], rgb[1], rgb[0]),
                -1,
                cv2.LINE_AA,
                shift,
            )
        return self._lens(frame)

    def ball_area_px(self) -> float:
        """Image area of a ball resting on the flat skin at the surface centre (pixel^2)."""
        _, r = self.ball_image_points(self.camera_xy_px[None], np.array([self.ball_radius_mm]))
        return float(np.pi * r[0] ** 2)
