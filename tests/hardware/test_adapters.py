"""Device adapters: the ASCII line protocol against a fake device on a pty, a lab's own adapter by
dotted import path, and the host's safety layer above every adapter (limits, slew, heartbeat, flat)."""

import sys
import textwrap
import time

import numpy as np
import pytest

from shapeball_env.config import DisplayConfig
from shapeball_env.hardware.actuator_session import ActuatorSession, DeviceFault
from shapeball_env.hardware.ascii_link import AsciiActuatorLink, format_line, parse_line
from shapeball_env.hardware.hardware_config import ConfigError, SafetyConfig, load_hardware_config
from shapeball_env.hardware.link_adapters import make_link
from shapeball_env.hardware.link_errors import LinkTimeout

DISPLAY = DisplayConfig()  # a hardware display: no simulator fields
SAFETY = SafetyConfig(max_slew_mm=6.0)


def _session(dev, **options):
    link = make_link({"kind": "ascii", "port": dev.port, "watchdog_s": dev.watchdog_s, **options}, None, DISPLAY)
    return ActuatorSession(link, DISPLAY, SAFETY)


def test_line_format_and_checksum():
    assert format_line("HELLO") == b"HELLO*42\n" and format_line("P", 7) == b"P 7*47\n"
    assert parse_line(b"OK 7*13") == ["OK", "7"]
    assert parse_line(b"OK 7*14") is None and parse_line(b"OK 7") is None and parse_line(b"OK 7*1") is None


def test_ascii_session_limits_every_command_and_flattens_on_close(make_ascii_device):
    dev = make_ascii_device(watchdog_s=0.3)
    act = _session(dev)
    assert isinstance(act.link, AsciiActuatorLink) and (act.device.rows, act.device.cols) == (10, 10)
    try:
        for _ in range(4):
            act.send(np.full((10, 10), 15.0))  # a 15 mm jump: the host sends it in 6 mm steps
        assert np.allclose(dev.command_mm, 15.0) and np.allclose(dev.commands[0], 6.0)
        act.send(np.full((10, 10), 50.0))  # above the display's 20 mm: clamped by the host
        assert dev.command_mm.max() == pytest.approx(20.0)
        before = dev.heartbeats
        time.sleep(0.8)  # idle for more than two watchdog periods: the heartbeat keeps it alive
        assert dev.heartbeats > before and dev.watchdog_trips == 0 and dev.command_mm.max() == pytest.approx(20.0)
    finally:
        assert act.close() is None
    assert not dev.command_mm.any() and dev.max_step_mm <= 6.0 + 1e-9 and len(dev.commands) >= 8


def test_ascii_watchdog_trip_is_a_device_fault_and_rearm_recovers(make_ascii_device):
    dev = make_ascii_device(watchdog_s=0.2)
    act = _session(dev)
    try:
        act.send(np.full((10, 10), 5.0))
        act.heartbeat.disable()  # the host goes quiet
        time.sleep(0.4)
        assert dev.watchdog_trips == 1 and not dev.command_mm.any()
        with pytest.raises(DeviceFault, match="watchdog flattened the surface"):
            act.send(np.full((10, 10), 5.0))
        act.rearm()
        act.heartbeat.enable()
        act.send(np.full((10, 10), 5.0))
        assert np.allclose(dev.command_mm, 5.0) and dev.hellos == 2
    finally:
        act.close()


def test_ascii_link_retries_bad_and_stale_replies_and_times_out(make_ascii_device):
    dev = make_ascii_device()
    link = AsciiActuatorLink(DISPLAY, dev.port, reply_timeout_s=0.1, retries=2)
    try:
        link.open()
        dev.garble = 1
        assert link.heartbeat().status & 0x01 and link.stats.bad_frames >= 1 and link.stats.retries == 1
        dev.stale = True
        link.send_heights(np.full((10, 10), 2.0))
        assert link.stats.stale_replies == 1 and np.allclose(dev.command_mm, 2.0)
        dev.silent = True
        t = time.monotonic()
        with pytest.raises(LinkTimeout, match="did not answer after 3 tries"):
            link.heartbeat()
        assert time.monotonic() - t < 0.5
    finally:
        link.close()


def test_ascii_device_of_another_geometry_is_refused(make_ascii_device):
    dev = make_ascii_device(rows=8, cols=8)
    with pytest.raises(ValueError, match="has 8x8 actuators, config says 10x10"):
        _session(dev)


