"""A camera opened with OpenCV and read by a background thread that always holds the newest frame.

Sources: an int index or "/dev/videoN" (V4L2), a video file, or a stream URL (http://..., rtsp://;
FFmpeg backend). Requested properties are set in the order MJPG fourcc, frame size, frame rate
(drivers reject a size or rate the current pixel format cannot give), then read back: ``granted``
holds what the driver reports and ``measured_fps`` the rate frames actually arrive at. Every frame
is passed to ``process(frame, t)`` in the reader thread (the tracker runs there, so it sees every
frame at the camera rate). ``latest`` raises ``CameraStalled`` when the newest frame is older than
``max_age_s``: a stale frame is an error, never silently reused.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from collections.abc import Callable
from typing import Any

import cv2
import numpy as np

from .ball_source import TrackingError, TrackingStalled


class CameraError(TrackingError):
    pass


class CameraStalled(CameraError, TrackingStalled):
    pass


def _parse_source(source: Any):
    if isinstance(source, int):
        return source, cv2.CAP_ANY
    s = str(source)
    if s.isdigit():
        return int(s), cv2.CAP_ANY
    if "://" in s:
        return s, cv2.CAP_FFMPEG
    return s, cv2.CAP_ANY


class CameraReader:
    """Newest frame of a ``cv2.VideoCapture`` with its arrival time (time.monotonic, s)."""

    def __init__(
        self,
        source: Any,
        width: int | None = None,
        height: int | None = None,
        fps: float | None = None,
        fourcc: str | None = "MJPG",
        process: Callable[[np.ndarray, float], Any] | None = None,
        open_timeout_s: float = 5.0,
        read_timeout_s: float = 1.0,
        first_frame_timeout_s: float = 5.0,
    ):
        self.source = source
        self.process = process
        src, api = _parse_source(source)
        params = [
            cv2.CAP_PROP_OPEN_TIMEOUT_MSEC,
            int(open_timeout_s * 1e3),
            cv2.CAP_PROP_READ_TIMEOUT_MSEC,
            int(read_timeout_s * 1e3),
        ]
        self._cap = cv2.VideoCapture(src, api, params)
        if not self._cap.isOpened():
            self._cap.release()
            raise CameraError(f"cannot open camera {source!r}")
        if fourcc:
            self._cap.set(cv2.CAP_PROP_FOURCC, cv2.VideoWriter.fourcc(*fourcc))
        if width and height:
            self._cap.set(cv2.CAP_PROP_FRAME_WIDTH, width)
            self._cap.set(cv2.CAP_PROP_FRAME_HEIGHT, height)
        if fps:
            self._cap.set(cv2.CAP_PROP_FPS, fps)
        code = int(self._cap.get(cv2.CAP_PROP_FOURCC))
        self.granted = {
            "fourcc": "".join(chr((code >> (8 * k)) & 0xFF) for k in range(4)) if code > 0 else "",
            "width": int(self._cap.get(cv2.CAP_PROP_FRAME_WIDTH)),
            "height": int(self._cap.get(cv2.CAP_PROP_FRAME_HEIGHT)),
            "fps": float(self._cap.get(cv2.CAP_PROP_FPS)),
        }
        self._lock = threading.Lock()
        self._new = threading.Condition(self._lock)
        self._frame: np.ndarray | None = None
        self._t = 0.0
        self._index = 0
        self._result: Any = None
        self._times: deque[float] = deque(maxlen=60)
        self.error: BaseException | None = None
        self.read_failures = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name=f"camera {source}", daemon=True)
        self._thread.start()
        try:
            self.wait_frame(first_frame_timeout_s)
        except CameraError:
            self.close()
            raise

    @classmethod
    def from_config(cls, cam, source: Any = None, process: Callable[[np.ndarray, float], Any] | None = None):
        """A reader with a hardware config's camera settings (``CameraConfig``), ``source`` overriding its own."""
        return cls(
            cam.source if source is None else source,
            cam.width,
            cam.height,
            cam.fps,
            cam.fourcc,
            process=process,
            open_timeout_s=cam.open_timeout_s,
            read_timeout_s=cam.read_timeout_s,
        )

    def _run(self):
        while not self._stop.is_set():
            ok, frame = self._cap.read()
            t = time.monotonic()
            if not ok or frame is None:
                self.read_failures += 1
                time.sleep(0.005)
                continue
            result = None
            if self.process is not None:
                try:
                    result = self.process(frame, t)
                except Exception as e:  # reported to the consumer, never swallowed
                    self.error = e
            with self._new:
                self._frame, self._t, self._result = frame, t, result
                self._index += 1
                self._times.append(t)
                self._new.notify_all()

    def wait_frame(self, timeout_s: float, after_index: int = 0) -> int:
        """Block until a frame newer than ``after_index`` arrives; its index. CameraStalled on timeout."""
        deadline = time.monotonic() + timeout_s
        with self._new:
            while self._index <= after_index:
                left = deadline - time.monotonic()
                if left <= 0:
                    raise CameraStalled(f"camera {self.source!r}: no frame within {timeout_s:.2f} s")
                self._new.wait(left)
            return self._index

    @property
    def index(self) -> int:
        """Frames delivered so far."""
        with self._lock:
            return self._index

    def latest(self, max_age_s: float) -> tuple[np.ndarray, float, int, Any]:
        """(frame, arrival time s, index, process result) of the newest frame; CameraStalled if stale."""
        if self.error is not None:
            raise CameraError(f"camera {self.source!r}: frame processing failed: {self.error!r}") from self.error
        with self._lock:
            frame, t, index, result = self._frame, self._t, self._index, self._result
        age = time.monotonic() - t
        if frame is None or age > max_age_s:
            raise CameraStalled(
                f"camera {self.source!r}: newest frame is {age:.2f} s old (limit {max_age_s:.2f} s); "
                f"the camera stalled or the stream stopped"
            )
        return frame, t, index, result

    @property
    def measured_fps(self) -> float:
        with self._lock:
            ts = list(self._times)
        return (len(ts) - 1) / (ts[-1] - ts[0]) if len(ts) > 1 and ts[-1] > ts[0] else 0.0

    def close(self, timeout_s: float = 3.0) -> None:
        """Stop the reader (bounded by the capture's read timeout) and release the camera."""
        self._stop.set()
        if self._thread.is_alive() and self._thread is not threading.current_thread():
            self._thread.join(timeout_s)
        if not self._thread.is_alive():
            self._cap.release()
