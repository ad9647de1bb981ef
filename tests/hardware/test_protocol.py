"""Wire protocol v1: round trips, COBS, streaming decoder, and hypothesis fuzzing of the decoder."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from shapeball_env.hardware import adapter
from shapeball_env.hardware import protocol as pr
from shapeball_env.hardware.adapter import DeviceInfo, Status
from shapeball_env.hardware.protocol import (
    FrameDecoder,
    Heartbeat,
    Hello,
    ProtocolError,
    SetHeights,
    cobs_decode,
    cobs_encode,
    decode_frame,
    encode,
)

HEIGHTS = pr.quantize_mm(np.linspace(0, 20, 100).reshape(10, 10))
MESSAGES = [
    Hello(),
    Heartbeat(),
    SetHeights(HEIGHTS),
    DeviceInfo(10, 10, 20.0, 8.0, 0.25, 1 / 26, True),
    Status(adapter.STATUS_READY, adapter.FAULT_SLEW_LIMIT | adapter.FAULT_WATCHDOG, 3, HEIGHTS),
    Status(adapter.STATUS_READY, 0, 0, None),
]


def _strip(wire: bytes) -> bytes:
    assert wire.endswith(b"\x00") and b"\x00" not in wire[:-1]
    return wire[:-1]


@pytest.mark.parametrize("msg", MESSAGES, ids=lambda m: type(m).__name__)
def test_round_trip(msg):
    seq, back = decode_frame(_strip(encode(msg, 513)))
    assert seq == 513
    if isinstance(msg, DeviceInfo):
        assert back.rows == 10 and back.measures_heights
        assert back.max_slew_mm == pytest.approx(8.0) and back.watchdog_s == pytest.approx(0.25)
        assert back.control_period_s == pytest.approx(1 / 26, abs=1e-6)
    else:
        assert back == msg


def test_heights_resolution_and_range():
    h = np.full((10, 10), 12.3456)
    _, back = decode_frame(_strip(encode(SetHeights(h), 1)))
    assert np.allclose(back.heights_mm, 12.35)  # 0.01 mm resolution, rounded to nearest
    with pytest.raises(ProtocolError):
        encode(SetHeights(np.full((10, 10), -1.0)), 1)
    with pytest.raises(ProtocolError):
        encode(SetHeights(np.full((10, 10), np.nan)), 1)


def test_version_and_crc_are_checked():
    body = bytearray(pr.cobs_decode(_strip(encode(Hello(), 7))))
    body[0] = 2  # protocol version 2, valid CRC recomputed
    import struct
    import zlib

    frame = bytes(body[:-4]) + struct.pack("<I", zlib.crc32(bytes(body[:-4])))
    with pytest.raises(ProtocolError, match="version 2"):
        decode_frame(cobs_encode(frame))
    wire = bytearray(_strip(encode(SetHeights(HEIGHTS), 7)))
    wire[20] ^= 0x01
    with pytest.raises(ProtocolError):
        decode_frame(bytes(wire))


@given(st.binary(max_size=600))
def test_cobs_round_trip(data):
    enc = cobs_encode(data)
    assert 0 not in enc
    assert cobs_decode(enc) == data


def test_stream_decoder_resynchronises_after_garbage_and_loss():
    a, b, c = encode(SetHeights(HEIGHTS), 1), encode(Heartbeat(), 2), encode(Hello(), 3)
    stream = b"\x13\x37garbage" + a[:40] + b + a + c  # truncated frame, then good ones
    dec = FrameDecoder()
    items = []
    for k in range(0, len(stream), 7):  # arbitrary chunking
        items += dec.feed(stream[k : k + 7])
    good = [i for i in items if not isinstance(i, ProtocolError)]
    bad = [i for i in items if isinstance(i, ProtocolError)]
    # the truncated frame swallows the heartbeat up to its delimiter: one bad frame, b is lost
    assert good == [(1, SetHeights(HEIGHTS)), (3, Hello())]
    assert len(bad) == 1


def test_stream_decoder_drops_overlong_runs():
    dec = FrameDecoder()
    items = dec.feed(b"\x01" * 5000)
    assert len(items) == 1 and isinstance(items[0], ProtocolError)
    assert dec.feed(encode(Heartbeat(), 9)) == []  # its bytes end the over-long run
    assert dec.feed(encode(Heartbeat(), 10)) == [(10, Heartbeat())]


# -- fuzzing -------------------------------------------------------------------------------------
@settings(max_examples=400, deadline=None)
@given(st.binary(max_size=400))
def test_decoder_on_random_bytes_raises_only_protocol_error(data):
    try:
        decode_frame(data)
    except ProtocolError:
        pass
    for item in FrameDecoder().feed(data):
        assert isinstance(item, (ProtocolError, tuple))


@st.composite
def mutated_frame(draw):
    msg = draw(st.sampled_from(MESSAGES))
    seq = draw(st.integers(0, 0xFFFF))
    wire = bytearray(_strip(encode(msg, seq)))
    kind = draw(st.sampled_from(["flip", "drop", "insert", "truncate", "swap"]))
    if kind == "flip":
        i = draw(st.integers(0, len(wire) - 1))
        wire[i] ^= draw(st.integers(1, 255))
    elif kind == "drop":
        i = draw(st.integers(0, len(wire) - 1))
        n = draw(st.integers(1, 8))
        del wire[i : i + n]
    elif kind == "insert":
        i = draw(st.integers(0, len(wire)))
        wire[i:i] = draw(st.binary(min_size=1, max_size=8))
    elif kind == "truncate":
        wire = wire[: draw(st.integers(0, len(wire) - 1))]
    else:
        i, j = draw(st.integers(0, len(wire) - 1)), draw(st.integers(0, len(wire) - 1))
        wire[i], wire[j] = wire[j], wire[i]
    return msg, seq, bytes(wire), bytes(_strip(encode(msg, seq)))


@settings(max_examples=600, deadline=None)
@given(mutated_frame())
def test_decoder_never_accepts_a_corrupted_frame(case):
    msg, seq, wire, original = case
    if wire == original:  # e.g. a swap of two equal bytes: not a corruption
        assert decode_frame(wire) == decode_frame(original)
        return
    with pytest.raises(ProtocolError):
        decode_frame(wire)


def test_wire_vectors_of_the_spec():
    """The examples in docs/hardware-protocol.md: a change here is a protocol change (new version)."""
    assert encode(Hello(), 1).hex(" ") == "04 01 01 01 05 0f e3 21 81 00"
    assert encode(Heartbeat(), 2).hex(" ") == "04 01 03 02 05 a2 64 88 a9 00"
    assert (
        encode(SetHeights(np.array([[0.0, 1.5], [20.0, 0.01]])), 3).hex(" ")
        == "04 01 02 03 03 02 02 01 02 96 04 d0 07 01 05 b2 6c 4a 80 00"
    )