def test_hardware_config_selects_the_ascii_adapter(make_ascii_device, make_emulator, emulator_host_config):
    """The whole display on the ASCII adapter (the emulator provides only the camera here)."""
    from shapeball_env.display import BallSpec
    from shapeball_env.hardware.hardware_display import HardwareDisplay

    dev = make_ascii_device()
    emu = make_emulator(start_px=[[4.0, 6.0]])
    cfg = emulator_host_config(emu, reset={"mode": "none"}, link={"kind": "ascii", "port": dev.port, "watchdog_s": 0.5})
    d = HardwareDisplay(cfg, [BallSpec("orange")])
    try:
        assert isinstance(d.actuators.link, AsciiActuatorLink)
        d.reset(np.array([[4.0, 6.0]]))
        for _ in range(3):
            d.command(np.full((10, 10), 9.0))
            state = d.advance()
        assert np.allclose(dev.command_mm, 9.0) and np.linalg.norm(state.positions[0] - [4.0, 6.0]) < 0.3
        assert d.heights_mm().max() == pytest.approx(9.0)  # no measured heights: the acknowledged command
        assert d.extra_info()["hardware"]["device_violations"] == 0
    finally:
        d.close()
    assert not dev.command_mm.any() and dev.max_step_mm <= 6.0 + 1e-9
    assert emu.status()["frames_received"] == 0  # the emulator's serial side was never used


LAB_LINK = textwrap.dedent('''
    """A lab's adapter in one file: here an in-memory device that records what it receives."""
    import numpy as np
    from shapeball_env.hardware.link_errors import LinkStats
    from shapeball_env.hardware.adapter import STATUS_READY, DeviceInfo, Status

    RECEIVED = []

    class MemoryLink:
        def __init__(self, display, name="lab", max_slew_mm=4.0):
            self.display, self.port, self.max_slew_mm = display, name, max_slew_mm
            self.status, self.stats, self.is_open = None, LinkStats(), False

        def open(self):
            self.is_open = True
            RECEIVED.append(np.zeros(self.display.shape))
            d = self.display
            return DeviceInfo(d.rows, d.cols, d.max_height_mm, self.max_slew_mm, 1.0, d.control_period_s, False)

        def send_heights(self, heights_mm):
            RECEIVED.append(np.array(heights_mm))
            self.status = Status(STATUS_READY, 0, 0)
            return self.status

        def heartbeat(self):
            return self.status

        def close(self):
            self.is_open = False
''')


def test_a_labs_adapter_by_dotted_path_gets_the_same_safety_layer(tmp_path, monkeypatch):
    (tmp_path / "mylab_link.py").write_text(LAB_LINK)
    monkeypatch.syspath_prepend(str(tmp_path))
    hw = load_hardware_config({"link": {"kind": "mylab_link:MemoryLink", "name": "bench"}})
    act = ActuatorSession(make_link(hw.link, hw.serial, DISPLAY), DISPLAY, SAFETY)
    received = sys.modules["mylab_link"].RECEIVED
    try:
        act.send(np.full((10, 10), 30.0))
        assert np.allclose(received[-1], 4.0)  # the device's 4 mm slew (below the host's 6 mm), clamp later
    finally:
        act.close()
    steps = np.abs(np.diff(np.array(received), axis=0)).max(axis=(1, 2))
    assert steps.max() <= 4.0 + 1e-9 and not received[-1].any() and act.link.port == "bench"


@pytest.mark.parametrize(
    "link, why",
    [
        ({"kind": "rs485"}, "link.kind must be 'v1', 'ascii' or a dotted import path"),
        ({"kind": "v1", "port": "/dev/x"}, "protocol v1 is configured by the 'serial' section"),
        ({"port": "/dev/x"}, "with a 'kind'"),
    ],
)
def test_a_bad_link_section_is_a_config_error(link, why):
    with pytest.raises(ConfigError, match=why):
        load_hardware_config({"link": link})


def test_an_unimportable_or_misconfigured_adapter_says_how_to_fix():
    with pytest.raises(ValueError, match="cannot import no_such_lab.link .*PYTHONPATH"):
        make_link({"kind": "no_such_lab.link:Link"}, None, DISPLAY)
    with pytest.raises(ValueError, match="bad options .*'speed'.*AsciiActuatorLink takes"):
        make_link({"kind": "ascii", "port": "/dev/null", "speed": 3}, None, DISPLAY)
