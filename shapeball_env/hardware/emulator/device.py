"""The device emulator: protocol v1 device side on a pseudo-terminal, PyBullet physics, MJPEG camera.

Real time (default): a physics thread advances a ``SimDisplay`` by one camera period per tick
(``frames_per_control`` ticks per control period, so the camera runs at that multiple of the
control rate) and publishes a rendered frame each tick. A serial thread answers each host frame.

Lock-step (``lockstep=True``, for tests that must not depend on the machine's load): the host's
commands are the clock. Each received SetHeights advances the simulation by exactly one control
period (``frames_per_control`` ticks) before the reply, and the camera publishes the frame of each
of those ticks, every one delivered to a streaming client (none skipped). Nothing moves between
commands; while the host is idle the camera repeats its last frame every ``IDLE_FRAME_S`` (a still
scene), so a stream reader does not time out. The watchdog still runs on the wall clock (it
flattens the command; the skin follows at the next command). The host waits for the period's frames
(hardware config ``lockstep_frames``, set by ``host_config``).

Physics: the fidelity preset's simulator under a hidden physical model (``physics``: actuator delay,
lag, top speed, gain spread, losses, skin kernel, camera latency and position noise;
``emulator.physics``), which nothing the host is given carries; ``status()`` (GET /status) is the
experimenter's view: the balls' true state beside the device's counters.

The device enforces its own limits like firmware would: every received height outside
[0, max_height_mm] or changing by more than max_slew_mm from the previous command is a violation
(counted, latched as a fault, and clamped before use). HELLO starts a session: the device flattens,
clears latched faults and arms its watchdog. The watchdog flattens the surface when no
valid frame arrived for ``watchdog_s``; it then refuses SetHeights (status without READY, with
WATCHDOG_FLAT) until the next HELLO.

Faults (``inject``): ``drop_bytes``/``corrupt_bytes`` (count: the next N reply bytes are dropped /
bit-flipped), ``stall_reply`` (duration_s: receive and apply, but do not answer), ``disconnect``
(close the pty; the device then flattens), ``camera_stall`` (duration_s: publish no frames),
``hide_ball`` (index, duration_s: leave a ball out of the frames), ``replug`` (the cable pulled and
plugged back: a new pty behind the ``port_link`` symlink, like a udev by-id link; the device
restarts flat). ``clear`` ends them all.
"""

from __future__ import annotations

import os
import select
import threading
import time
import tty
from dataclasses import dataclass, field
from typing import Any

import cv2
import numpy as np

from ...config import SimConfig
from ...display import BallSpec
from ...envs.episode import ball_specs
from ...sim.sim_display import SimDisplay
from ..adapter import (
    FAULT_BAD_FRAME,
    FAULT_HEIGHT_LIMIT,
    FAULT_SLEW_LIMIT,
    FAULT_WATCHDOG,
    STATUS_CLAMPED,
    STATUS_READY,
    STATUS_WATCHDOG_FLAT,
    DeviceInfo,
    Status,
)
from ..protocol import FrameDecoder, Heartbeat, Hello, ProtocolError, SetHeights, encode
from .camera_model import CameraModel
from .control import FAULT_KINDS, check_fault, check_positions, fault_request, place_request
from .mjpeg import MjpegServer
from .physics import HiddenPhysics, load_physics

__all__ = ["FAULT_KINDS", "DeviceEmulator", "EmulatorConfig", "host_config"]
IDLE_FRAME_S = 0.1
# a lock-step host's waits (s): a reply comes after the period's physics and frames, however slow the
# machine; a retried SetHeights would advance the simulation twice
LOCKSTEP_WAITS = {"serial": {"reply_timeout_s": 5.0}, "camera": {"max_frame_age_s": 5.0, "read_timeout_s": 5.0}}


