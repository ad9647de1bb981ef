"""Lens calibration: the camera matrix and distortion coefficients (OpenCV model) from views of a
checkerboard or a ChArUco board held at several poses.

``Board.parse("checkerboard:9x7:25")`` (9 x 7 squares of 25 mm) or
``Board.parse("charuco:7x5:30:22[:DICT_4X4_50]")`` (7 x 5 squares of 30 mm, markers of 22 mm);
``board.detect(frame)`` gives the sub-pixel image corners and their board coordinates (mm, z = 0)
or None; ``board.image(px_per_mm)`` draws it (to print, or for the emulator's synthetic views).
``calibrate_lens(views, image_size)`` fits ``LensModel`` (K, distortion k1 k2 p1 p2 k3, RMS
reprojection error in image pixels) with ``cv2.calibrateCameraExtended``. Views should cover the whole
image, the corners included, at tilts of 20-40 degrees; 10-20 views are plenty. The tracker then
undistorts ball centroids before the homography (``homography.undistort_points``).

A degenerate view set fits a wrong lens with a low RMS (three copies of one view: focal 375 px for 480),
so ``calibrate_lens`` refuses one: views whose common corners lie within ``DUPLICATE_PX`` (RMS, image
pixels) of an earlier view's count once (``LensModel.duplicates`` says how many were dropped), at least 3
distinct views are needed, together covering ``MIN_COVERAGE`` of the image (the union of the boards'
outlines), at least 2 of them tilted by ``MIN_TILT_DEG`` or more in the fit (face-on views leave the
focal length free: 9 face-on views fitted 1037 px for 480), and the fit must pin the focal length and
the principal point down to ``MAX_SIGMA`` of the image width (1-sigma from OpenCV's covariance).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

MARGIN_SQUARES = 1.0
"""White border drawn around a board, in squares (a quiet zone for the detectors)."""
DUPLICATE_PX = 1.0
"""Two views whose common corners are within this RMS distance (image pixels) show one pose."""
MIN_COVERAGE = 0.2
"""Fraction of the image the distinct views' board outlines must cover together."""
MIN_TILT_DEG = 5.0
"""A view counts as tilted when the fitted board normal is this far (degrees) from the optical axis."""
MAX_SIGMA = 0.02
"""Largest 1-sigma of the focal length and the principal point, as a fraction of the image width."""


