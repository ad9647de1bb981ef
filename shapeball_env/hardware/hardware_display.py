"""The physical shape display as a ``Display``: heights over the serial link, balls from the camera.

Each ``advance`` runs one control period in real time: the command passes the host's safety limits
(``safety``), is sent and acknowledged, then the display sleeps to the period's deadline and reads
the newest tracked ball state. A period ending more than ``late_tolerance_s`` past its deadline is a
deadline miss (``extra_info``); after a whole period late the schedule restarts from now.
A heartbeat thread sends HEARTBEAT when nothing was sent for ``heartbeat_s``, so the device's
watchdog only fires when the host process is gone or wedged.

Failures: any exception (link, camera, Ctrl-C) inside reset/advance first flattens the surface
(slew-limited ramp, best effort; the watchdog covers a dead link), then propagates. ``close`` (also
registered with atexit) ramps flat and releases everything. A ball unseen for
``ball_missing_timeout_s`` sets ``truncated_reason`` in ``extra_info`` (the env truncates on it).
``reset`` seeds nothing (the hardware has no randomness to seed).
"""

from __future__ import annotations

import atexit
import threading
import time
import weakref
from typing import Sequence

import numpy as np

from ..display import BallSpec, BallState, Display
from .camera import CameraReader
from .hardware_config import HardwareConfig, load_hardware_config
from .protocol import STATUS_READY, STATUS_WATCHDOG_FLAT, DeviceInfo, Heartbeat, SetHeights, Status
from .safety import SafetyLimiter
from .serial_link import LinkError, SerialLink
from .tracker import BallTracker, ColourRange, default_range


class DeviceFault(RuntimeError):
    """The device reported it is not accepting commands (watchdog tripped, actuator fault)."""


class ResetError(RuntimeError):
    """The balls could not be brought to their start positions in time."""