@dataclass
class EmulatorConfig:
    """rows/cols/max_height_mm/control_period_s as the device reports them; preset: simulator
    fidelity; frames_per_control: camera frames (and physics ticks) per control period; camera:
    size, height above the skin (mm), keystone tilt, lens k1 (or the full OpenCV ``dist_coeffs``,
    which override it), pixel noise std, JPEG quality. lockstep: commands drive the simulation
    (module docstring). physics: the physical model the host is not told (``emulator.physics``: a
    file, a dict of ``display`` / ``sensing`` sections, or None for the simulator's default); the
    actuator gains it spreads are drawn once from ``seed`` and kept (one device, one set of gains)."""

    rows: int = 10
    cols: int = 10
    max_height_mm: float = 20.0
    max_slew_mm: float = 8.0
    watchdog_s: float = 0.25
    control_period_s: float = 1.0 / 26.0
    preset: str = "fast"
    frames_per_control: int = 2
    n_balls: int = 1
    n_obstacles: int = 0
    start_px: list | None = None
    width: int = 480
    height: int = 400
    camera_height_mm: float = 1000.0
    tilt: float = 0.04
    k1: float = 0.0
    dist_coeffs: list | None = None
    noise_std: float = 0.0
    jpeg_quality: int = 90
    seed: int = 0
    balls: list = field(default_factory=list)
    port_link: str | None = None  # a symlink to the pty, re-pointed on "replug" (None: the pty path)
    lockstep: bool = False
    physics: HiddenPhysics | dict | str | None = None  # the hidden physical model (``physics.load_physics``)


