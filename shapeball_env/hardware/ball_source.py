"""The ball-tracking interface: what a lab implements to feed the hardware display its ball states.

A ball source is constructed by the display as ``Source(hardware_config, balls, ball_radius_mm,
skin_mm, **options)`` (``ball_sources``; options: the config's ``tracking`` section but ``kind``)
and runs from then on (a camera thread, a network listener, ...): ``skin_mm()`` returns the surface
heights now (mm, (rows, cols)), for a tracker that corrects parallax. Then:

- ``read(t0, previous, after_index=None) -> BallState``: the newest state, positions in surface
  pixels (row, column), velocities in pixel/s, time in s since ``t0`` (time.monotonic), ``visible``
  per ball; a ball not seen keeps ``previous``'s position (NaN without one) with zero velocity. With
  ``after_index``, first wait (bounded) for an update newer than that. Raises ``TrackingStalled``
  when the newest update is too old, ``TrackingError`` for any other failure to deliver.
- ``frame_index()``: how many updates (camera frames, datagrams) arrived so far.
- ``restart()``: a new episode: every ball counts as just seen, no truncation.
- ``unseen_s()``: per ball, how long since it was last seen (s).
- ``truncated_reason``: None, or why the episode must end (a ball unseen for longer than the
  config's ``ball_missing_timeout_s``); the env truncates on it.
- ``measured_fps``: the rate updates arrive at (Hz; 0.0 before two).
- ``latest_frame()``: ``(image | None, arrival time s, index)`` of the newest update, for the live
  view (a BGR image, or None for a tracker without one); ``TrackingError`` when there is none.
- ``close()``: stop and release everything (bounded time).

Implementations: ``ball_tracking.BallTracking`` (a camera and OpenCV colour blobs, the default) and
``udp_tracker.UdpJsonTracker`` (positions from a motion-capture system as JSON datagrams).
``Sightings`` keeps the unseen/truncation bookkeeping for any of them.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Protocol

import numpy as np

from ..display import BallSpec, BallState


class TrackingError(RuntimeError):
    """The ball source cannot deliver a state."""


class TrackingStalled(TrackingError):
    """The newest update is older than allowed, or none arrived in time."""


class BallSource(Protocol):
    def read(self, t0: float, previous: BallState | None, after_index: int | None = None) -> BallState: ...

    def frame_index(self) -> int: ...

    def restart(self) -> None: ...

    def unseen_s(self) -> np.ndarray: ...

    @property
    def truncated_reason(self) -> str | None: ...

    @property
    def measured_fps(self) -> float: ...

    def latest_frame(self) -> tuple[np.ndarray | None, float, int]: ...

    def close(self) -> None: ...


BALL_SOURCE_METHODS = ("read", "frame_index", "restart", "unseen_s", "latest_frame", "close")
"""What a class must define to be taken as a ``BallSource`` (its two properties are read later)."""


class Sightings:
    """When each ball was last seen, and the truncation once one is unseen for longer than
    ``missing_timeout_s`` (s); ``seen_by`` names the tracker in the message ("the camera")."""

    def __init__(self, balls: Sequence[BallSpec], missing_timeout_s: float, seen_by: str):
        self.balls, self.missing_timeout_s, self.seen_by = tuple(balls), missing_timeout_s, seen_by
        self.restart()

    def restart(self) -> None:
        self.truncated_reason: str | None = None
        self.last_seen = np.full(len(self.balls), time.monotonic())

    def seen(self, visible: np.ndarray) -> None:
        """Record which balls are visible now; sets ``truncated_reason`` at the first lost ball."""
        now = time.monotonic()
        self.last_seen[visible] = now
        missing = np.flatnonzero(now - self.last_seen > self.missing_timeout_s)
        if len(missing) and self.truncated_reason is None:
            names = ", ".join(f"ball {i} ({self.balls[i].colour})" for i in missing)
            self.truncated_reason = f"{names} not seen by {self.seen_by} for more than {self.missing_timeout_s:.2f} s"

    def unseen_s(self) -> np.ndarray:
        return np.maximum(time.monotonic() - self.last_seen, 0.0)


def state_from(
    t: float, t0: float, pos: np.ndarray, vel: np.ndarray, visible: np.ndarray, previous: BallState | None
) -> BallState:
    """A ``BallState`` at ``t - t0`` s: unseen balls keep ``previous``'s position and get zero velocity."""
    prev = previous.positions if previous is not None else np.full(pos.shape, np.nan)
    pos = np.where(np.isfinite(pos), pos, prev)
    return BallState(pos, np.where(visible[:, None], vel, 0.0), t - t0, visible)
