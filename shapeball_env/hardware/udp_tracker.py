"""Ball states from a motion-capture system (or any outside tracker): one JSON object per UDP datagram.

The tracking section's kind "udp-json": ``{"kind": "udp-json", "port": 9870}``. The sender puts
one datagram per measurement to ``host:port`` (default host 127.0.0.1)::

    {"positions": [[x, y], null, ...], "velocities": [[vx, vy], null, ...]}

one entry per ball in the display's order: positions in surface pixels (row, column: the frame the
env uses, so the sender applies its own calibration), ``null`` for a ball not seen; ``velocities``
(pixel/s) is optional, else each ball's velocity is the finite difference of its last two sightings
in consecutive datagrams. A datagram's time is its arrival (time.monotonic): the sender's clock is
not trusted. A malformed datagram is counted (``bad_datagrams``, ``last_error``) and ignored: a stray
packet does not end a run, but a run with no good datagram stalls (``TrackingStalled``). Binding a
host other than loopback accepts datagrams from the network: whoever reaches that port moves the
balls the policy sees.

Options: ``port`` (0: a free one, see ``address``), ``host``, ``max_age_s`` (the newest datagram must
be younger; None: ``camera.max_frame_age_s``), ``read_timeout_s`` (the longest wait for a datagram;
None: ``camera.read_timeout_s``).
"""

from __future__ import annotations

import json
import logging
import math
import socket
import threading
import time
from collections import deque
from collections.abc import Callable, Sequence

import numpy as np

from ..display import BallSpec, BallState
from .ball_source import Sightings, TrackingStalled, state_from

log = logging.getLogger(__name__)
MAX_DATAGRAM = 65_507  # bytes, the largest UDP payload over IPv4


def parse_datagram(data: bytes, n_balls: int) -> tuple[np.ndarray, np.ndarray | None, np.ndarray]:
    """(positions (n, 2) pixel, NaN where unseen; velocities (n, 2) pixel/s or None; visible (n,))
    of one datagram; ValueError saying what is wrong."""
    try:
        message = json.loads(data)
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        raise ValueError(f"not JSON ({e})") from None
    if not isinstance(message, dict) or not isinstance(message.get("positions"), list):
        raise ValueError('not an object with a "positions" list')
    out: list[np.ndarray | None] = []
    for key in ("positions", "velocities"):
        entries = message.get(key)
        if entries is None:
            out.append(None)
            continue
        if not isinstance(entries, list) or len(entries) != n_balls:
            raise ValueError(f"{key} must be a list of {n_balls} entries (one per ball), got {entries!r}")
        values = np.full((n_balls, 2), np.nan)
        for i, p in enumerate(entries):
            if p is None:
                continue
            if (
                not isinstance(p, list)
                or len(p) != 2
                or not all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in p)
            ):
                raise ValueError(f"{key}[{i}] must be [x, y] (finite numbers) or null, got {p!r}")
            values[i] = p
        out.append(values)
    positions, velocities = out
    assert positions is not None
    return positions, velocities, np.isfinite(positions[:, 0])