class DeviceEmulator:
    def __init__(self, config: EmulatorConfig | None = None):
        self.cfg = c = config or EmulatorConfig()
        physics = c.physics if isinstance(c.physics, HiddenPhysics) else load_physics(c.physics)
        # the simulator inside steps once per camera tick, at the preset's physics rate
        self.sim_config: SimConfig = physics.sim_config(
            c.preset,
            c.control_period_s / c.frames_per_control,
            rows=c.rows,
            cols=c.cols,
            max_height_mm=c.max_height_mm,
        )
        specs = [BallSpec(**b) for b in c.balls] if c.balls else ball_specs(c.n_balls, c.n_obstacles)
        self.sim = SimDisplay(self.sim_config, specs, physics.sensing)
        self.specs = specs
        self.sim.reset(self.sim.state().positions if c.start_px is None else np.asarray(c.start_px, float), c.seed)
        self._gains = self.sim.actuators.gains.copy()  # the device's own: kept over every placement
        self._truth = self._true_state()
        self.camera = CameraModel(
            c.rows,
            c.cols,
            self.sim_config.pitch_mm,
            self.sim_config.ball_diameter_mm / 2,
            c.width,
            c.height,
            c.camera_height_mm,
            c.tilt,
            c.k1,
            c.noise_std,
            c.seed,
            dist_coeffs=c.dist_coeffs,
        )
        self._lock = threading.RLock()
        self._cmd = np.zeros((c.rows, c.cols))
        self._faults_latched = 0
        self._status_flags = STATUS_READY
        self.violations = 0
        self.max_received_mm = 0.0
        self.max_step_received_mm = 0.0
        self.frames_received = 0
        self.bad_frames = 0
        self.watchdog_trips = 0
        self.overruns = 0
        self.ticks = 0
        self._last_rx = time.monotonic()
        self._armed = False  # the watchdog runs once a host said HELLO
        self._drop = self._corrupt = 0
        self._stall_until = self._camera_stall_until = 0.0
        self._hidden: dict[int, float] = {}
        self.disconnected = False
        self._stop = threading.Event()
        self._open_pty()
        self.server = MjpegServer(self.status, self._control, every_frame=c.lockstep)
        self._last_publish = 0.0
        if c.lockstep:
            self._publish(self.sim.state())
        self._threads = [
            threading.Thread(target=self._serial_loop, name="emulator serial", daemon=True),
            threading.Thread(target=self._physics_loop, name="emulator physics", daemon=True),
        ]
        for t in self._threads:
            t.start()

    # -- public ---------------------------------------------------------------------------------------
    @property
    def stream_url(self) -> str:
        return f"{self.server.url}/stream.mjpg"

    def device_info(self) -> DeviceInfo:
        c = self.cfg
        return DeviceInfo(c.rows, c.cols, c.max_height_mm, c.max_slew_mm, c.watchdog_s, c.control_period_s, True)

    def status(self) -> dict:
        with self._lock:
            positions, velocities = self._truth
            return {
                "port": self.port,
                "stream_url": self.stream_url,
                "time_s": self.sim.time_s,
                "ball_positions": positions.tolist(),
                "ball_velocities": velocities.tolist(),
                "heights_mm": self.sim.heights_mm().tolist(),
                "command_mm": self._cmd.tolist(),
                "max_height_mm_now": float(self.sim.heights_mm().max()),
                "violations": self.violations,
                "max_received_mm": self.max_received_mm,
                "max_step_received_mm": self.max_step_received_mm,
                "frames_received": self.frames_received,
                "bad_frames": self.bad_frames,
                "watchdog_trips": self.watchdog_trips,
                "overruns": self.overruns,
                "ticks": self.ticks,
                "disconnected": self.disconnected,
                "ready": bool(self._status_flags & STATUS_READY),
                "lockstep": self.cfg.lockstep,
            }

    def inject(self, kind: str, count: int = 0, duration_s: float = 0.0, index: int = 0) -> None:
        """Start fault ``kind`` (see the module docstring); ValueError on a bad argument."""
        check_fault(kind, count, duration_s, index, len(self.specs))
        now = time.monotonic()
        with self._lock:
            if kind == "drop_bytes":
                self._drop = int(count)
            elif kind == "corrupt_bytes":
                self._corrupt = int(count)
            elif kind == "stall_reply":
                self._stall_until = now + duration_s
            elif kind == "camera_stall":
                self._camera_stall_until = now + duration_s
            elif kind == "hide_ball":
                self._hidden[int(index)] = now + duration_s
            elif kind == "disconnect":
                self._disconnect()
            elif kind == "replug":
                self._replug()
            else:
                self._drop = self._corrupt = 0
                self._stall_until = self._camera_stall_until = 0.0
                self._hidden.clear()

    def place(self, positions_px) -> None:
        """Put the balls at rest at ``positions_px`` on a flat surface (a person's hands)."""
        positions_px = check_positions(positions_px, self.cfg.rows, self.cfg.cols, len(self.specs))
        with self._lock:
            self.sim.reset(positions_px)
            self.sim.actuators.gains[:] = self._gains
            self._truth = self._true_state()
            self._cmd[:] = 0.0
            if self.cfg.lockstep:
                self._publish(self.sim.state())

    def close(self) -> None:
        self._stop.set()
        for t in self._threads:
            t.join(2.0)
        self.server.close()
        with self._lock:
            self._disconnect()
            self.sim.close()
        if self.cfg.port_link and os.path.islink(self.cfg.port_link):
            os.remove(self.cfg.port_link)

    # -- serial side ----------------------------------------------------------------------------------
    def _control(self, path: str, body) -> dict:
        """POST /fault and /place (``control``); ValueError on a bad body, KeyError on another path."""
        if path == "/fault":
            self.inject(**fault_request(body))
        elif path == "/place":
            self.place(place_request(body))
        else:
            raise KeyError(f"unknown control path {path}; POST /fault or /place")
        return {"ok": True}

    def _open_pty(self) -> None:
        self._master, self._slave = os.openpty()
        tty.setraw(self._slave)
        self.pty_path = os.ttyname(self._slave)
        if self.cfg.port_link:
            tmp = self.cfg.port_link + ".new"
            if os.path.lexists(tmp):
                os.remove(tmp)
            os.symlink(self.pty_path, tmp)
            os.replace(tmp, self.cfg.port_link)
        self.port = self.cfg.port_link or self.pty_path

    def _replug(self) -> None:
        for fd in (self._master, self._slave):
            try:
                os.close(fd)
            except OSError:
                pass
        self._cmd[:] = 0.0
        self._armed = False
        self._open_pty()

    def _disconnect(self) -> None:
        if self.disconnected:
            return
        self.disconnected = True
        self._cmd[:] = 0.0  # the host is gone: flatten
        for fd in (self._master, self._slave):
            try:
                os.close(fd)
            except OSError:
                pass

    def _serial_loop(self) -> None:
        decoder = FrameDecoder()
        while not self._stop.is_set() and not self.disconnected:
            master = self._master
            try:
                ready, _, _ = select.select([master], [], [], 0.02)
                if not ready:
                    continue
                data = os.read(master, 4096)
            except (OSError, ValueError):  # closed by disconnect (stop) or replug (go on)
                time.sleep(0.01)
                decoder = FrameDecoder()
                continue
            for item in decoder.feed(data):
                with self._lock:
                    if isinstance(item, ProtocolError):
                        self.bad_frames += 1
                        self._faults_latched |= FAULT_BAD_FRAME
                        continue
                    reply = self._handle(*item)
                    if reply is None or time.monotonic() < self._stall_until:
                        continue
                    out = self._apply_byte_faults(encode(reply, item[0]))
                try:
                    os.write(master, out)
                except OSError:
                    continue

    def _handle(self, seq: int, msg):
        self.frames_received += 1
        self._last_rx = time.monotonic()
        if isinstance(msg, Hello):  # a new session starts flat
            self._cmd[:] = 0.0
            self._armed = True
            self._faults_latched = 0
            self._status_flags = STATUS_READY
            return self.device_info()
        if isinstance(msg, SetHeights):
            if self._status_flags & STATUS_READY:
                self._check_and_apply(msg.heights_mm)
            if self.cfg.lockstep:
                for _ in range(self.cfg.frames_per_control):
                    self._publish(self._tick())
            return self._status_reply()
        if isinstance(msg, Heartbeat):
            return self._status_reply()
        return None

    def _check_and_apply(self, h: np.ndarray) -> None:
        c, eps = self.cfg, 1e-6
        if h.shape != self._cmd.shape:
            self._faults_latched |= FAULT_HEIGHT_LIMIT
            self.violations += 1
            return
        self.max_received_mm = max(self.max_received_mm, float(h.max()))
        step = float(np.abs(h - self._cmd).max())
        self.max_step_received_mm = max(self.max_step_received_mm, step)
        bad = False
        if h.min() < -eps or h.max() > c.max_height_mm + eps:
            self._faults_latched |= FAULT_HEIGHT_LIMIT
            bad = True
        if step > c.max_slew_mm + eps:
            self._faults_latched |= FAULT_SLEW_LIMIT
            bad = True
        self.violations += bad
        safe = np.clip(np.clip(h, self._cmd - c.max_slew_mm, self._cmd + c.max_slew_mm), 0.0, c.max_height_mm)
        self._status_flags = STATUS_READY | (STATUS_CLAMPED if bad else 0)
        self._cmd = safe

    def _status_reply(self) -> Status:
        return Status(self._status_flags, self._faults_latched, self.violations, self.sim.heights_mm())

    def _apply_byte_faults(self, data: bytes) -> bytes:
        if self._drop:
            k = min(self._drop, len(data))
            self._drop -= k
            data = data[k:]
        if self._corrupt:
            b = bytearray(data)
            for i in range(min(self._corrupt, len(b))):
                b[i] ^= 0x5A
            self._corrupt -= min(self._corrupt, len(b))
            data = bytes(b)
        return data

    # -- physics and camera ---------------------------------------------------------------------------
    def _physics_loop(self) -> None:
        """Real time: one tick and one frame per camera period. Lock-step: the watchdog, and the
        last frame again while the host is idle."""
        tick = self.sim_config.control_period_s
        next_t = time.monotonic() + tick
        while not self._stop.is_set():
            now = time.monotonic()
            if now < next_t:
                time.sleep(next_t - now)
            elif now - next_t > tick:
                self.overruns += 1
                next_t = now
            next_t += tick
            with self._lock:
                if self.cfg.lockstep:
                    self._watchdog()
                    if time.monotonic() - self._last_publish > IDLE_FRAME_S:
                        self._publish(self.sim.state())
                    continue
                scene = self._scene(self._tick())
            self._render(scene)  # outside the lock: the serial side answers meanwhile

    def _tick(self):
        """One camera period of physics under the current command (call with the lock held)."""
        self._watchdog()
        self.sim.command(self._cmd)
        self.ticks += 1
        state = self.sim.advance()
        self._truth = self._true_state()
        return state

    def _true_state(self) -> tuple[np.ndarray, np.ndarray]:
        """The balls' true positions (pixel) and velocities (pixel/s), not the camera model's."""
        truth, state = self.sim.extra_info(), self.sim.state()
        return truth.get("true_ball_positions", state.positions), truth.get("true_ball_velocities", state.velocities)

    def _scene(self, state):
        """What the camera sees of ``state`` (lock held): positions, skin height under each ball, visible;
        None while the camera is stalled."""
        now = time.monotonic()
        self._last_publish = now
        if now < self._camera_stall_until:
            return None
        visible = np.array([self._hidden.get(i, 0.0) <= now for i in range(len(self.specs))])
        heights = self.sim.heights_mm()
        rows, cols = heights.shape
        i = np.clip(np.floor(state.positions[:, 0]).astype(int), 0, rows - 1)
        j = np.clip(np.floor(state.positions[:, 1]).astype(int), 0, cols - 1)
        return state.positions.copy(), heights[i, j], visible

    def _render(self, scene) -> None:
        if scene is None:
            return
        positions, skin_mm, visible = scene
        frame = self.camera.render(positions, skin_mm, [s.colour for s in self.specs], visible)
        ok, jpeg = cv2.imencode(".jpg", frame, [cv2.IMWRITE_JPEG_QUALITY, self.cfg.jpeg_quality])
        if ok:
            self.server.publish(jpeg.tobytes())

    def _publish(self, state) -> None:
        """Render and publish the frame of ``state`` now (lock-step: with the lock held)."""
        self._render(self._scene(state))

    def _watchdog(self) -> None:
        if self._armed and time.monotonic() - self._last_rx > self.cfg.watchdog_s and self._status_flags & STATUS_READY:
            self._cmd[:] = 0.0
            self._status_flags = STATUS_WATCHDOG_FLAT
            self._faults_latched |= FAULT_WATCHDOG
            self.watchdog_trips += 1