@dataclass(frozen=True)
class Board:
    """kind 'checkerboard' or 'charuco'; squares along x (cols) and y (rows); square and marker side, mm."""

    kind: str
    cols: int
    rows: int
    square_mm: float
    marker_mm: float | None = None
    dictionary: str = "DICT_4X4_50"

    @classmethod
    def parse(cls, spec: str) -> Board:
        """'checkerboard:COLSxROWS:SQUARE_MM' or 'charuco:COLSxROWS:SQUARE_MM:MARKER_MM[:DICT]'."""
        parts = spec.split(":")
        try:
            kind, (cols, rows) = parts[0], (int(v) for v in parts[1].lower().split("x"))
            square = float(parts[2])
            if kind == "checkerboard" and len(parts) == 3:
                board = cls(kind, cols, rows, square)
            elif kind == "charuco" and len(parts) in (4, 5):
                board = cls(kind, cols, rows, square, float(parts[3]), *parts[4:])
            else:
                raise ValueError
        except (ValueError, IndexError):
            raise ValueError(
                "board must be 'checkerboard:COLSxROWS:SQUARE_MM' or 'charuco:COLSxROWS:SQUARE_MM:"
                f"MARKER_MM[:DICT_4X4_50]' (squares, mm), got {spec!r}"
            ) from None
        if min(cols, rows) < 3 or square <= 0 or (board.marker_mm is not None and not 0 < board.marker_mm < square):
            raise ValueError(
                f"board {spec!r}: needs at least 3 x 3 squares, a square > 0 mm and a marker smaller than its square"
            )
        if kind == "charuco" and not hasattr(cv2.aruco, board.dictionary):
            raise ValueError(f"board {spec!r}: unknown ArUco dictionary {board.dictionary}")
        return board

    def _charuco(self):
        d = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, self.dictionary))
        assert self.marker_mm is not None  # Board.parse gives a ChArUco board its marker size
        return cv2.aruco.CharucoBoard((self.cols, self.rows), self.square_mm, self.marker_mm, d)

    def inner_corners(self) -> np.ndarray:
        """Board coordinates (n, 3) mm of the inner corners, row by row (OpenCV's order)."""
        j, i = np.mgrid[1 : self.rows, 1 : self.cols]
        return np.stack([i.ravel(), j.ravel(), np.zeros(i.size)], axis=1) * self.square_mm

    def image(self, px_per_mm: float) -> np.ndarray:
        """The board with a white margin (BGR); texture pixel (u, v) is at board (u + 0.5, v + 0.5) /
        px_per_mm - margin mm (``texture_to_board``)."""
        s = int(round(self.square_mm * px_per_mm))
        if abs(s - self.square_mm * px_per_mm) > 1e-9:
            raise ValueError("px_per_mm must make a whole number of pixels per square")
        m = int(round(MARGIN_SQUARES * s))
        if self.kind == "charuco":
            inner = self._charuco().generateImage((self.cols * s, self.rows * s), marginSize=0)
        else:
            j, i = np.mgrid[0 : self.rows * s, 0 : self.cols * s] // s
            inner = np.where((i + j) % 2 == 0, 0, 255).astype(np.uint8)
        return cv2.cvtColor(cv2.copyMakeBorder(inner, m, m, m, m, cv2.BORDER_CONSTANT, value=255), cv2.COLOR_GRAY2BGR)

    def texture_to_board(self, px_per_mm: float) -> np.ndarray:
        """3x3: texture pixel -> board mm (z = 0) for ``image(px_per_mm)``."""
        m = MARGIN_SQUARES * self.square_mm
        return np.array([[1 / px_per_mm, 0, 0.5 / px_per_mm - m], [0, 1 / px_per_mm, 0.5 / px_per_mm - m], [0, 0, 1]])

    def detect(self, frame_bgr: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        """(image corners (n, 2) pixel, board corners (n, 3) mm), or None if the board is not seen."""
        gray = cv2.cvtColor(frame_bgr, cv2.COLOR_BGR2GRAY) if frame_bgr.ndim == 3 else frame_bgr
        if self.kind == "checkerboard":
            ok, corners = cv2.findChessboardCornersSB(
                gray, (self.cols - 1, self.rows - 1), flags=cv2.CALIB_CB_EXHAUSTIVE | cv2.CALIB_CB_ACCURACY
            )
            return (corners.reshape(-1, 2).astype(np.float64), self.inner_corners()) if ok else None
        corners, ids, _, _ = cv2.aruco.CharucoDetector(self._charuco()).detectBoard(gray)
        if ids is None or len(ids) < 6:
            return None
        obj = self._charuco().getChessboardCorners()[ids.ravel()]
        return corners.reshape(-1, 2).astype(np.float64), np.asarray(obj, np.float64)


@dataclass(frozen=True)
class LensModel:
    """camera_matrix (3, 3), dist_coeffs (k1 k2 p1 p2 k3), rms_px: RMS reprojection error (image
    pixels) over all corners, image_size (width, height), views used; coverage: fraction of the image
    the views' boards covered; duplicates: views dropped as repeats of another; sigma_px: 1-sigma of
    fx, fy, cx, cy (image pixels)."""

    camera_matrix: np.ndarray
    dist_coeffs: np.ndarray
    rms_px: float
    image_size: tuple[int, int]
    views: int
    coverage: float = float("nan")
    duplicates: int = 0
    sigma_px: tuple[float, float, float, float] = (float("nan"),) * 4


def distinct_views(views: list[tuple[np.ndarray, np.ndarray]]) -> list[int]:
    """Indices of the views that are no repeat of an earlier kept one (common corners within
    ``DUPLICATE_PX`` RMS, image pixels)."""
    maps = [{tuple(np.round(o, 6)): uv for uv, o in zip(img, obj)} for img, obj in views]
    kept: list[int] = []
    for i, m in enumerate(maps):
        repeat = False
        for j in kept:
            common = m.keys() & maps[j].keys()
            if common:
                d = np.array([m[k] - maps[j][k] for k in common])
                if np.sqrt(np.mean(np.sum(d * d, axis=1))) < DUPLICATE_PX:
                    repeat = True
                    break
        if not repeat:
            kept.append(i)
    return kept


def coverage(views: list[tuple[np.ndarray, np.ndarray]], image_size: tuple[int, int], cell_px: int = 4) -> float:
    """Fraction of the image inside at least one view's board outline (the convex hull of its corners)."""
    w, h = image_size
    mask = np.zeros((max(h // cell_px, 1), max(w // cell_px, 1)), np.uint8)
    for img, _ in views:
        hull = cv2.convexHull((np.asarray(img, np.float32) / cell_px).reshape(-1, 1, 2))
        cv2.fillConvexPoly(mask, np.round(hull).astype(np.int32), 1)
    return float(mask.mean())


def view_tilt_deg(rvec) -> float:
    """Angle (degrees) between a board's normal and the optical axis, from its fitted rotation."""
    R, _ = cv2.Rodrigues(np.asarray(rvec, float))
    return float(np.degrees(np.arccos(min(abs(R[2, 2]), 1.0))))


def calibrate_lens(views: list[tuple[np.ndarray, np.ndarray]], image_size: tuple[int, int]) -> LensModel:
    """Fit the lens model to ``views`` (each ``Board.detect``'s result); ValueError with fewer than 3
    distinct views, too little of the image covered, or a focal length or principal point the views
    leave uncertain (module docstring)."""
    hint = "10-20 at varied tilts (20-40 degrees) and positions, the image corners included"
    if len(views) < 3:
        raise ValueError(f"lens calibration needs the board in at least 3 views ({hint}), got {len(views)}")
    kept = distinct_views(views)
    if len(kept) < 3:
        raise ValueError(
            f"lens calibration: the {len(views)} views show the board at only {len(kept)} distinct pose(s) "
            f"(corners within {DUPLICATE_PX:g} image pixel of another view's); move and tilt the board "
            f"between views ({hint})"
        )
    distinct = [views[i] for i in kept]
    covered = coverage(distinct, image_size)
    if covered < MIN_COVERAGE:
        raise ValueError(
            f"lens calibration: the views cover {covered:.0%} of the image, at least {MIN_COVERAGE:.0%} needed; "
            f"hold the board nearer the image edges and corners ({hint})"
        )
    obj = [v[1].astype(np.float32) for v in distinct]
    img = [v[0].astype(np.float32).reshape(-1, 1, 2) for v in distinct]
    rms, K, D, rvecs, _, std, _, _ = cv2.calibrateCameraExtended(
        obj,
        img,
        (int(image_size[0]), int(image_size[1])),
        None,
        None,  # type: ignore[call-overload]
    )
    tilts = sorted((view_tilt_deg(r) for r in rvecs), reverse=True)
    if tilts[1] < MIN_TILT_DEG:
        raise ValueError(
            f"lens calibration: the board is face-on to the camera in the views (fitted tilts at most "
            f"{tilts[0]:.1f} degrees; at least 2 views at {MIN_TILT_DEG:g} degrees or more needed), which leaves "
            f"the focal length free; tilt the board 20-40 degrees ({hint})"
        )
    s = np.asarray(std, dtype=float).ravel()
    sigma = (float(s[0]), float(s[1]), float(s[2]), float(s[3]))
    limit = MAX_SIGMA * image_size[0]
    if not all(np.isfinite(sigma)) or max(sigma) > limit:
        raise ValueError(
            f"lens calibration: the views leave the focal length and principal point uncertain (1-sigma "
            f"fx {sigma[0]:.3g}, fy {sigma[1]:.3g}, cx {sigma[2]:.3g}, cy {sigma[3]:.3g} image pixels, "
            f"more than {limit:.3g}); tilt the board more and vary its position ({hint})"
        )
    return LensModel(
        K,
        D.ravel()[:5],
        float(rms),
        (int(image_size[0]), int(image_size[1])),
        len(distinct),
        covered,
        len(views) - len(kept),
        sigma,
    )
