"""``SerialActuatorLink``: the device adapter (``adapter.ActuatorLink``) for this project's protocol v1
(``docs/hardware-protocol.md``, ``protocol``) over ``serial_link.SerialLink``."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from .adapter import DeviceInfo, Status
from .link_errors import LinkError, LinkStats
from .protocol import Heartbeat, SetHeights

if TYPE_CHECKING:
    from .hardware_config import SerialConfig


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
