"""A second device adapter, the worked example: a line-based ASCII protocol of the kind hobby
firmware speaks (spec and a walk-through: docs/connect-your-display.md).

Lines end in ``\\n`` and carry an NMEA-style checksum ``*HH`` (XOR of every byte before ``*``, two
hex digits). Host -> device: ``HELLO`` (the device flattens, arms its watchdog and answers
``READY <rows> <cols>``); ``H <seq> <h_0> ... <h_n-1>`` (one command for every actuator, row-major,
integers in 0.01 mm; answered ``OK <seq>``); ``P <seq>`` (a heartbeat: keep the command, feed the
watchdog; ``OK <seq>``). A device whose watchdog flattened the surface answers ``WDT <seq>`` and
refuses commands until HELLO; a line it cannot use (wrong count, a value outside its range) is
answered ``ERR <seq> <reason>`` and not applied. The device reports no measured heights, no
violation count, no geometry beyond rows and cols: its height limit, slew limit and watchdog period
are the adapter's options (what the firmware enforces), and the control period is the display's.

``AsciiActuatorLink(display_config, port, ...)`` implements ``adapter.ActuatorLink`` over
pyserial: one request at a time, a fresh ``seq`` per try, a reply with another seq or a bad
checksum is discarded (counted), ``retries`` re-sends, then ``LinkTimeout``; an I/O error is
``LinkDisconnected`` (no reconnection: the device's watchdog flattens a surface the host lost).
"""

from __future__ import annotations

import time

import numpy as np
import serial

from ..config import DisplayConfig
from .adapter import FAULT_WATCHDOG, STATUS_READY, STATUS_WATCHDOG_FLAT, DeviceInfo, Status
from .link_errors import LinkDisconnected, LinkError, LinkStats, LinkTimeout
from .protocol import HEIGHT_LSB_MM

MAX_LINE_BYTES = 4096


def checksum(body: bytes) -> int:
    """XOR of ``body``'s bytes (the ``*HH`` of a line)."""
    x = 0
    for b in body:
        x ^= b
    return x


def format_line(*fields) -> bytes:
    """``fields`` joined by spaces, with ``*HH`` and ``\\n``: ``format_line("P", 7) == b"P 7*47\\n"``."""
    body = " ".join(str(f) for f in fields).encode("ascii")
    return body + b"*%02X\n" % checksum(body)


def parse_line(line: bytes) -> list[str] | None:
    """The fields of one line (without ``\\n``), or None if its checksum is missing or wrong."""
    body, star, tail = line.rstrip(b"\r").rpartition(b"*")
    if not star or len(tail) != 2:
        return None
    try:
        if int(tail, 16) != checksum(body):
            return None
        return body.decode("ascii").split()
    except (ValueError, UnicodeDecodeError):
        return None


