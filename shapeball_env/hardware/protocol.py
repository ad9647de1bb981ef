"""The shapeball device wire protocol, version 1 (spec: docs/hardware-protocol.md).

A frame is ``version u8 | type u8 | seq u16 | payload | crc32 u32`` (little-endian; CRC-32 of
zlib over everything before it), COBS-encoded and terminated by one 0x00 byte, so a receiver
resynchronises at the next 0x00 after lost or corrupted bytes. Heights travel as u16 in units of
``HEIGHT_LSB_MM`` (0.01 mm). The device answers each host frame with one frame carrying the same seq.

``encode`` builds wire bytes; ``decode_frame`` checks one frame (between delimiters) and raises only
``ProtocolError``; ``FrameDecoder`` splits a byte stream into frames.
"""

from __future__ import annotations

import struct
import zlib
from dataclasses import dataclass

import numpy as np

from .adapter import DeviceInfo, Status

PROTOCOL_VERSION = 1
HEIGHT_LSB_MM = 0.01
MAX_FRAME_BYTES = 1024
"""Longest decoded frame accepted (a 10x10 status with measured heights is 212 bytes)."""

# message types: host -> device below 0x80, device -> host from 0x80
HELLO, SET_HEIGHTS, HEARTBEAT = 0x01, 0x02, 0x03
INFO, STATUS = 0x81, 0x82

_HEADER = struct.Struct("<BBH")
_CRC = struct.Struct("<I")
_INFO = struct.Struct("<BBHHHIB")
_STATUS = struct.Struct("<BHIH")


class ProtocolError(ValueError):
    """A frame that is not a valid protocol-v1 frame (bad COBS, CRC, version, type or length)."""


# -- messages ------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Hello:
    """Host -> device: open a session; the device flattens, clears latched faults, arms its
    watchdog and answers with ``DeviceInfo``."""


@dataclass(frozen=True)
class Heartbeat:
    """Host -> device: keep the current command; resets the watchdog. Answered with ``Status``."""


@dataclass(frozen=True)
class SetHeights:
    """Host -> device: the (rows, cols) height command in mm (row-major [i, j]). Answered with ``Status``."""

    heights_mm: np.ndarray

    def __eq__(self, other):
        return isinstance(other, SetHeights) and np.array_equal(self.heights_mm, other.heights_mm)


Message = Hello | Heartbeat | SetHeights | DeviceInfo | Status


# -- COBS ------------------------------------------------------------------------------------------
def cobs_encode(data: bytes) -> bytes:
    """Consistent Overhead Byte Stuffing: ``data`` without any 0x00 byte (Cheshire & Baker 1999)."""
    out = bytearray()
    block = bytearray()
    for b in data:
        if b == 0:
            out.append(len(block) + 1)
            out += block
            block.clear()
        else:
            block.append(b)
            if len(block) == 254:
                out.append(255)
                out += block
                block.clear()
    out.append(len(block) + 1)
    out += block
    return bytes(out)


def cobs_decode(data: bytes) -> bytes:
    """Inverse of ``cobs_encode``; ProtocolError on a zero byte or a code running past the end."""
    out = bytearray()
    i, n = 0, len(data)
    while i < n:
        code = data[i]
        if code == 0:
            raise ProtocolError("COBS: zero byte inside a frame")
        end = i + code
        if end > n:
            raise ProtocolError("COBS: block runs past the end of the frame")
        block = data[i + 1 : end]
        if 0 in block:
            raise ProtocolError("COBS: zero byte inside a frame")
        out += block
        i = end
        if code != 255 and i < n:
            out.append(0)
    return bytes(out)


# -- encoding --------------------------------------------------------------------------------------
def heights_to_units(heights_mm: np.ndarray) -> np.ndarray:
    """mm -> u16 protocol units (0.01 mm), rounding to nearest; ProtocolError outside [0, 655.35] mm."""
    h = np.asarray(heights_mm, dtype=float)
    if not np.all(np.isfinite(h)):
        raise ProtocolError("heights must be finite")
    units = np.rint(h / HEIGHT_LSB_MM)
    if units.min(initial=0) < 0 or units.max(initial=0) > 0xFFFF:
        raise ProtocolError(f"heights must lie in [0, {0xFFFF * HEIGHT_LSB_MM:.2f}] mm")
    return units.astype("<u2")


def quantize_mm(heights_mm: np.ndarray) -> np.ndarray:
    """Heights rounded to the protocol's resolution (what the device will receive), mm."""
    return np.rint(np.asarray(heights_mm, dtype=float) / HEIGHT_LSB_MM) * HEIGHT_LSB_MM


def _grid(heights_mm: np.ndarray) -> bytes:
    h = np.asarray(heights_mm)
    if h.ndim != 2 or not (1 <= h.shape[0] <= 255 and 1 <= h.shape[1] <= 255):
        raise ProtocolError(f"heights must be a 2-D grid of at most 255 x 255, got shape {h.shape}")
    return bytes([h.shape[0], h.shape[1]]) + heights_to_units(h).tobytes()


