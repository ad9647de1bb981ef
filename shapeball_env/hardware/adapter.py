"""The device adapter interface and the data it exchanges: what a lab implements to drive its own display.

An adapter implements ``ActuatorLink``: ``open()`` starts a session (the device commands 0 mm
everywhere) and returns its ``DeviceInfo`` (geometry, height and slew limits, watchdog period, control
period); ``send_heights(mm)`` sends one command for every actuator and returns the device's ``Status``
(READY or not, latched faults, violations, measured heights where the device has them, else None);
``heartbeat()`` keeps the current command and feeds the device's watchdog; ``status`` is the newest
``Status`` (None before any); ``close()`` releases the port; ``is_open``; ``port`` names the device in
messages; ``stats`` counts retries and bad frames (``link_errors.LinkStats``). Heights in mm, already
on the 0.01 mm grid. Failures raise the ``link_errors`` (``LinkTimeout``, ``LinkDisconnected``,
``LinkReconnected``, all ``LinkError``). An adapter checks nothing: clamping, slew limiting, the
heartbeat schedule and the flat ramp live above it (``actuator_session``), the same for every adapter.

Implementations: ``actuator_link.SerialActuatorLink`` (this project's protocol v1, whose wire format
``protocol`` encodes these types in), ``ascii_link.AsciiActuatorLink`` (a line-based example);
``link_adapters`` picks one from the hardware config's ``link`` section.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from .link_errors import LinkStats

# status bits
STATUS_READY = 0x01
STATUS_WATCHDOG_FLAT = 0x02  # the watchdog flattened the surface since the previous status
STATUS_CLAMPED = 0x04  # the device clamped the last command to its own limits

# fault bits (latched until the next HELLO)
FAULT_HEIGHT_LIMIT = 0x0001
FAULT_SLEW_LIMIT = 0x0002
FAULT_BAD_FRAME = 0x0004
FAULT_WATCHDOG = 0x0008
FAULT_ACTUATOR = 0x0010
FAULT_NAMES = {
    FAULT_HEIGHT_LIMIT: "height_limit",
    FAULT_SLEW_LIMIT: "slew_limit",
    FAULT_BAD_FRAME: "bad_frame",
    FAULT_WATCHDOG: "watchdog",
    FAULT_ACTUATOR: "actuator",
}


@dataclass(frozen=True)
class DeviceInfo:
    """Device -> host: geometry and limits. max_slew_mm: largest change of one actuator's command
    between consecutive SetHeights; watchdog_s: silence after which the device flattens itself;
    control_period_s: the device's nominal control period; measures_heights: Status carries heights."""

    rows: int
    cols: int
    max_height_mm: float
    max_slew_mm: float
    watchdog_s: float
    control_period_s: float
    measures_heights: bool


@dataclass(frozen=True)
class Status:
    """Device -> host: status bits, latched fault bits, the count of out-of-limit commands the device
    received since power-up, and the measured heights (mm, (rows, cols)) or None."""

    status: int
    faults: int
    violations: int
    measured_mm: np.ndarray | None = field(default=None)

    def __eq__(self, other):
        if not isinstance(other, Status) or (self.status, self.faults, self.violations) != (
            other.status,
            other.faults,
            other.violations,
        ):
            return False
        if self.measured_mm is None or other.measured_mm is None:
            return self.measured_mm is None and other.measured_mm is None
        return np.array_equal(self.measured_mm, other.measured_mm)

    def fault_names(self) -> list[str]:
        return [name for bit, name in FAULT_NAMES.items() if self.faults & bit]


class ActuatorLink(Protocol):
    port: str
    status: Status | None

    def open(self) -> DeviceInfo: ...

    def send_heights(self, heights_mm: np.ndarray) -> Status: ...

    def heartbeat(self) -> Status: ...

    def close(self) -> None: ...

    @property
    def is_open(self) -> bool: ...

    @property
    def stats(self) -> LinkStats: ...