class AsciiActuatorLink:
    """The ASCII line protocol over a serial port. max_height_mm (default: the display's), max_slew_mm
    (per command) and watchdog_s are the firmware's own limits; timeouts in s."""

    def __init__(
        self,
        display: DisplayConfig,
        port: str,
        baudrate: int = 1_000_000,
        max_slew_mm: float = 8.0,
        watchdog_s: float = 0.5,
        max_height_mm: float | None = None,
        write_timeout_s: float = 0.05,
        reply_timeout_s: float = 0.1,
        retries: int = 2,
    ):
        self.display, self.port, self.baudrate = display, port, baudrate
        self.max_slew_mm, self.watchdog_s = float(max_slew_mm), float(watchdog_s)
        self.max_height_mm = float(display.max_height_mm if max_height_mm is None else max_height_mm)
        self.write_timeout_s, self.reply_timeout_s, self.retries = write_timeout_s, reply_timeout_s, retries
        self.status: Status | None = None
        self.stats = LinkStats()
        self._serial: serial.SerialBase | None = None
        self._buffer = b""
        self._seq = 0

    def open(self) -> DeviceInfo:
        """Open the port if needed, say HELLO, check the device's READY rows cols."""
        if self._serial is None:
            try:
                self._serial = serial.serial_for_url(
                    self.port, baudrate=self.baudrate, timeout=0.01, write_timeout=self.write_timeout_s, exclusive=True
                )
            except (serial.SerialException, OSError, ValueError) as e:
                raise LinkDisconnected(f"cannot open serial port {self.port}: {e}") from e
        fields = self._request(lambda seq: format_line("HELLO"), lambda f: f[:1] == ["READY"] and len(f) == 3)
        return DeviceInfo(
            int(fields[1]),
            int(fields[2]),
            self.max_height_mm,
            self.max_slew_mm,
            self.watchdog_s,
            self.display.control_period_s,
            False,
        )

    def send_heights(self, heights_mm: np.ndarray) -> Status:
        values = np.rint(np.asarray(heights_mm, dtype=float).ravel() / HEIGHT_LSB_MM).astype(int)
        return self._status(lambda seq: format_line("H", seq, *values.tolist()))

    def heartbeat(self) -> Status:
        return self._status(lambda seq: format_line("P", seq))

    def close(self) -> None:
        if self._serial is not None:
            try:
                self._serial.close()
            except (serial.SerialException, OSError):
                pass
            self._serial = None

    @property
    def is_open(self) -> bool:
        return self._serial is not None

    # -- internals ---------------------------------------------------------------------------------
    def _status(self, line) -> Status:
        fields = self._request(line, lambda f: f[:1] in (["OK"], ["WDT"], ["ERR"]) and len(f) >= 2)
        if fields[0] == "ERR":
            raise LinkError(f"device on {self.port} rejected the command: {' '.join(fields[2:]) or 'no reason given'}")
        watchdog = fields[0] == "WDT"
        self.status = Status(STATUS_WATCHDOG_FLAT if watchdog else STATUS_READY, FAULT_WATCHDOG if watchdog else 0, 0)
        return self.status

    def _request(self, line, accept) -> list[str]:
        """Send ``line(seq)`` until a reply ``accept``s (and, but for READY, echoes seq); its fields."""
        if self._serial is None:
            raise LinkDisconnected(f"serial link to {self.port} is closed; call open() first")
        self.stats.requests += 1
        t0 = time.monotonic()
        for attempt in range(self.retries + 1):
            self.stats.retries += attempt > 0
            self._seq = (self._seq + 1) % 65536
            try:
                self._serial.reset_input_buffer()
                self._buffer = b""
                self._serial.write(line(self._seq))
                self._serial.flush()
                fields = self._read_reply(accept)
            except serial.SerialTimeoutException:
                continue
            except (serial.SerialException, OSError) as e:
                self.close()
                raise LinkDisconnected(f"serial link to {self.port} lost ({e})") from e
            if fields is not None:
                self.stats.last_round_trip_s = time.monotonic() - t0
                return fields
        raise LinkTimeout(
            f"device on {self.port} did not answer after {self.retries + 1} tries of "
            f"{self.reply_timeout_s:.3f} s ({self.stats.bad_frames} bad lines so far)"
        )

    def _read_reply(self, accept) -> list[str] | None:
        assert self._serial is not None, "_request() reads from an open port only"
        deadline = time.monotonic() + self.reply_timeout_s
        while time.monotonic() < deadline:
            self._buffer += self._serial.read(max(1, self._serial.in_waiting))
            while b"\n" in self._buffer:
                raw, self._buffer = self._buffer.split(b"\n", 1)
                fields = parse_line(raw)
                if fields is None or not accept(fields):
                    self.stats.bad_frames += 1
                elif fields[0] != "READY" and fields[1] != str(self._seq):
                    self.stats.stale_replies += 1
                else:
                    return fields
            if len(self._buffer) > MAX_LINE_BYTES:
                self._buffer = b""
                self.stats.bad_frames += 1
        return None
