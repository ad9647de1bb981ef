"""Ball trackers behind the ball-source interface: the config's tracking section picks one (checked
before it is called), a motion-capture tracker over UDP JSON datagrams, and a hardware env whose
ball states come from it instead of a camera, end to end against the device emulator."""

import json
import socket
import sys
import textwrap
import threading
import time

import numpy as np
import pytest

from baselines.apf.policy import APFPolicy
from shapeball_env.display import BallSpec
from shapeball_env.hardware.ball_source import BallSource, TrackingStalled
from shapeball_env.hardware.ball_sources import make_ball_source
from shapeball_env.hardware.envs import make_hardware_env
from shapeball_env.hardware.hardware_config import ConfigError, load_hardware_config
from shapeball_env.hardware.udp_tracker import UdpJsonTracker, parse_datagram

BALLS = (BallSpec("orange"), BallSpec("blue"))
FLAT = np.zeros((10, 10))


def _tracker(**options) -> UdpJsonTracker:
    hw = load_hardware_config({"tracking": {"kind": "udp-json", **options}, "ball_missing_timeout_s": 0.2})
    source = make_ball_source(hw, BALLS, 20.0, lambda: FLAT)
    assert isinstance(source, UdpJsonTracker)
    return source


def _send(address, message) -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.sendto(message if isinstance(message, bytes) else json.dumps(message).encode(), address)


def test_the_default_tracker_is_the_opencv_one_and_the_section_is_saved():
    hw = load_hardware_config({})
    assert hw.tracking == {"kind": "opencv"} and hw.to_dict()["tracking"] == {"kind": "opencv"}


@pytest.mark.parametrize(
    "tracking, why",
    [
        ({"kind": "aruco"}, "tracking.kind must be 'opencv' or 'udp-json' or a dotted import path"),
        ({"kind": "opencv", "port": 9870}, "configured by the 'camera', 'calibration' and 'colours' sections"),
        ({"port": 9870}, "tracking must be an object with a 'kind'"),
        ("opencv", "tracking must be dict"),
    ],
)
def test_a_bad_tracking_section_is_a_config_error_naming_it(tracking, why):
    with pytest.raises(ConfigError, match=why):
        load_hardware_config({"tracking": tracking})


def test_a_named_tracker_is_checked_before_anything_of_it_is_called(tmp_path, monkeypatch):
    (tmp_path / "lab_bad_tracker.py").write_text("CALLED = []\nclass NoRead:\n    def close(self): CALLED.append(1)\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    for kind, why in [
        ("os:system", "is builtin_function_or_method .*not a ball source class: a 'module:Class' tracking kind runs"),
        ("lab_bad_tracker:NoRead", "NoRead lacks the ball source method.s. read, frame_index, restart, unseen_s"),
        ("no_such_lab.mocap:Tracker", "cannot import no_such_lab.mocap .*PYTHONPATH"),
        ("lab_bad_tracker:Missing", "lab_bad_tracker has no Missing"),
    ]:
        hw = load_hardware_config({"tracking": {"kind": kind}})  # loading the config imports nothing
        with pytest.raises(ValueError, match=why):
            make_ball_source(hw, BALLS, 20.0, lambda: FLAT)
    assert sys.modules["lab_bad_tracker"].CALLED == []
    with pytest.raises(ValueError, match="tracking.kind 'udp-json': bad options .*'speed'.*UdpJsonTracker takes"):
        _tracker(speed=3)


LAB_TRACKER = textwrap.dedent('''
    import time
    import numpy as np
    from shapeball_env.display import BallState

    class Fixed:
        """Every ball at ``at`` (pixel), always seen: the smallest ball source."""

        def __init__(self, hw, balls, ball_radius_mm, skin_mm, at=(5.0, 5.0)):
            self.args = (hw, balls, ball_radius_mm, skin_mm())
            self.n, self.at, self.t = len(balls), at, time.monotonic()
            self.truncated_reason, self.measured_fps = None, 100.0

        def read(self, t0, previous, after_index=None):
            pos = np.tile(np.asarray(self.at, float), (self.n, 1))
            return BallState(pos, np.zeros((self.n, 2)), time.monotonic() - t0, np.ones(self.n, bool))

        def frame_index(self):
            return 1

        def restart(self):
            pass

        def unseen_s(self):
            return np.zeros(self.n)

        def latest_frame(self):
            return None, self.t, 1

        def close(self):
            pass
''')


