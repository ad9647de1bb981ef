"""Lens calibration: the camera matrix and distortion coefficients (OpenCV model) from views of a
checkerboard or a ChArUco board held at several poses.

``Board.parse("checkerboard:9x7:25")`` (9 x 7 squares of 25 mm) or
``Board.parse("charuco:7x5:30:22[:DICT_4X4_50]")`` (7 x 5 squares of 30 mm, markers of 22 mm);
``board.detect(frame)`` gives the sub-pixel image corners and their board coordinates (mm, z = 0)
or None; ``board.image(px_per_mm)`` draws it (to print, or for the emulator's synthetic views).
``calibrate_lens(views, image_size)`` fits ``LensModel`` (K, distortion k1 k2 p1 p2 k3, RMS
reprojection error in image pixels) with ``cv2.calibrateCamera``. Views should cover the whole
image, the corners included, at tilts of 20-40 degrees; 10-20 views are plenty. The tracker then
undistorts ball centroids before the homography (``homography.undistort_points``).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

MARGIN_SQUARES = 1.0
"""White border drawn around a board, in squares (a quiet zone for the detectors)."""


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
    pixels) over all corners, image_size (width, height), views used."""

    camera_matrix: np.ndarray
    dist_coeffs: np.ndarray
    rms_px: float
    image_size: tuple[int, int]
    views: int


def calibrate_lens(views: list[tuple[np.ndarray, np.ndarray]], image_size: tuple[int, int]) -> LensModel:
    """Fit the lens model to ``views`` (each ``Board.detect``'s result); ValueError with fewer than 3."""
    if len(views) < 3:
        raise ValueError(
            f"lens calibration needs the board in at least 3 views (10-20 at varied tilts and "
            f"positions, the image corners included), got {len(views)}"
        )
    obj = [v[1].astype(np.float32) for v in views]
    img = [v[0].astype(np.float32).reshape(-1, 1, 2) for v in views]
    rms, K, D, _, _ = cv2.calibrateCamera(obj, img, tuple(image_size), None, None)
    return LensModel(K, D.ravel()[:5], float(rms), (image_size[0], image_size[1]), len(views))
