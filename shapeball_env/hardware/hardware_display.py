"""The physical shape display as a ``Display``: heights over the actuator link, balls from the tracker.

Composition: ``actuator_session.ActuatorSession`` (the host's safety layer: clamp, slew limit
against every command the device may hold, watchdog heartbeat, flat ramp) above the device adapter
the config's ``link`` names (``link_adapters``: protocol v1, the ASCII example or a lab's own);
the ball tracker the config's ``tracking`` names (``ball_sources``: the camera and OpenCV colour
blobs of ``ball_tracking``, a motion-capture feed, or a lab's own ``ball_source.BallSource``);
``scheduler.ControlScheduler`` (control-period deadlines); ``reset_strategies`` (how the balls get
to their starts: in reset mode "apf" the ``reset_driver`` given, else the "apf" of
``plugins.RESET_DRIVERS``, looked up when the display is built).

Each ``advance`` runs one control period in real time: the command is limited, sent and
acknowledged, then the display sleeps to the period's deadline and reads the newest tracked ball
state (against the emulator in lock-step, ``lockstep_frames``: the state of the frames that command
produced, however late they arrive). Failures: any exception (link, camera, Ctrl-C) inside
reset/advance first flattens the surface (slew-limited ramp, best effort; the device's watchdog
covers a dead link) and silences the heartbeat, then propagates; ``reset()`` re-arms the device.
``close`` (also registered with atexit) ramps flat and releases everything. ``reset`` seeds nothing
(the hardware has no randomness).
"""

from __future__ import annotations

import atexit
import logging
import time
import weakref
from collections.abc import Sequence

import numpy as np

from ..display import BallSpec, BallState, Display
from ..plugins import RESET_DRIVERS
from .actuator_session import ActuatorSession, DeviceFault
from .ball_source import BallSource
from .ball_sources import ball_source_factory
from .hardware_config import HardwareConfig, load_hardware_config
from .link_adapters import make_link
from .reset_strategies import STRATEGIES, ResetDriver, ResetError, drive_to, wait_visible
from .scheduler import ControlScheduler

__all__ = ["DeviceFault", "HardwareDisplay", "ResetError"]
log = logging.getLogger(__name__)