def test_a_labs_tracker_by_dotted_path_gets_the_config_the_balls_and_its_options(tmp_path, monkeypatch):
    (tmp_path / "lab_tracker.py").write_text(LAB_TRACKER)
    monkeypatch.syspath_prepend(str(tmp_path))
    hw = load_hardware_config({"tracking": {"kind": "lab_tracker:Fixed", "at": [2.0, 3.0]}})
    source: BallSource = make_ball_source(hw, BALLS, 20.0, lambda: FLAT + 1.0)
    assert source.args[0] is hw and source.args[1] == BALLS and source.args[2] == 20.0  # type: ignore[attr-defined]
    assert np.array_equal(source.args[3], FLAT + 1.0)  # type: ignore[attr-defined]
    assert np.array_equal(source.read(time.monotonic(), None).positions, [[2.0, 3.0], [2.0, 3.0]])


def test_datagrams_give_positions_velocities_and_visibility():
    tracker = _tracker(max_age_s=5.0, read_timeout_s=2.0)
    try:
        t0 = time.monotonic()
        _send(tracker.address, {"positions": [[1.0, 2.0], [5.0, 5.0]]})
        first = tracker.read(t0, None, after_index=0)
        assert np.array_equal(first.positions, [[1.0, 2.0], [5.0, 5.0]]) and first.visible.all()
        assert not first.velocities.any()  # nothing to difference yet
        _send(tracker.address, {"positions": [[1.5, 2.0], None]})
        second = tracker.read(t0, first, after_index=1)
        dt = second.timestamp - first.timestamp  # s, both arrival times on the host's clock
        assert dt > 0 and np.allclose(second.velocities[0], [0.5 / dt, 0.0])  # pixel/s, finite difference
        assert second.visible.tolist() == [True, False]
        assert np.array_equal(second.positions[1], [5.0, 5.0]) and not second.velocities[1].any()  # kept
        _send(tracker.address, {"positions": [[2.0, 2.0], [6.0, 5.0]], "velocities": [[3.0, 4.0], None]})
        third = tracker.read(t0, second, after_index=2)
        assert np.array_equal(third.velocities, [[3.0, 4.0], [0.0, 0.0]])  # the sender's, where given
        assert tracker.frame_index() == 3 and tracker.latest_frame()[0] is None
        for bad in (b"\xff", b"[1, 2]", {"positions": [[1.0, 2.0]]}, {"positions": [[1, "x"], None]}):
            _send(tracker.address, bad)
        _send(tracker.address, {"positions": [[1.0, float("nan")], None]})  # Python's NaN: not strict JSON
        deadline = time.monotonic() + 2.0
        while tracker.bad_datagrams < 5 and time.monotonic() < deadline:
            time.sleep(0.01)
        assert tracker.bad_datagrams == 5 and tracker.frame_index() == 3  # ignored, counted
        assert tracker.last_error == "positions[0] must be [x, y] (finite numbers) or null, got [1.0, nan]"
    finally:
        tracker.close()


@pytest.mark.realtime
def test_silence_stalls_and_an_unseen_ball_truncates():
    tracker = _tracker(read_timeout_s=0.1, max_age_s=0.3)
    try:
        with pytest.raises(TrackingStalled, match="no datagram within 0.10 s; is the sender putting"):
            tracker.read(time.monotonic(), None)
        tracker.restart()
        for _ in range(30):  # ball 1 is never in the datagrams: lost after 0.2 s
            _send(tracker.address, {"positions": [[1.0, 1.0], None]})
            state = tracker.read(time.monotonic(), None)
            time.sleep(0.01)
        assert state.visible.tolist() == [True, False] and np.isnan(state.positions[1]).all()
        assert tracker.truncated_reason == "ball 1 (blue) not seen by the tracker for more than 0.20 s"
        assert tracker.unseen_s()[1] > 0.2 and tracker.unseen_s()[0] < 0.2
        time.sleep(0.35)
        with pytest.raises(TrackingStalled, match=r"newest datagram is \d+\.\d+ s old \(limit 0.30 s\)"):
            tracker.read(time.monotonic(), None)
    finally:
        tracker.close()


