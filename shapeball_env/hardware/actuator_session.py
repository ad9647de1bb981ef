"""The host's safety layer above an actuator link: every command is limited before any byte is written.

``ActuatorSession(link, display_config, safety_config)`` opens the link (HELLO; the device's
geometry, height limit and control period are checked against the config) and then owns it:
``send(heights_mm)`` clamps and slew-limits the command against every command the device may hold,
acknowledged or not (``safety.SafetyLimiter``), sends it and checks the device's status;
a ``HeartbeatThread`` feeds the device's watchdog while the host is idle; ``flatten()`` ramps to
0 mm at the slew limit, one command per control period, and raises at its first error; ``rearm()``
restarts the device flat after a failure; ``close()`` flattens (best effort: the device's watchdog
flattens a surface the host cannot reach) and releases the link. Heights in mm, times in s.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable

import numpy as np

from ..config import DisplayConfig
from .adapter import STATUS_READY, STATUS_WATCHDOG_FLAT, ActuatorLink, DeviceInfo, Status
from .hardware_config import SafetyConfig
from .heartbeat import HeartbeatThread
from .link_errors import LinkReconnected
from .safety import SafetyLimiter

log = logging.getLogger(__name__)


class DeviceFault(RuntimeError):
    """The device reported it is not accepting commands (watchdog tripped, actuator fault)."""


class ActuatorSession:
    def __init__(self, link: ActuatorLink, config: DisplayConfig, safety: SafetyConfig):
        self.link, self.config = link, config
        self._lock = threading.Lock()  # one exchange at a time: limit, send and bookkeeping together
        self.commanded_mm = np.zeros(config.shape)  # the last command the device acknowledged
        try:
            self.device = self._hello()
        except BaseException:
            link.close()
            raise
        slew_mm = min(safety.max_slew_mm, self.device.max_slew_mm)
        self.safety = SafetyLimiter(config.shape, config.max_height_mm, slew_mm)
        self.heartbeat = HeartbeatThread(self._beat, safety.heartbeat_s or self.device.watchdog_s / 4)

    @property
    def status(self) -> Status | None:
        return self.link.status

    @property
    def ready(self) -> bool:
        st = self.link.status
        return st is not None and bool(st.status & STATUS_READY) and not st.status & STATUS_WATCHDOG_FLAT

    def send(self, heights_mm: np.ndarray) -> Status:
        """Limit ``heights_mm``, send it, return the device's status (``DeviceFault`` if it refuses)."""
        with self._lock:
            safe, _, _ = self.safety.limit(heights_mm)
            self.safety.may_hold(safe)  # before the write: a lost reply leaves it possibly applied
            reply = self._exchange(lambda: self.link.send_heights(safe))
            self.heartbeat.touch()
            self._check_ready(reply)
            self.safety.accept(safe)
            self.commanded_mm = safe
            return reply

    def flatten(self) -> None:
        """Down to 0 mm at the slew limit, one command per control period; raises at the first error."""
        for cmd in self.safety.flat_ramp():
            self.send(cmd)
            time.sleep(self.config.control_period_s)

    def rearm(self) -> None:
        """HELLO: the device flattens, re-arms its watchdog and clears its latched faults."""
        with self._lock:
            self.safety.may_hold(np.zeros(self.config.shape))
            self._hello()
            self._known_flat()

    def close(self) -> str | None:
        """Flatten, stop the heartbeat, release the link; the reason if flattening failed, else None."""
        error = None
        if self.link.is_open:
            try:
                self.flatten()
            except BaseException as e:
                error = f"could not flatten on close ({type(e).__name__}: {e}); relying on the device watchdog"
                log.warning(error)
        self.heartbeat.stop()
        self.link.close()
        return error

    # -- internals ---------------------------------------------------------------------------------
    def _hello(self) -> DeviceInfo:
        info = self._exchange(self.link.open)
        c, port = self.config, self.link.port
        if (info.rows, info.cols) != c.shape:
            raise ValueError(f"device on {port} has {info.rows}x{info.cols} actuators, config says {c.rows}x{c.cols}")
        if c.max_height_mm > info.max_height_mm + 1e-9:
            raise ValueError(f"config max_height_mm {c.max_height_mm} exceeds the device's limit {info.max_height_mm}")
        if abs(info.control_period_s - c.control_period_s) > 0.01 * c.control_period_s:
            raise ValueError(
                f"device control period {info.control_period_s * 1e3:.2f} ms differs from the config's "
                f"{c.control_period_s * 1e3:.2f} ms (its slew limit is per period)"
            )
        return info

    def _exchange(self, request: Callable):
        try:
            return request()
        except LinkReconnected:  # the link said HELLO to the re-opened device: it restarted flat
            self._known_flat()
            raise

    def _known_flat(self) -> None:
        if hasattr(self, "safety"):
            self.safety.reset()
        self.commanded_mm = np.zeros(self.config.shape)

    def _check_ready(self, reply: Status) -> None:
        if reply.status & STATUS_WATCHDOG_FLAT or not reply.status & STATUS_READY:
            self._known_flat()  # the device flattened itself and refuses commands until HELLO
            why = "its watchdog flattened the surface" if reply.status & STATUS_WATCHDOG_FLAT else "it is not ready"
            raise DeviceFault(
                f"device on {self.link.port} refuses commands: {why} (faults {reply.fault_names()}); reset() re-arms it"
            )

    def _beat(self) -> bool:
        if not self._lock.acquire(blocking=False):
            return False  # a command is being sent: that feeds the watchdog
        try:
            reply = self._exchange(self.link.heartbeat)
            if reply.status & STATUS_WATCHDOG_FLAT or not reply.status & STATUS_READY:
                self._known_flat()
            return True
        finally:
            self._lock.release()
