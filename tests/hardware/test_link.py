"""Host safety limits, the serial link against the emulator's pty, and the device's own checks."""

import time

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from shapeball_env.hardware.adapter import (
    FAULT_SLEW_LIMIT,
    FAULT_WATCHDOG,
    STATUS_READY,
    STATUS_WATCHDOG_FLAT,
    DeviceInfo,
    Status,
)
from shapeball_env.hardware.protocol import Heartbeat, SetHeights, quantize_mm
from shapeball_env.hardware.safety import SafetyLimiter
from shapeball_env.hardware.serial_link import LinkDisconnected, LinkTimeout, SerialLink


# -- safety ----------------------------------------------------------------------------------------
def test_clamp_and_slew_limit():
    s = SafetyLimiter((2, 2), 20.0, 5.0)
    out, n_clamped, n_slew = s.limit(np.array([[30.0, -4.0], [3.0, 12.0]]))
    assert np.allclose(out, [[5.0, 0.0], [3.0, 5.0]]) and n_clamped == 2 and n_slew == 2
    s.accept(out)
    out, _, _ = s.limit(np.full((2, 2), 20.0))
    assert np.allclose(out, [[10.0, 5.0], [8.0, 10.0]])
    with pytest.raises(ValueError, match="NaN"):
        s.limit(np.array([[np.nan, 0], [0, 0]]))
    with pytest.raises(ValueError, match="shape"):
        s.limit(np.zeros((3, 3)))


@settings(max_examples=60, deadline=None)
@given(
    st.lists(st.lists(st.floats(-50, 80, allow_nan=False), min_size=4, max_size=4), min_size=1, max_size=30),
    st.floats(0.3, 7.0),
)
def test_limiter_output_always_within_limits(commands, slew):
    s = SafetyLimiter((2, 2), 20.0, slew)
    prev = np.zeros((2, 2))
    for c in commands:
        out, _, _ = s.limit(np.reshape(c, (2, 2)))
        assert out.min() >= 0 and out.max() <= 20.0
        assert np.abs(out - prev).max() <= s.max_slew_mm + 1e-9
        assert np.array_equal(out, quantize_mm(out))  # on the protocol's 0.01 mm grid
        s.accept(out)
        prev = out
    steps = 0
    for cmd in s.flat_ramp():
        assert np.abs(cmd - s.high_mm).max() <= s.max_slew_mm + 1e-9
        s.accept(cmd)
        steps += 1
    assert not np.any(s.high_mm) and steps == int(np.ceil(prev.max() / s.max_slew_mm - 1e-9))


@settings(max_examples=80, deadline=None)
@given(
    st.lists(
        st.tuples(
            st.lists(st.floats(-50, 80, allow_nan=False), min_size=4, max_size=4),
            st.sampled_from(["acknowledged", "lost reply", "lost request"]),
        ),
        min_size=1,
        max_size=30,
    )
)
def test_slew_limit_holds_from_every_command_the_device_may_hold(sends):
    """Whatever the device applied of the unacknowledged commands, no command it receives, ramp to
    flat included, changes an actuator by more than the slew limit."""
    s = SafetyLimiter((2, 2), 20.0, 6.0)
    device = np.zeros((2, 2))
    outcomes = iter([o for _, o in sends] * 3)

    def send(cmd):
        nonlocal device
        assert np.abs(cmd - device).max() <= s.max_slew_mm + 1e-9 and 0 <= cmd.min() and cmd.max() <= 20.0
        s.may_hold(cmd)
        outcome = next(outcomes, "acknowledged")
        if outcome != "lost request":
            device = cmd
        if outcome == "acknowledged":
            s.accept(cmd)
        return outcome == "acknowledged"

    for target, _ in sends:
        send(s.limit(np.reshape(target, (2, 2)))[0])
    for _ in range(3):  # a failed ramp stops at its first error; close() ramps again
        for cmd in s.flat_ramp():
            if not send(cmd):
                break
    outcomes = iter(())  # then the link recovers: every command is acknowledged
    for cmd in s.flat_ramp():
        send(cmd)
    assert not np.any(device) and not np.any(s.high_mm)


# -- serial link against the emulator --------------------------------------------------------------
def test_hello_request_and_exclusive_port(make_emulator, wait_until):
    emu = make_emulator()
    link = SerialLink(emu.port, reply_timeout_s=0.2)
    try:
        info = link.hello()
        assert (
            isinstance(info, DeviceInfo)
            and (info.rows, info.cols) == (10, 10)
            and info.max_slew_mm == pytest.approx(8.0)
        )
        reply = link.request(SetHeights(np.full((10, 10), 4.0)))
        assert isinstance(reply, Status) and reply.status & STATUS_READY and reply.measured_mm.shape == (10, 10)
        assert wait_until(lambda: emu.status()["max_height_mm_now"] > 3.5, 2.0)  # the actuators followed
        with pytest.raises(LinkDisconnected, match="cannot open"):
            SerialLink(emu.port)  # exclusive access
    finally:
        link.close()