def host_config(emulator: DeviceEmulator, **overrides) -> dict:
    """A hardware config dict for a host talking to ``emulator``, with its true camera calibration
    (``shapeball calibrate`` recovers the same from the markers; see tests/hardware); in lock-step
    with waits long enough for a loaded machine (``LOCKSTEP_WAITS``)."""
    c, cam = emulator.cfg, emulator.camera
    cfg: dict[str, Any] = {
        "serial": {"port": emulator.port},
        "camera": {
            "source": emulator.stream_url,
            "fps": c.frames_per_control / c.control_period_s,
            "fourcc": None,
            "camera_matrix": cam.camera_matrix.tolist() if cam.distorts else None,
            "dist_coeffs": cam.dist_coeffs.tolist() if cam.distorts else None,
            "lens_image_size": [c.width, c.height] if cam.distorts else None,
        },
        "calibration": {
            "homography": cam.H_image_to_surface.tolist(),
            "camera_xy_px": cam.camera_xy_px.tolist(),
            "camera_height_mm": c.camera_height_mm,
            "ball_area_px": cam.ball_area_px(),
        },
        "display": {
            "rows": c.rows,
            "cols": c.cols,
            "max_height_mm": c.max_height_mm,
            "control_period_s": c.control_period_s,
        },
        "lockstep_frames": c.frames_per_control if c.lockstep else 0,
    }
    if c.lockstep:
        for key, waits in LOCKSTEP_WAITS.items():
            cfg[key].update(waits)
    for key, value in overrides.items():
        cfg[key] = (
            {**cfg.get(key, {}), **value} if isinstance(value, dict) and isinstance(cfg.get(key), dict) else value
        )
    return cfg
