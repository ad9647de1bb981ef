"""The actuator link: the narrow interface through which the host's safety layer drives a device.

Every device adapter implements ``ActuatorLink``: ``open()`` starts a session (the device commands
0 mm everywhere) and returns its ``DeviceInfo`` (geometry, height and slew limits, watchdog period,
control period); ``send_heights(mm)`` sends one command for every actuator and returns the device's
``Status`` (READY or not, latched faults, violations, measured heights where the device has them,
else None); ``heartbeat()`` keeps the current command and feeds the device's watchdog; ``status`` is
the newest ``Status`` (None before any); ``close()`` releases the port; ``is_open``; ``port`` names
the device in messages; ``stats`` counts retries and bad frames (``LinkStats``). Heights in mm,
already on the 0.01 mm grid. Failures raise the ``link_errors`` (``LinkTimeout``,
``LinkDisconnected``, ``LinkReconnected``, all ``LinkError``). The link checks nothing: clamping,
slew limiting, the heartbeat schedule and the flat ramp live above it (``actuator_session``), the
same for every adapter. ``SerialActuatorLink`` speaks protocol v1 (``docs/hardware-protocol.md``)
over ``serial_link.SerialLink``; ``ascii_link`` is a second, simple adapter; ``link_adapters``
picks one from the hardware config.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from .hardware_config import SerialConfig
from .link_errors import LinkError, LinkStats
from .protocol import DeviceInfo, Heartbeat, SetHeights, Status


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


class SerialActuatorLink:
    """Protocol v1 over a serial port (``SerialConfig``: port, baud rate, timeouts, retries)."""

    def __init__(self, config: SerialConfig):
        from .serial_link import SerialLink  # pyserial only where this adapter is used

        self._make = SerialLink
        self.config = config
        self.port = config.port
        self.status: Status | None = None
        self._link: SerialLink | None = None

    def open(self) -> DeviceInfo:
        """Open the port if needed and say HELLO: the device flattens and re-arms its watchdog."""
        if self._link is None:
            c = self.config
            self._link = self._make(
                c.port,
                c.baudrate,
                c.write_timeout_s,
                c.reply_timeout_s,
                c.retries,
                c.reconnect_attempts,
                c.reconnect_delay_s,
            )
        return self._link.hello()

    def send_heights(self, heights_mm: np.ndarray) -> Status:
        return self._request(SetHeights(heights_mm))

    def heartbeat(self) -> Status:
        return self._request(Heartbeat())

    def close(self) -> None:
        if self._link is not None:
            self._link.close()

    @property
    def is_open(self) -> bool:
        return self._link is not None and self._link.is_open

    @property
    def stats(self) -> LinkStats:
        return self._link.stats if self._link is not None else LinkStats()

    def _request(self, msg) -> Status:
        if self._link is None:
            raise LinkError(f"actuator link to {self.port} is not open; call open() first")
        reply = self._link.request(msg)
        if not isinstance(reply, Status):
            raise LinkError(
                f"device on {self.port} answered {type(msg).__name__} with {type(reply).__name__}, expected Status"
            )
        self.status = reply
        return reply
