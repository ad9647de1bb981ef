"""A live view of a hardware run, served on 127.0.0.1 only: what the host sees while a policy runs.

``LiveView(display, port=0)`` starts the view's own process (``view_server``, a new interpreter) and a thread in the
run's process that sends it, ``max_fps`` times a second, the numbers (``state()``) and, while a
client watches, the newest camera frame. The control loop never waits for either: clients, their
connections and the drawing all live in the other process (lower priority, its own interpreter
lock), so a flood of clients or a busy browser cannot delay a control period.

It serves ``url``: ``/`` a page showing the view and the run's status (running, waiting to see the
ball, ended; no external resources); ``/frame.jpg`` the newest view (the camera frame with the
tracked balls, their velocities and the goals drawn on it, the commanded surface beside it with its
scale in mm on axes in surface pixels, and a strip of speed and distance to goal over the last
10 s, ``view_overlay``); ``/stream.mjpg`` the same as an MJPEG stream; ``/state.json`` the numbers
(strict JSON, null where unknown: ball positions pixel, velocities pixel/s, speed pixel/s, distance
to goal pixel, visibility, goals, command mm, steps, deadline misses, worst lateness s, link round
trip s, age of the camera frame s, camera and view frame rates Hz, ``running``). Requests must name
the view as ``Host`` (127.0.0.1:PORT, localhost:PORT, [::1]:PORT or one of ``allowed_hosts``), else
421. ``set_goals`` tells it the task's goals (the display does not know them). ``close()`` stops the
process and the thread: the run calls it when it ends.
"""

from __future__ import annotations

import logging
import math
import os
import socket
import subprocess
import sys
import threading
import time
from multiprocessing.connection import Connection
from pathlib import Path

import numpy as np

from .ball_source import TrackingError
from .view_overlay import SurfaceToImage

log = logging.getLogger(__name__)
START_TIMEOUT_S = 30.0  # s, for the view's process to import and bind its port


def _finite(v) -> float | None:
    v = float(v)
    return v if math.isfinite(v) else None


def _point(p) -> list | None:
    p = [float(v) for v in p]
    return p if all(math.isfinite(v) for v in p) else None


class LiveView:
    def __init__(self, display, port: int = 0, max_fps: float = 15.0, allowed_hosts=()):
        self.display, self.max_fps = display, max_fps
        self._goals: np.ndarray | None = None
        ours, theirs = socket.socketpair()
        self._conn = Connection(ours.detach())
        self._wanted_until = 0.0  # time.monotonic s: the view asks for camera frames until then
        root = str(Path(__file__).resolve().parents[2])  # where this shapeball_env is, for the new interpreter
        env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [root, os.environ.get("PYTHONPATH")]))}
        self._process = subprocess.Popen(
            [sys.executable, "-m", "shapeball_env.hardware.view_server", str(theirs.fileno())],
            pass_fds=[theirs.fileno()],
            env=env,
            stdin=subprocess.DEVNULL,
        )
        theirs.close()
        static = {
            "to_image": SurfaceToImage(display.hw),
            "ball_z_mm": display.config.ball_diameter_mm / 2,
            "max_height_mm": display.config.max_height_mm,
        }
        self._conn.send(("start", port, max_fps, tuple(allowed_hosts), static, self.state()))
        try:
            reply = self._conn.recv() if self._conn.poll(START_TIMEOUT_S) else ("error", "the view did not start")
        except EOFError:
            reply = ("error", f"the view's process ended (exit status {self._process.wait(5.0)})")
        if reply[0] != "ready":
            self._stop_process()
            raise OSError(reply[1])
        self.port = reply[1]
        self._stopping = threading.Event()
        self._thread = threading.Thread(target=self._publish, name="live view publisher", daemon=True)
        self._thread.start()
        log.info("live view at %s", self.url)

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}/"

    def set_goals(self, goals_px) -> None:
        """The task's goals (n, 2) pixel, or None."""
        self._goals = None if goals_px is None else np.asarray(goals_px, float).reshape(-1, 2).copy()

    def state(self) -> dict:
        """The run's numbers, JSON-ready (None where unknown, never NaN). A ball's goal is the goal of
        its index when there is one per ball, else the nearest."""
        d = self.display
        hw = d.extra_info()["hardware"]
        st = d.latest_state
        n = d.n_balls
        pos = st.positions if st is not None else np.full((n, 2), np.nan)
        vel = st.velocities if st is not None else np.full((n, 2), np.nan)
        vis = st.visible if st is not None else np.zeros(n, bool)
        goals = self._goals
        try:
            frame_age = time.monotonic() - d.tracking.latest_frame()[1]
        except TrackingError:
            frame_age = None
        balls = []
        for i, (b, p, u, s) in enumerate(zip(d.balls, pos, vel, vis)):
            if goals is None or not len(goals):
                dist = None
            elif len(goals) == n:
                dist = _finite(np.linalg.norm(p - goals[i]))
            else:
                dist = _finite(np.min(np.linalg.norm(goals - p, axis=1)))
            balls.append(
                {
                    "colour": b.colour,
                    "position": _point(p),
                    "velocity": _point(u),
                    "speed_px_s": _finite(np.linalg.norm(u)),
                    "distance_to_goal_px": dist,
                    "visible": bool(s),
                }
            )
        return {
            "steps": int(hw["steps"]),
            "deadline_misses": int(hw["deadline_misses"]),
            "worst_lateness_s": _finite(hw["worst_lateness_s"]),
            "round_trip_s": None if hw["round_trip_s"] is None else _finite(hw["round_trip_s"]),
            "frame_age_s": None if frame_age is None else _finite(frame_age),
            "camera_fps": None if hw["camera_fps"] is None else _finite(hw["camera_fps"]),
            "balls": balls,
            "goals": None if goals is None else goals.tolist(),
            "command_mm": np.asarray(d.actuators.commanded_mm, float).tolist(),
        }

    def close(self) -> None:
        self._stopping.set()
        self._thread.join(2.0)
        self._stop_process()

    # -- internals ---------------------------------------------------------------------------------
    def _send_state(self) -> None:
        self._conn.send(("state", self.state()))

    def _publish(self) -> None:
        """This thread, not the control loop, sends the numbers and (while watched) new frames."""
        sent = -1
        while not self._stopping.wait(1.0 / self.max_fps):
            try:
                while self._conn.poll():
                    message = self._conn.recv()
                    if message[0] == "want":
                        self._wanted_until = message[1]
                self._send_state()
                if self._wanted_until > time.monotonic():
                    try:
                        frame, _, index = self.display.tracking.latest_frame()
                    except TrackingError:
                        continue
                    if frame is not None and index != sent:
                        self._conn.send(("frame", index, frame))
                        sent = index
            except (OSError, EOFError) as e:  # the view's process went away: the run goes on without it
                log.warning("live view stopped (%s)", e)
                return
            except Exception as e:  # noqa: BLE001 - a reading of the display failed; try the next one
                log.debug("live view: %s: %s", type(e).__name__, e)

    def _stop_process(self) -> None:
        try:
            self._conn.send(("stop",))
        except (OSError, ValueError):
            pass
        try:
            self._process.wait(3.0)
        except subprocess.TimeoutExpired:
            self._process.kill()
            self._process.wait(2.0)
        self._conn.close()