def payload_of(msg: Message) -> tuple[int, bytes]:
    if isinstance(msg, Hello):
        return HELLO, b""
    if isinstance(msg, Heartbeat):
        return HEARTBEAT, b""
    if isinstance(msg, SetHeights):
        return SET_HEIGHTS, _grid(msg.heights_mm)
    if isinstance(msg, DeviceInfo):
        lsb = HEIGHT_LSB_MM
        return INFO, _INFO.pack(
            msg.rows,
            msg.cols,
            int(round(msg.max_height_mm / lsb)),
            int(round(msg.max_slew_mm / lsb)),
            int(round(msg.watchdog_s * 1e3)),
            int(round(msg.control_period_s * 1e6)),
            int(msg.measures_heights),
        )
    if isinstance(msg, Status):
        if msg.measured_mm is None:
            tail, n = b"", 0
        else:
            tail = _grid(msg.measured_mm)
            n = msg.measured_mm.size
        return STATUS, _STATUS.pack(msg.status & 0xFF, msg.faults & 0xFFFF, min(msg.violations, 0xFFFFFFFF), n) + tail
    raise TypeError(f"not a protocol message: {type(msg).__name__}")


def encode(msg: Message, seq: int) -> bytes:
    """Wire bytes of ``msg`` with sequence number ``seq`` (mod 2**16): COBS(frame) + b'\\x00'."""
    kind, payload = payload_of(msg)
    body = _HEADER.pack(PROTOCOL_VERSION, kind, seq & 0xFFFF) + payload
    return cobs_encode(body + _CRC.pack(zlib.crc32(body))) + b"\x00"


# -- decoding --------------------------------------------------------------------------------------
def _decode_grid(data: bytes, what: str) -> np.ndarray:
    if len(data) < 2:
        raise ProtocolError(f"{what}: missing grid size")
    rows, cols = data[0], data[1]
    if rows == 0 or cols == 0 or len(data) != 2 + 2 * rows * cols:
        raise ProtocolError(f"{what}: grid {rows}x{cols} does not match payload of {len(data)} bytes")
    return np.frombuffer(data[2:], dtype="<u2").reshape(rows, cols).astype(float) * HEIGHT_LSB_MM


def decode_frame(encoded: bytes) -> tuple[int, Message]:
    """(seq, message) of one COBS-encoded frame without its 0x00 delimiter; ProtocolError otherwise."""
    if len(encoded) > MAX_FRAME_BYTES + MAX_FRAME_BYTES // 254 + 2:
        raise ProtocolError(f"frame longer than {MAX_FRAME_BYTES} bytes")
    frame = cobs_decode(bytes(encoded))
    if len(frame) < _HEADER.size + _CRC.size:
        raise ProtocolError(f"frame of {len(frame)} bytes is shorter than header + CRC")
    body, (crc,) = frame[: -_CRC.size], _CRC.unpack(frame[-_CRC.size :])
    if zlib.crc32(body) != crc:
        raise ProtocolError("CRC mismatch")
    version, kind, seq = _HEADER.unpack(body[: _HEADER.size])
    if version != PROTOCOL_VERSION:
        raise ProtocolError(f"protocol version {version}, expected {PROTOCOL_VERSION}")
    payload = body[_HEADER.size :]
    if kind in (HELLO, HEARTBEAT):
        if payload:
            raise ProtocolError(f"message type {kind:#04x} carries no payload, got {len(payload)} bytes")
        return seq, Hello() if kind == HELLO else Heartbeat()
    if kind == SET_HEIGHTS:
        return seq, SetHeights(_decode_grid(payload, "SetHeights"))
    if kind == INFO:
        if len(payload) != _INFO.size:
            raise ProtocolError(f"DeviceInfo payload must be {_INFO.size} bytes, got {len(payload)}")
        rows, cols, hmax, slew, wd_ms, period_us, flags = _INFO.unpack(payload)
        if rows == 0 or cols == 0 or flags > 1:
            raise ProtocolError("DeviceInfo: bad geometry or flags")
        lsb = HEIGHT_LSB_MM
        return seq, DeviceInfo(rows, cols, hmax * lsb, slew * lsb, wd_ms * 1e-3, period_us * 1e-6, bool(flags))
    if kind == STATUS:
        if len(payload) < _STATUS.size:
            raise ProtocolError("Status payload too short")
        status, faults, violations, n = _STATUS.unpack(payload[: _STATUS.size])
        tail = payload[_STATUS.size :]
        if n == 0:
            if tail:
                raise ProtocolError("Status: trailing bytes without measured heights")
            return seq, Status(status, faults, violations, None)
        measured = _decode_grid(tail, "Status")
        if measured.size != n:
            raise ProtocolError(f"Status: {n} measured heights announced, grid holds {measured.size}")
        return seq, Status(status, faults, violations, measured)
    raise ProtocolError(f"unknown message type {kind:#04x}")


class FrameDecoder:
    """Splits a byte stream at 0x00 delimiters. ``feed`` returns, in order, ``(seq, message)`` for
    each valid frame and a ``ProtocolError`` instance for each invalid one (never raises them).
    An over-long run without delimiter is dropped and reported once."""

    def __init__(self, max_frame_bytes: int = MAX_FRAME_BYTES):
        self._buf = bytearray()
        self._limit = max_frame_bytes + max_frame_bytes // 254 + 2
        self._overflow = False

    def feed(self, data: bytes) -> list[tuple[int, Message] | ProtocolError]:
        out: list[tuple[int, Message] | ProtocolError] = []
        start = 0
        while True:
            k = data.find(b"\x00", start)
            if k < 0:
                self._append(data[start:], out)
                return out
            self._append(data[start:k], out)
            if self._overflow:
                self._overflow = False
            elif self._buf:
                try:
                    out.append(decode_frame(bytes(self._buf)))
                except ProtocolError as e:
                    out.append(e)
            self._buf.clear()
            start = k + 1

    def _append(self, part: bytes, out: list) -> None:
        if self._overflow:
            return
        self._buf += part
        if len(self._buf) > self._limit:
            self._buf.clear()
            self._overflow = True
            out.append(ProtocolError(f"no frame delimiter within {self._limit} bytes"))