def test_parse_datagram_refuses_what_it_cannot_use():
    pos, vel, visible = parse_datagram(b'{"positions": [[1, 2], null]}', 2)
    assert vel is None and visible.tolist() == [True, False] and np.isnan(pos[1]).all()
    with pytest.raises(ValueError, match="velocities must be a list of 2 entries"):
        parse_datagram(b'{"positions": [[1, 2], null], "velocities": [[0, 0]]}', 2)
    with pytest.raises(ValueError, match=r"positions\[0\] must be \[x, y\]"):
        parse_datagram(b'{"positions": [[true, 2], null]}', 2)


class _Mocap:
    """A stand-in motion-capture system: the emulator's true ball positions and velocities, sent to
    the tracker every 10 ms."""

    def __init__(self, emu, address):
        self.emu, self.address, self.sent = emu, address, 0
        self._stop = threading.Event()
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._thread = threading.Thread(target=self._run, name="test mocap", daemon=True)
        self._thread.start()

    def _run(self):
        while not self._stop.wait(0.01):
            s = self.emu.status()
            message = {"positions": s["ball_positions"], "velocities": s["ball_velocities"]}
            self._sock.sendto(json.dumps(message).encode(), self.address)
            self.sent += 1

    def close(self):
        self._stop.set()
        self._thread.join(2.0)
        self._sock.close()


def test_a_hardware_env_runs_the_apf_on_ball_states_from_a_motion_capture_feed(make_emulator, emulator_host_config):
    """No camera: its source names nothing, so an OpenCV tracker could not even start; the ball states
    come from the datagrams, the APF moves the emulator's ball towards the goal, and close leaves
    the surface flat."""
    emu = make_emulator(start_px=[[4.5, 5.5]], lockstep=True)
    start, goal = [4.5, 5.5], [6.5, 3.5]
    hw = emulator_host_config(
        emu,
        camera={"source": "/nonexistent/camera"},
        tracking={"kind": "udp-json", "port": 0},
        reset={"mode": "none"},
    )
    env = make_hardware_env(hardware=hw, task="position", config={"task_params": {"start": [start], "goal": [goal]}})
    display = env.unwrapped.display
    assert isinstance(display.tracking, UdpJsonTracker) and not hasattr(display.tracking, "camera")
    mocap = _Mocap(emu, display.tracking.address)
    try:
        obs, info = env.reset(seed=0)
        policy = APFPolicy.from_env(env)
        errors = []
        for _ in range(40):
            obs, _, terminated, truncated, info = env.step(policy.predict(obs)[0])
            true = np.array(emu.status()["ball_positions"][0])
            errors.append(np.linalg.norm(true - info["ball_positions"][0]))
            if terminated or truncated:
                break
        hw_info = info["hardware"]
        assert hw_info["steps"] >= 20 and "truncated_reason" not in info
        assert display.tracking.frame_index() > hw_info["steps"]  # a datagram (or more) per period
        assert hw_info["camera_fps"] > 30  # Hz, the feed's rate (100 Hz sent)
        assert max(errors) < 0.3, np.round(errors, 3)  # pixel: what the env saw is where the ball is
        moved = np.linalg.norm(np.array(emu.status()["ball_positions"][0]) - goal)
        assert moved < np.linalg.norm(np.subtract(start, goal)) - 0.5, moved  # towards the goal
    finally:
        env.close()
        mocap.close()
    s = emu.status()
    assert max(map(max, s["command_mm"])) == 0.0  # flat after close