class UdpJsonTracker:
    def __init__(
        self,
        hw,
        balls: Sequence[BallSpec],
        ball_radius_mm: float,
        skin_mm: Callable[[], np.ndarray],
        port: int = 0,
        host: str = "127.0.0.1",
        max_age_s: float | None = None,
        read_timeout_s: float | None = None,
    ):
        self.balls = tuple(balls)
        n = len(self.balls)
        self.max_age_s = hw.camera.max_frame_age_s if max_age_s is None else float(max_age_s)
        self.read_timeout_s = hw.camera.read_timeout_s if read_timeout_s is None else float(read_timeout_s)
        self.sightings = Sightings(self.balls, hw.ball_missing_timeout_s, "the tracker")
        self.bad_datagrams = 0
        self.last_error: str | None = None
        self._new = threading.Condition()
        self._index, self._t = 0, 0.0
        self._pos = np.full((n, 2), np.nan)
        self._vel = np.zeros((n, 2))
        self._visible = np.zeros(n, bool)
        self._times: deque[float] = deque(maxlen=60)
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self._sock.bind((host, int(port)))
        except OSError as e:
            self._sock.close()
            raise ValueError(
                f"tracking: cannot listen on udp {host}:{port} ({e.strerror or e}); pick another port"
            ) from e
        self._sock.settimeout(0.1)
        self.address: tuple[str, int] = self._sock.getsockname()[:2]
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="udp ball tracker", daemon=True)
        self._thread.start()

    # -- BallSource ----------------------------------------------------------------------------------
    def read(self, t0: float, previous: BallState | None, after_index: int | None = None) -> BallState:
        """The newest datagram's state (time relative to ``t0``); waits up to ``read_timeout_s`` for a
        datagram newer than ``after_index`` (or for the first one). ``TrackingStalled`` when none
        came or the newest is older than ``max_age_s``."""
        wanted = max(after_index or 0, 0)
        deadline = time.monotonic() + self.read_timeout_s
        with self._new:
            while self._index <= wanted and (after_index is not None or self._index == 0):
                left = deadline - time.monotonic()
                if left <= 0:
                    raise TrackingStalled(
                        f"udp tracker {self.address[0]}:{self.address[1]}: no datagram within "
                        f"{self.read_timeout_s:.2f} s{self._why()}"
                    )
                self._new.wait(left)
            t, pos, vel, visible = self._t, self._pos.copy(), self._vel.copy(), self._visible.copy()
        age = time.monotonic() - t
        if age > self.max_age_s:
            raise TrackingStalled(
                f"udp tracker {self.address[0]}:{self.address[1]}: newest datagram is {age:.2f} s old "
                f"(limit {self.max_age_s:.2f} s){self._why()}"
            )
        self.sightings.seen(visible)
        return state_from(t, t0, pos, vel, visible, previous)

    def frame_index(self) -> int:
        """Good datagrams received so far."""
        with self._new:
            return self._index

    def restart(self) -> None:
        self.sightings.restart()

    def unseen_s(self) -> np.ndarray:
        return self.sightings.unseen_s()

    @property
    def truncated_reason(self) -> str | None:
        return self.sightings.truncated_reason

    @property
    def measured_fps(self) -> float:
        """The rate good datagrams arrive at (Hz)."""
        with self._new:
            ts = list(self._times)
        return (len(ts) - 1) / (ts[-1] - ts[0]) if len(ts) > 1 and ts[-1] > ts[0] else 0.0

    def latest_frame(self) -> tuple[np.ndarray | None, float, int]:
        """No image: (None, the newest datagram's arrival time s, its index); TrackingStalled before any."""
        with self._new:
            if self._index == 0:
                raise TrackingStalled("udp tracker: no datagram yet")
            return None, self._t, self._index

    def close(self) -> None:
        self._stop.set()
        if self._thread is not threading.current_thread():
            self._thread.join(2.0)
        self._sock.close()

    # -- internals ---------------------------------------------------------------------------------
    def _why(self) -> str:
        if self.last_error is None:
            return f"; is the sender putting datagrams to udp {self.address[0]}:{self.address[1]}?"
        return f"; {self.bad_datagrams} malformed datagram(s) ignored, the last: {self.last_error}"

    def _run(self) -> None:
        n = len(self.balls)
        while not self._stop.is_set():
            try:
                data = self._sock.recv(MAX_DATAGRAM)
            except TimeoutError:
                continue
            except OSError:
                return  # closed
            t = time.monotonic()
            try:
                pos, vel, visible = parse_datagram(data, n)
            except ValueError as e:
                self.bad_datagrams += 1
                self.last_error = str(e)
                log.debug("udp tracker: ignored a datagram: %s", e)
                continue
            with self._new:
                if vel is None:
                    dt = t - self._t
                    both = visible & self._visible
                    vel = np.zeros((n, 2))
                    if self._index and dt > 0:
                        vel[both] = (pos[both] - self._pos[both]) / dt
                self._pos, self._vel, self._visible, self._t = pos, np.nan_to_num(vel), visible, t
                self._index += 1
                self._times.append(t)
                self._new.notify_all()
