"""Ball states from the camera (the default ``ball_source.BallSource``): the tracker runs on every
frame in the camera thread, ``read`` takes the newest result.

Positions in surface pixels, velocities in pixel/s, times in s (time.monotonic). The parallax
correction needs the skin height under each ball: ``skin_mm()`` returns the surface heights (mm).
A ball unseen for ``ball_missing_timeout_s`` sets ``truncated_reason`` (the env truncates on it);
``restart()`` starts a new episode's bookkeeping. A lens model is used only on frames of the size it
was calibrated at (``camera.lens_image_size``); other frames are a ``CameraError``.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Sequence

import numpy as np

from ..display import BallSpec, BallState
from .ball_source import Sightings, state_from
from .camera import CameraReader
from .hardware_config import HardwareConfig
from .tracker import BallTracker, ColourRange, default_range


class BallTracking:
    """The tracking section's kind "opencv" (no options: the camera, calibration and colours sections
    configure it)."""

    def __init__(
        self, hw: HardwareConfig, balls: Sequence[BallSpec], ball_radius_mm: float, skin_mm: Callable[[], np.ndarray]
    ):
        cam, cal = hw.camera, hw.calibration
        self.balls, self._skin_mm = tuple(balls), skin_mm
        self.max_frame_age_s, self.missing_timeout_s = cam.max_frame_age_s, hw.ball_missing_timeout_s
        self.sightings = Sightings(self.balls, self.missing_timeout_s, "the camera")
        self.frame_wait_s = cam.read_timeout_s
        self.lens_size = None if cam.lens_image_size is None else tuple(cam.lens_image_size)
        ranges = [
            ColourRange.from_list(hw.colours[b.colour]) if b.colour in hw.colours else default_range(b.colour)
            for b in self.balls
        ]
        self._lock = threading.Lock()
        self.tracker = BallTracker(
            ranges,
            np.array(cal.homography, dtype=float),
            cal.ball_area_px,
            cam.fps or 30.0,
            ball_radius_mm,
            camera_xy_px=cal.camera_xy_px,
            camera_height_mm=cal.camera_height_mm,
            camera_matrix=None if cam.camera_matrix is None else np.array(cam.camera_matrix, dtype=float),
            dist_coeffs=None if cam.dist_coeffs is None else np.array(cam.dist_coeffs, dtype=float),
            area_tolerance=cal.area_tolerance,
        )
        self.tracker.skin_height_mm = self._skin_height_at
        self.restart()
        self.camera = CameraReader.from_config(cam, process=self._on_frame)
        if not cam.fps:  # the filter's rate (Eq. 26): what the driver granted, else what arrives
            with self._lock:
                self.tracker.set_rate(self.camera.granted["fps"] or self.camera.measured_fps or 30.0)

    def restart(self) -> None:
        """A new episode: every ball counts as just seen, no truncation."""
        self.sightings.restart()

    @property
    def truncated_reason(self) -> str | None:
        return self.sightings.truncated_reason

    def frame_index(self) -> int:
        """How many frames the camera has delivered so far."""
        return self.camera.index

    def read(self, t0: float, previous: BallState | None, after_index: int | None = None) -> BallState:
        """The newest state (time relative to ``t0``); a ball not visible keeps ``previous``'s position.
        With ``after_index``, first wait (up to the camera's read timeout) for a frame newer than that.
        ``CameraStalled`` when the newest frame is older than ``max_frame_age_s``."""
        if after_index is not None:
            self.camera.wait_frame(self.frame_wait_s, after_index)
        _, t, _, (pos, vel, visible) = self.camera.latest(self.max_frame_age_s)
        self.sightings.seen(visible)
        return state_from(t, t0, pos, vel, visible, previous)

    def unseen_s(self) -> np.ndarray:
        return self.sightings.unseen_s()

    @property
    def measured_fps(self) -> float:
        """The rate frames arrive at (Hz)."""
        return self.camera.measured_fps

    def latest_frame(self) -> tuple[np.ndarray | None, float, int]:
        """(the newest camera frame, its arrival time s, its index), however old; CameraError if none."""
        frame, t, index, _ = self.camera.latest(float("inf"))
        return frame, t, index

    def close(self) -> None:
        self.camera.close()

    def _on_frame(self, frame: np.ndarray, t: float):
        size = (frame.shape[1], frame.shape[0])
        if self.lens_size is not None and size != self.lens_size:
            raise ValueError(
                f"the camera gives {size[0]}x{size[1]} frames but the lens model was calibrated at "
                f"{self.lens_size[0]}x{self.lens_size[1]}; set camera.width/height to that or "
                "recalibrate with shapeball calibrate --intrinsics"
            )
        with self._lock:
            self.tracker.update(frame)
            return self.tracker.positions.copy(), self.tracker.velocities.copy(), self.tracker.visible.copy()

    def _skin_height_at(self, xy: np.ndarray) -> np.ndarray:
        h = self._skin_mm()
        i = np.clip(np.floor(xy[:, 0]).astype(int), 0, h.shape[0] - 1)
        j = np.clip(np.floor(xy[:, 1]).astype(int), 0, h.shape[1] - 1)
        return h[i, j]