class HardwareDisplay(Display):
    """``reset_driver`` moves the balls to their starts in reset mode "apf" (default: the reset driver
    registered as "apf", the paper's APF once baselines is installed); other modes need none."""

    def __init__(
        self, hardware: HardwareConfig | dict | str, balls: Sequence[BallSpec], reset_driver: ResetDriver | None = None
    ):
        if not balls:
            raise ValueError("a display needs at least one ball")
        self.hw = load_hardware_config(hardware)
        self.config = self.hw.display_config()
        self.balls = tuple(balls)
        if reset_driver is None and self.hw.reset.mode == "apf":
            reset_driver = RESET_DRIVERS.factory("apf")(self.config)
        self.reset_driver = reset_driver
        self._closed = False
        self._command = np.zeros(self.config.shape)
        self._state: BallState | None = None
        self._t0 = time.monotonic()
        self.last_error: str | None = None
        self.close_error: str | None = None
        self._failed = False  # after a failure the device's command is unknown: reset() re-arms it
        self.steps = 0
        self.scheduler = ControlScheduler(self.config.control_period_s, self.hw.late_tolerance_s)
        # both set below; None only while a failing __init__ closes what it opened (close() checks)
        self.actuators: ActuatorSession = None  # type: ignore[assignment]
        self.tracking: BallSource = None  # type: ignore[assignment]
        make_tracking = ball_source_factory(self.hw)  # a bad tracker is refused before the device opens
        try:
            link = make_link(self.hw.link, self.hw.serial, self.config)
            self.actuators = ActuatorSession(link, self.config, self.hw.safety)
            self.tracking = make_tracking(self.balls, self.config.ball_diameter_mm / 2, self.heights_mm)
        except BaseException:
            self.close()
            raise
        ref = weakref.ref(self)

        def close_at_exit() -> None:
            if (d := ref()) is not None:
                d.close()

        self._atexit = close_at_exit
        atexit.register(self._atexit)

    @property
    def device(self):
        """The device's ``DeviceInfo`` (limits, watchdog, control period)."""
        return self.actuators.device

    # -- Display interface -------------------------------------------------------------------------
    def reset(self, positions_px: np.ndarray, seed: int | None = None) -> BallState:
        self._check_open()
        positions_px = np.asarray(positions_px, dtype=float)
        if positions_px.shape != (self.n_balls, 2):
            raise ValueError(f"positions_px must have shape ({self.n_balls}, 2), got {positions_px.shape}")
        act = self.actuators
        act.heartbeat.enable()
        try:
            if self._failed or not act.ready:
                act.rearm()  # the device flattens, re-arms its watchdog and clears latched faults
                self._failed = False
            act.flatten()
            self._command[:] = 0.0
            r = self.hw.reset
            deadline = time.monotonic() + r.timeout_s
            self.scheduler.start()
            state = wait_visible(self._period, self.balls, self.config, r, deadline)
            if r.mode == "apf":
                assert self.reset_driver is not None  # __init__ takes the registered one in mode apf
                drive_to(self._period, state, positions_px, self.balls, self.config, r, deadline, self.reset_driver)
            else:
                STRATEGIES[r.mode](self._period, state, positions_px, self.balls, self.config, r, deadline)
            self.steps = 0
            self.scheduler.reset_counters()
            self.tracking.restart()
            self._t0 = time.monotonic()
            self.scheduler.start(self.config.control_period_s)
            self._state = self.tracking.read(self._t0, self._state)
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
            self.actuators.heartbeat.raise_error()
            state = self._period(self._command)
            self.steps += 1
            return state
        except BaseException as e:
            self._fail(e)
            raise

    def state(self) -> BallState:
        assert self._state is not None, "reset() first"
        return self._state

    @property
    def latest_state(self) -> BallState | None:
        """The newest ball state read in a control period (None before any), for observers such as
        the live view; safe to read from another thread."""
        return self._state

    def heights_mm(self) -> np.ndarray:
        """Measured heights if the device reports them, else the last acknowledged command (mm)."""
        st = self.actuators.status
        return (st.measured_mm if st is not None and st.measured_mm is not None else self.actuators.commanded_mm).copy()

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        if getattr(self, "_atexit", None) is not None:
            atexit.unregister(self._atexit)
        if self.actuators is not None:
            self.close_error = self.actuators.close()
        if self.tracking is not None:
            self.tracking.close()

    # -- hardware extras ---------------------------------------------------------------------------
    def extra_info(self) -> dict:
        """``Display.extra_info`` hook: ``{"hardware": diagnostics}`` in every step's info (deadline
        misses, link retries and bad frames, device faults and violations, slew-limited and clamped
        entries, the tracker's update rate Hz as camera_fps, how long each ball has been unseen, s),
        plus ``"truncated_reason"`` once a ball was lost from view for longer than
        ``ball_missing_timeout_s``."""
        act, sched = self.actuators, self.scheduler
        st, ls = act.status, act.link.stats
        hw = {
            "deadline_misses": sched.deadline_misses,
            "worst_lateness_s": sched.worst_lateness_s,
            "steps": self.steps,
            "round_trip_s": ls.last_round_trip_s,
            "link_retries": ls.retries,
            "link_bad_frames": ls.bad_frames,
            "device_faults": st.fault_names() if st else [],
            "device_violations": st.violations if st else 0,
            "slew_limited_total": act.safety.slew_limited_total,
            "clamped_total": act.safety.clamped_total,
            "camera_fps": self.tracking.measured_fps,
            "unseen_s": self.tracking.unseen_s(),
        }
        out: dict = {"hardware": hw}
        if self.tracking.truncated_reason:
            out["truncated_reason"] = self.tracking.truncated_reason
        return out

    def sensing_metadata(self) -> dict:
        """``Display.sensing_metadata``: the OpenCV tracker's velocities are the paper's filter (Eqs.
        26-28) at its camera rate; another tracker's are its own estimate. The latency is not known."""
        kind = str(self.hw.tracking.get("kind", "opencv"))
        tracker = getattr(self.tracking, "tracker", None)
        rate = getattr(tracker, "rate_hz", None) or self.tracking.measured_fps or self.hw.camera.fps
        out: dict = {"velocities": "filtered" if kind == "opencv" else "estimated", "tracker": kind}
        if rate:
            out["camera_hz"] = float(rate)
        return out

    # -- internals ---------------------------------------------------------------------------------
    def _check_open(self):
        if self._closed:
            raise RuntimeError("HardwareDisplay is closed")

    def _period(self, heights_mm: np.ndarray) -> BallState:
        """Send one command, wait for the period's deadline, read the ball state (in the emulator's
        lock-step mode, from the last of the ``lockstep_frames`` frames the command produced)."""
        n = self.hw.lockstep_frames
        mark = self.tracking.frame_index() + n - 1 if n else None
        self.actuators.send(heights_mm)
        self.scheduler.wait()
        self._state = self.tracking.read(self._t0, self._state, mark)
        return self._state

    def _fail(self, error: BaseException) -> None:
        """Best-effort flat after an error: a failing ramp stops at its first error (bounded time)."""
        self.last_error = f"{type(error).__name__}: {error}"
        self._failed = True
        self.actuators.heartbeat.disable()  # a failed host goes quiet: the device's watchdog takes over
        if not self.actuators.link.is_open:
            return
        try:
            self.actuators.flatten()
        except BaseException as e:
            log.warning(
                "could not flatten after %s (%s: %s); relying on the device watchdog",
                self.last_error,
                type(e).__name__,
                e,
            )