class HardwareDisplay(Display):
    def __init__(self, hardware: HardwareConfig | dict | str, balls: Sequence[BallSpec]):
        if not balls:
            raise ValueError("a display needs at least one ball")
        self.hw = load_hardware_config(hardware)
        self.config = self.hw.display_config()
        self.balls = tuple(balls)
        self._closed = False
        self._command = np.zeros(self.config.shape)
        self._sent = np.zeros(self.config.shape)
        self._measured: np.ndarray | None = None
        self._status: Status | None = None
        self._state: BallState | None = None
        self._t0 = time.monotonic()
        self._t_next = self._t0
        self._last_tx = time.monotonic()
        self._hb_error: BaseException | None = None
        self.last_error: str | None = None
        self._failed = False  # after a failure the device's command is unknown: reset() re-arms it
        self._hb_stop = threading.Event()
        self._hb_enabled = threading.Event()  # cleared after a failure: a failed host must go quiet
        self._hb_enabled.set()
        self._hb_thread: threading.Thread | None = None
        self._camera: CameraReader | None = None
        self._link: SerialLink | None = None
        self._reset_counters()
        try:
            s = self.hw.serial
            self._link = SerialLink(s.port, s.baudrate, s.write_timeout_s, s.reply_timeout_s, s.retries,
                                    s.reconnect_attempts, s.reconnect_delay_s)
            self.device = self._hello()
            self.safety = SafetyLimiter(self.config.shape, self.config.max_height_mm,
                                        min(self.hw.safety.max_slew_mm, self.device.max_slew_mm))
            self._make_tracker()
            self._heartbeat_s = self.hw.safety.heartbeat_s or self.device.watchdog_s / 4
            self._hb_thread = threading.Thread(target=self._heartbeat, name="shapeball heartbeat", daemon=True)
            self._hb_thread.start()
        except BaseException:
            self.close()
            raise
        ref = weakref.ref(self)
        self._atexit = lambda: (d := ref()) is not None and d.close()
        atexit.register(self._atexit)

    # -- setup -----------------------------------------------------------------------------------
    def _hello(self) -> DeviceInfo:
        info = self._link.hello()
        c = self.config
        if (info.rows, info.cols) != c.shape:
            raise ValueError(f"device on {self.hw.serial.port} has {info.rows}x{info.cols} actuators, config says {c.rows}x{c.cols}")
        if c.max_height_mm > info.max_height_mm + 1e-9:
            raise ValueError(f"config max_height_mm {c.max_height_mm} exceeds the device's limit {info.max_height_mm}")
        if abs(info.control_period_s - c.control_period_s) > 0.01 * c.control_period_s:
            raise ValueError(f"device control period {info.control_period_s * 1e3:.2f} ms differs from the config's "
                             f"{c.control_period_s * 1e3:.2f} ms (its slew limit is per period)")
        self._last_tx = time.monotonic()
        return info

    def _make_tracker(self) -> None:
        cam, cal = self.hw.camera, self.hw.calibration
        ranges = [ColourRange.from_list(self.hw.colours[b.colour]) if b.colour in self.hw.colours else default_range(b.colour)
                  for b in self.balls]
        self._track_lock = threading.Lock()
        self.tracker = BallTracker(
            ranges, np.array(cal.homography, dtype=float), cal.ball_area_px, cam.fps or 30.0, self.config.ball_diameter_mm / 2,
            camera_xy_px=cal.camera_xy_px, camera_height_mm=cal.camera_height_mm,
            camera_matrix=None if cam.camera_matrix is None else np.array(cam.camera_matrix, dtype=float),
            dist_coeffs=None if cam.dist_coeffs is None else np.array(cam.dist_coeffs, dtype=float),
            area_tolerance=cal.area_tolerance)
        self.tracker.skin_height_mm = self._skin_height_at
        self._camera = CameraReader(cam.source, cam.width, cam.height, cam.fps, cam.fourcc, process=self._on_frame,
                                    open_timeout_s=cam.open_timeout_s, read_timeout_s=cam.read_timeout_s)
        if not cam.fps:  # the filter's rate (Eq. 26): what the driver granted, else what arrives
            with self._track_lock:
                self.tracker.set_rate(self._camera.granted["fps"] or self._camera.measured_fps or 30.0)

    def _on_frame(self, frame: np.ndarray, t: float):
        with self._track_lock:
            self.tracker.update(frame)
            return self.tracker.positions.copy(), self.tracker.velocities.copy(), self.tracker.visible.copy()

    def _skin_height_at(self, xy: np.ndarray) -> np.ndarray:
        h = self._measured if self._measured is not None else self._sent
        i = np.clip(np.floor(xy[:, 0]).astype(int), 0, self.config.rows - 1)
        j = np.clip(np.floor(xy[:, 1]).astype(int), 0, self.config.cols - 1)
        return h[i, j]

    def _reset_counters(self) -> None:
        self.deadline_misses = 0
        self.worst_lateness_s = 0.0
        self.steps = 0
        self.truncated_reason: str | None = None
        self._last_seen = np.full(len(self.balls), time.monotonic())

    # -- Display interface -------------------------------------------------------------------------
    def reset(self, positions_px: np.ndarray, seed: int | None = None) -> BallState:
        self._hb_error = None  # reset re-arms the device after any earlier failure
        self._check_open()
        positions_px = np.asarray(positions_px, dtype=float)
        if positions_px.shape != (self.n_balls, 2):
            raise ValueError(f"positions_px must have shape ({self.n_balls}, 2), got {positions_px.shape}")
        self._hb_enabled.set()
        try:
            if self._failed or self._status is None or not self._status.status & STATUS_READY \
                    or self._status.status & STATUS_WATCHDOG_FLAT:
                self._hello()  # the device flattens, re-arms its watchdog and clears latched faults
                self.safety.reset()
                self._sent = np.zeros(self.config.shape)
                self._failed = False
            self._ramp_flat()
            self._command[:] = 0.0
            r = self.hw.reset
            deadline = time.monotonic() + r.timeout_s
            self._t_next = time.monotonic()
            self._wait_visible(deadline)
            if r.mode == "apf":
                self._drive_to(positions_px, deadline)
            elif r.mode == "wait":
                self._wait_placed(positions_px, deadline)
            self._reset_counters()
            self._t0 = time.monotonic()
            self._t_next = self._t0 + self.config.control_period_s
            self._state = self._read_state()
            return self._state
        except BaseException as e:
            self._fail(e)
            raise

    def command(self, heights_mm: np.ndarray) -> None:
        h = np.asarray(heights_mm, dtype=float)
        if h.shape != self.config.shape:
            raise ValueError(f"heights must have shape {self.config.shape}, got {h.shape}")
        self._command = h.copy()

    def advance(self) -> BallState:
        self._check_open()
        if self._failed:
            raise RuntimeError(f"HardwareDisplay failed earlier ({self.last_error}); call reset() to re-arm it")
        try:
            self._raise_heartbeat_error()
            self._period(self._command)
            self.steps += 1
            return self._state
        except BaseException as e:
            self._fail(e)
            raise

    def state(self) -> BallState:
        assert self._state is not None, "reset() first"
        return self._state

    def heights_mm(self) -> np.ndarray:
        return (self._measured if self._measured is not None else self._sent).copy()

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        if getattr(self, "_atexit", None) is not None:
            atexit.unregister(self._atexit)
        if self._link is not None and self._link.is_open and hasattr(self, "safety"):
            try:
                self._ramp_flat()
            except BaseException as e:  # the device's watchdog flattens a surface we cannot reach
                self.close_error = f"could not flatten on close ({e}); relying on the device watchdog"
        self._hb_stop.set()
        if self._hb_thread is not None and self._hb_thread is not threading.current_thread():
            self._hb_thread.join(2.0)
        if self._link is not None:
            self._link.close()
        if self._camera is not None:
            self._camera.close()

    # -- hardware extras ---------------------------------------------------------------------------
    def extra_info(self) -> dict:
        """``Display.extra_info`` hook: ``{"hardware": diagnostics}`` in every step's info (deadline
        misses, link retries and bad frames, device faults and violations, slew-limited and clamped
        entries, camera rate, how long each ball has been unseen, s), plus ``"truncated_reason"``
        once a ball was lost from view for longer than ``ball_missing_timeout_s``."""
        st, ls = self._status, self._link.stats
        now = time.monotonic()
        hw = {
            "deadline_misses": self.deadline_misses,
            "worst_lateness_s": self.worst_lateness_s,
            "steps": self.steps,
            "round_trip_s": ls.last_round_trip_s,
            "link_retries": ls.retries,
            "link_bad_frames": ls.bad_frames,
            "device_faults": st.fault_names() if st else [],
            "device_violations": st.violations if st else 0,
            "slew_limited_total": self.safety.slew_limited_total,
            "clamped_total": self.safety.clamped_total,
            "camera_fps": self._camera.measured_fps,
            "unseen_s": np.maximum(now - self._last_seen, 0.0),
        }
        out = {"hardware": hw}
        if self.truncated_reason:
            out["truncated_reason"] = self.truncated_reason
        return out

    # -- internals ---------------------------------------------------------------------------------
    def _check_open(self):
        if self._closed:
            raise RuntimeError("HardwareDisplay is closed")

    def _raise_heartbeat_error(self):
        if self._hb_error is not None:
            err, self._hb_error = self._hb_error, None
            raise LinkError(f"heartbeat failed: {err}") from err

    def _send(self, heights_mm: np.ndarray) -> None:
        safe, _, _ = self.safety.limit(heights_mm)
        reply = self._link.request(SetHeights(safe))
        self._last_tx = time.monotonic()
        self._take_status(reply)
        self.safety.accept(safe)
        self._sent = safe

    def _take_status(self, reply) -> None:
        if not isinstance(reply, Status):
            raise LinkError(f"device answered with {type(reply).__name__}, expected Status")
        self._status = reply
        if reply.measured_mm is not None:
            self._measured = reply.measured_mm
        if reply.status & STATUS_WATCHDOG_FLAT or not reply.status & STATUS_READY:
            self.safety.reset()
            self._sent = np.zeros(self.config.shape)
            why = "its watchdog flattened the surface" if reply.status & STATUS_WATCHDOG_FLAT else "it is not ready"
            raise DeviceFault(f"device on {self.hw.serial.port} refuses commands: {why} (faults {reply.fault_names()}); reset() re-arms it")

    def _period(self, heights_mm: np.ndarray) -> None:
        """Send one command, wait for the period's deadline, read the ball state."""
        self._send(heights_mm)
        period = self.config.control_period_s
        deadline = self._t_next
        now = time.monotonic()
        if now < deadline:
            time.sleep(deadline - now)
        elif now - deadline > self.hw.late_tolerance_s:
            self.deadline_misses += 1
            self.worst_lateness_s = max(self.worst_lateness_s, now - deadline)
        self._t_next = deadline + period if now - deadline < period else time.monotonic() + period
        self._state = self._read_state()

    def _read_state(self) -> BallState:
        _, t, _, result = self._camera.latest(self.hw.camera.max_frame_age_s)
        pos, vel, visible = result
        now = time.monotonic()
        self._last_seen[visible] = now
        unseen = now - self._last_seen
        missing = np.flatnonzero(unseen > self.hw.ball_missing_timeout_s)
        if len(missing) and self.truncated_reason is None:
            names = ", ".join(f"ball {i} ({self.balls[i].colour})" for i in missing)
            self.truncated_reason = f"{names} not seen by the camera for more than {self.hw.ball_missing_timeout_s:.2f} s"
        prev = self._state.positions if self._state is not None else np.full((self.n_balls, 2), np.nan)
        pos = np.where(np.isfinite(pos), pos, prev)
        return BallState(pos, np.where(visible[:, None], vel, 0.0), t - self._t0, visible)

    def _ramp_flat(self) -> None:
        """Down to 0 mm at the slew limit, one command per control period."""
        for cmd in self.safety.flat_ramp():
            self._send(cmd)
            time.sleep(self.config.control_period_s)

    def _heartbeat(self) -> None:
        while not self._hb_stop.wait(self._heartbeat_s / 2):
            if not self._hb_enabled.is_set() or time.monotonic() - self._last_tx < self._heartbeat_s:
                continue
            try:
                reply = self._link.request(Heartbeat())
                self._last_tx = time.monotonic()
                if isinstance(reply, Status):
                    self._status = reply
            except Exception as e:  # raised in the main thread at the next advance()
                self._hb_error = e
                self._hb_enabled.clear()

    def _fail(self, error: BaseException) -> None:
        """Best-effort flat after an error: a failing ramp stops at its first error (bounded time)."""
        self.last_error = f"{type(error).__name__}: {error}"
        self._failed = True
        self._hb_enabled.clear()
        if self._link is None or not self._link.is_open:
            return
        try:
            self._ramp_flat()
        except BaseException:
            pass

    def _wait_visible(self, deadline: float) -> None:
        while True:
            self._period(np.zeros(self.config.shape))
            if self._state.visible.all():
                return
            if time.monotonic() > deadline:
                lost = [f"ball {i} ({b.colour})" for i, b in enumerate(self.balls) if not self._state.visible[i]]
                raise ResetError(f"reset: {', '.join(lost)} not seen by the camera within {self.hw.reset.timeout_s:.1f} s")

    def _placed(self, targets: np.ndarray, idx: np.ndarray) -> np.ndarray:
        s, r = self._state, self.hw.reset
        d = np.linalg.norm(s.positions[idx] - targets[idx], axis=1)
        v = np.linalg.norm(s.velocities[idx], axis=1)
        return (d < r.tolerance_px) & (v < r.max_speed_px_s) & s.visible[idx]

    def _drive_to(self, targets: np.ndarray, deadline: float) -> None:
        """Automatic reset: the APF (Eqs. 5, 19-21 and the PPF) drives each controlled ball to its start."""
        from baselines.apf import kpf
        from baselines.apf.controller import APFController, Geometry
        from baselines.apf.params import TABLE_I

        ctrl, p = APFController(Geometry.of(self.config), TABLE_I), TABLE_I
        moving = np.array([not b.static for b in self.balls])
        idx, fixed = np.flatnonzero(moving), np.flatnonzero(~moving)
        settled = 0
        while True:
            if self._placed(targets, idx).all() and self._placed(targets, fixed).all():
                settled += 1
                if settled >= 3:
                    return
            else:
                settled = 0
            if time.monotonic() > deadline:
                d = np.linalg.norm(self._state.positions - targets, axis=1)
                raise ResetError(f"automatic reset: balls not at their starts within {self.hw.reset.timeout_s:.1f} s "
                                 f"(distances {np.round(d, 2).tolist()} pixel, tolerance {self.hw.reset.tolerance_px})")
            s = self._state
            pos = s.positions[idx]
            desired = kpf.multi_agent(pos, targets[idx], s.positions, p.a_v, p.r_v, p.sigma_v2)
            self._period(ctrl.surface(pos, s.velocities[idx], desired))

    def _wait_placed(self, targets: np.ndarray, deadline: float) -> None:
        print(f"shapeball: place the balls at {np.round(targets, 2).tolist()} (pixel); waiting up to "
              f"{max(deadline - time.monotonic(), 0):.0f} s", flush=True)
        idx = np.arange(self.n_balls)
        while not self._placed(targets, idx).all():
            if time.monotonic() > deadline:
                raise ResetError(f"reset: balls not placed at their starts within {self.hw.reset.timeout_s:.1f} s")
            self._period(np.zeros(self.config.shape))