def test_device_counts_and_clamps_violations(make_emulator):
    """The emulator's own check (used by every e2e test) catches commands that skip host safety."""
    emu = make_emulator()
    link = SerialLink(emu.port)
    try:
        link.hello()
        reply = link.request(SetHeights(np.full((10, 10), 15.0)))  # a 15 mm jump > 8 mm slew limit
        assert reply.violations == 1 and reply.faults & FAULT_SLEW_LIMIT
        assert emu.status()["command_mm"][0][0] == pytest.approx(8.0)  # clamped to the slew limit
        link.request(SetHeights(np.full((10, 10), 12.0)))
        assert emu.status()["violations"] == 1
    finally:
        link.close()


def test_stalled_reply_times_out_in_bounded_time(make_emulator):
    emu = make_emulator()
    link = SerialLink(emu.port, reply_timeout_s=0.1, retries=2)
    try:
        link.hello()
        emu.inject("stall_reply", duration_s=5.0)
        t = time.monotonic()
        with pytest.raises(LinkTimeout, match="did not answer Heartbeat after 3 tries"):
            link.request(Heartbeat())
        assert time.monotonic() - t < 0.6
    finally:
        link.close()


def test_transient_byte_loss_and_corruption_are_retried(make_emulator):
    emu = make_emulator()
    link = SerialLink(emu.port, reply_timeout_s=0.1, retries=2)
    try:
        link.hello()
        for kind in ("drop_bytes", "corrupt_bytes"):
            emu.inject(kind, count=5)
            reply = link.request(Heartbeat())
            assert isinstance(reply, Status)
        assert link.stats.retries >= 2 and link.stats.bad_frames >= 1
    finally:
        link.close()


def test_watchdog_flattens_a_quiet_host_and_refuses_until_hello(make_emulator, wait_until):
    emu = make_emulator(watchdog_s=0.2)
    link = SerialLink(emu.port)
    try:
        link.hello()
        link.request(SetHeights(np.full((10, 10), 6.0)))
        assert wait_until(lambda: emu.status()["watchdog_trips"] == 1, 2.0)
        assert wait_until(lambda: emu.status()["max_height_mm_now"] < 0.1, 2.0)
        reply = link.request(SetHeights(np.full((10, 10), 6.0)))
        assert not reply.status & STATUS_READY and reply.status & STATUS_WATCHDOG_FLAT and reply.faults & FAULT_WATCHDOG
        assert max(map(max, emu.status()["command_mm"])) == 0.0
        link.hello()
        assert link.request(SetHeights(np.full((10, 10), 6.0))).status & STATUS_READY
    finally:
        link.close()


def test_disconnect_raises_after_reconnection_attempts(make_emulator):
    emu = make_emulator()
    link = SerialLink(emu.port, reconnect_attempts=2, reconnect_delay_s=0.1)
    try:
        link.hello()
        emu.inject("disconnect")
        t = time.monotonic()
        with pytest.raises(LinkDisconnected, match="2 reconnection attempts failed"):
            link.request(Heartbeat())
        assert time.monotonic() - t < 1.5
    finally:
        link.close()


def test_replugged_device_is_reconnected_and_restarts_flat(make_emulator, tmp_path, wait_until):
    """Cable pulled and plugged back (a new pty behind the same by-id style symlink)."""
    from shapeball_env.hardware.serial_link import LinkReconnected

    emu = make_emulator(port_link=str(tmp_path / "shapeball-tty"))
    link = SerialLink(emu.port, reconnect_attempts=3, reconnect_delay_s=0.1)
    try:
        link.hello()
        link.request(SetHeights(np.full((10, 10), 5.0)))
        emu.inject("replug")
        t = time.monotonic()
        with pytest.raises(LinkReconnected, match="re-opened"):
            link.request(SetHeights(np.full((10, 10), 5.0)))
        assert time.monotonic() - t < 1.5 and link.stats.reconnects == 1
        assert max(map(max, emu.status()["command_mm"])) == 0  # HELLO after reconnection: flat
        assert link.request(SetHeights(np.full((10, 10), 5.0))).status & STATUS_READY
        assert emu.status()["violations"] == 0
    finally:
        link.close()
