"""The host end of the serial link (pyserial): one request, one reply, with bounded waits.

Every request gets a fresh sequence number and waits for the device's reply carrying it; invalid
frames and stale replies are discarded (counted in ``stats``). Timeouts: ``write_timeout_s`` on each
write, ``reply_timeout_s`` per try; a request is re-sent ``retries`` times (SetHeights and Heartbeat
are idempotent), then ``LinkTimeout``. Port access is exclusive (``exclusive=True``: a second host
process gets ``LinkError`` at open). Reconnection policy: on an I/O error (cable pulled, device
reset) the port is closed and reopened up to ``reconnect_attempts`` times, ``reconnect_delay_s``
apart, followed by a HELLO (which flattens the device). A successful reconnection raises
``LinkReconnected`` (the request is not re-sent: it was limited against a command the device no
longer holds; the caller resets and goes on); if every attempt fails, ``LinkDisconnected``. The
caller flattens the surface after any error; the device's watchdog flattens it when even that
cannot be sent.
"""

from __future__ import annotations

import threading
import time

import serial

try:
    import termios

    _IO_ERRORS: tuple[type[BaseException], ...] = (serial.SerialException, OSError, termios.error)
except ImportError:  # not POSIX
    _IO_ERRORS = (serial.SerialException, OSError)

from .adapter import DeviceInfo, Status
from .link_errors import LinkDisconnected, LinkError, LinkReconnected, LinkStats, LinkTimeout
from .protocol import FrameDecoder, Hello, Message, ProtocolError, encode

__all__ = ["LinkDisconnected", "LinkError", "LinkReconnected", "LinkStats", "LinkTimeout", "SerialLink"]


class SerialLink:
    """Request/reply transport over ``port`` (a device path or any pyserial URL, e.g. ``loop://``)."""

    def __init__(
        self,
        port: str,
        baudrate: int = 1_000_000,
        write_timeout_s: float = 0.05,
        reply_timeout_s: float = 0.1,
        retries: int = 2,
        reconnect_attempts: int = 2,
        reconnect_delay_s: float = 0.2,
    ):
        self.port, self.baudrate = port, baudrate
        self.write_timeout_s, self.reply_timeout_s = write_timeout_s, reply_timeout_s
        self.retries, self.reconnect_attempts, self.reconnect_delay_s = retries, reconnect_attempts, reconnect_delay_s
        self.stats = LinkStats()
        self._lock = threading.Lock()
        self._seq = 0
        self._decoder = FrameDecoder()
        self._serial: serial.SerialBase | None = None
        self.info: DeviceInfo | None = None
        self.last_error: str | None = None
        self._open()

    # -- public --------------------------------------------------------------------------------------
    def hello(self) -> DeviceInfo:
        reply = self.request(Hello())
        if not isinstance(reply, DeviceInfo):
            raise LinkError(f"device on {self.port} answered HELLO with {type(reply).__name__}, expected DeviceInfo")
        self.info = reply
        return reply

    def request(self, msg: Message) -> Message:
        """Send ``msg``, return the device's reply (``DeviceInfo`` or ``Status``)."""
        with self._lock:
            if self._serial is None:
                raise LinkDisconnected(f"serial link to {self.port} is closed")
            self.stats.requests += 1
            t0 = time.monotonic()
            last = "no reply"
            for attempt in range(self.retries + 1):
                if attempt:
                    self.stats.retries += 1
                try:
                    reply = self._try_once(msg)
                except serial.SerialTimeoutException:  # the write did not drain in time: one failed try
                    last = f"write not completed within {self.write_timeout_s:.3f} s"
                    continue
                except _IO_ERRORS as e:  # pyserial leaks termios.error on a vanished pty
                    self._reconnect(e)
                    continue
                if reply is not None:
                    self.stats.last_round_trip_s = time.monotonic() - t0
                    return reply
                last = f"no valid reply within {self.reply_timeout_s:.3f} s"
            self.last_error = (
                f"device on {self.port} did not answer {type(msg).__name__} after {self.retries + 1} tries "
                f"({last}; {self.stats.bad_frames} bad frames so far)"
            )
            raise LinkTimeout(self.last_error)

    def close(self) -> None:
        with self._lock:
            if self._serial is not None:
                try:
                    self._serial.close()
                except _IO_ERRORS:
                    pass
                self._serial = None

    @property
    def is_open(self) -> bool:
        return self._serial is not None

    # -- internals -----------------------------------------------------------------------------------
    def _open(self) -> None:
        try:
            self._serial = serial.serial_for_url(
                self.port, baudrate=self.baudrate, timeout=0.01, write_timeout=self.write_timeout_s, exclusive=True
            )
        except _IO_ERRORS + (ValueError,) as e:
            raise LinkDisconnected(f"cannot open serial port {self.port}: {e}") from e
        self._decoder = FrameDecoder()

    def _try_once(self, msg: Message) -> Message | None:
        ser = self._serial
        assert ser is not None, "request() and _reconnect() call this on an open port only"
        self._seq = (self._seq + 1) & 0xFFFF
        seq = self._seq
        ser.reset_input_buffer()
        ser.write(encode(msg, seq))
        ser.flush()
        deadline = time.monotonic() + self.reply_timeout_s
        while time.monotonic() < deadline:
            data = ser.read(max(1, ser.in_waiting))
            if not data:
                continue
            for item in self._decoder.feed(data):
                if isinstance(item, ProtocolError):
                    self.stats.bad_frames += 1
                    continue
                rseq, reply = item
                if rseq != seq or not isinstance(reply, (DeviceInfo, Status)):
                    self.stats.stale_replies += 1
                    continue
                return reply
        return None

    def _reconnect(self, cause: BaseException) -> None:
        try:
            if self._serial is not None:
                self._serial.close()
        except _IO_ERRORS + (AttributeError,):
            pass
        self._serial = None
        for _ in range(self.reconnect_attempts):
            time.sleep(self.reconnect_delay_s)
            try:
                self._open()
            except LinkDisconnected:
                continue
            self.stats.reconnects += 1
            try:
                reply = self._try_once(Hello())
            except _IO_ERRORS:
                reply = None
            if isinstance(reply, DeviceInfo):
                self.info = reply
                raise LinkReconnected(
                    f"serial link to {self.port} dropped ({cause}) and was re-opened; the device restarted flat"
                ) from cause
        self._serial = None
        self.last_error = (
            f"serial link to {self.port} lost ({cause}); {self.reconnect_attempts} reconnection attempts failed"
        )
        raise LinkDisconnected(self.last_error) from cause
