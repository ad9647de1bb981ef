"""Injected faults: each one makes the hardware env raise or truncate with a clear message, in
bounded time; the emulator's surface ends flat and never received an out-of-limit command."""

import signal
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest

from shapeball_env.hardware.camera import CameraStalled
from shapeball_env.hardware.envs import make_hardware_env
from shapeball_env.hardware.serial_link import LinkDisconnected, LinkTimeout

START, GOAL = [4.0, 6.0], [6.0, 4.0]
SHAPED = np.full((10, 10), 6.0)


@pytest.fixture
def running(make_emulator, emulator_host_config):
    """(emulator, env) after reset and 8 steps with a shaped surface (reset mode 'none')."""
    made = []

    def make(**emulator_kwargs):
        emu = make_emulator(start_px=[START], **emulator_kwargs)
        env = make_hardware_env(
            emulator_host_config(emu, reset={"mode": "none"}),
            "position",
            {"task_params": {"start": [START], "goal": [GOAL]}},
        )
        made.append(env)
        env.reset(seed=0)
        for _ in range(8):
            env.step(SHAPED)
        assert max(map(max, emu.status()["command_mm"])) == pytest.approx(6.0)
        return emu, env

    yield make
    for env in made:
        env.close()


def _step_until_error(env, seconds=5.0):
    t = time.monotonic()
    with pytest.raises(Exception) as err:
        while time.monotonic() - t < seconds:
            env.step(SHAPED)
    return err, time.monotonic() - t


def _flat(emu, wait_until, within_s=1.0):
    return wait_until(
        lambda: emu.status()["max_height_mm_now"] < 0.1 and max(map(max, emu.status()["command_mm"])) == 0, within_s
    )


def test_persistent_corruption_raises_link_timeout(running, wait_until):
    emu, env = running()
    emu.inject("corrupt_bytes", count=10**9)
    err, dt = _step_until_error(env)
    assert (
        err.type is LinkTimeout
        and "did not answer SetHeights after 3 tries" in str(err.value)
        and "bad frames" in str(err.value)
    )
    assert dt < 1.5
    assert _flat(emu, wait_until) and emu.status()["violations"] == 0


def test_transient_byte_loss_is_recovered(running):
    emu, env = running()
    emu.inject("drop_bytes", count=40)
    for _ in range(5):
        _, _, terminated, truncated, info = env.step(SHAPED)
        assert not (terminated or truncated)
    assert info["hardware"]["link_retries"] >= 1 and emu.status()["violations"] == 0


def test_stalled_reply_raises_in_bounded_time(running, wait_until):
    emu, env = running()
    emu.inject("stall_reply", duration_s=3.0)
    err, dt = _step_until_error(env)
    assert err.type is LinkTimeout and "did not answer" in str(err.value) and dt < 1.5
    # the device still receives: the host's flat command (or, failing that, its watchdog) flattens it
    assert _flat(emu, wait_until) and emu.status()["violations"] == 0


def test_disconnect_raises(running, wait_until):
    emu, env = running()
    emu.inject("disconnect")
    err, dt = _step_until_error(env)
    assert err.type is LinkDisconnected and "reconnection attempts failed" in str(err.value) and dt < 2.0
    assert _flat(emu, wait_until)


def test_camera_stall_raises_and_host_flattens(running, wait_until):
    emu, env = running()
    emu.inject("camera_stall", duration_s=3.0)
    err, dt = _step_until_error(env)
    assert err.type is CameraStalled and "newest frame is" in str(err.value) and dt < 1.0
    # flattened by the host's own ramp before the error propagated, not by the watchdog
    assert max(map(max, emu.status()["command_mm"])) == 0 and emu.status()["watchdog_trips"] == 0
    assert _flat(emu, wait_until) and emu.status()["violations"] == 0


def test_hidden_ball_truncates_with_reason(running, wait_until):
    emu, env = running()
    emu.inject("hide_ball", index=0, duration_s=3.0)
    t = time.monotonic()
    for _ in range(60):
        _, _, terminated, truncated, info = env.step(SHAPED)
        if truncated:
            break
    assert truncated and not terminated and time.monotonic() - t < 1.5
    assert "ball 0 (orange) not seen by the camera" in info["truncated_reason"] and not info["ball_visible"][0]
    env.close()
    assert _flat(emu, wait_until) and emu.status()["watchdog_trips"] == 0


def test_ctrl_c_flattens_before_propagating(running, wait_until):
    emu, env = running()
    old = signal.signal(signal.SIGALRM, lambda *a: (_ for _ in ()).throw(KeyboardInterrupt()))
    try:
        signal.setitimer(signal.ITIMER_REAL, 0.1)
        with pytest.raises(KeyboardInterrupt):
            for _ in range(100):
                env.step(SHAPED)
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)
    assert max(map(max, emu.status()["command_mm"])) == 0 and emu.status()["watchdog_trips"] == 0
    assert _flat(emu, wait_until) and emu.status()["violations"] == 0


@pytest.mark.realtime
def test_interpreter_exit_flattens(make_emulator, emulator_host_config, wait_until):
    """A host process that exits without close(): the atexit handler ramps the surface flat."""
    emu = make_emulator(start_px=[START])
    cfg = emulator_host_config(emu, reset={"mode": "none"})
    script = textwrap.dedent(f"""
        import numpy as np
        from shapeball_env.display import BallSpec
        from shapeball_env.hardware.hardware_display import HardwareDisplay
        d = HardwareDisplay({cfg!r}, [BallSpec("orange")])
        d.reset(np.array([{START!r}]))
        for _ in range(5):
            d.command(np.full((10, 10), 6.0)); d.advance()
        print("shaped", flush=True)
    """)
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0 and "shaped" in out.stdout, out.stderr[-2000:]
    assert emu.status()["max_step_received_mm"] == pytest.approx(6.0)
    assert max(map(max, emu.status()["command_mm"])) == 0 and emu.status()["watchdog_trips"] == 0
    assert _flat(emu, wait_until) and emu.status()["violations"] == 0


def test_replug_raises_then_reset_recovers(make_emulator, emulator_host_config, tmp_path, wait_until):
    from shapeball_env.hardware.serial_link import LinkReconnected

    emu = make_emulator(start_px=[START], port_link=str(tmp_path / "tty"))
    env = make_hardware_env(
        emulator_host_config(emu, reset={"mode": "none"}),
        "position",
        {"task_params": {"start": [START], "goal": [GOAL]}},
    )
    try:
        env.reset(seed=0)
        for _ in range(5):
            env.step(SHAPED)
        emu.inject("replug")
        err, dt = _step_until_error(env)
        assert err.type is LinkReconnected and "restarted flat" in str(err.value) and dt < 2.0
        with pytest.raises(RuntimeError, match="call reset"):
            env.step(SHAPED)
        env.reset(seed=0)
        for _ in range(3):
            env.step(SHAPED)
        assert max(map(max, emu.status()["command_mm"])) == pytest.approx(6.0)
    finally:
        env.close()
    assert _flat(emu, wait_until) and emu.status()["violations"] == 0


def test_heartbeat_keeps_an_idle_host_alive(running):
    emu, env = running()
    time.sleep(0.8)  # > 3 watchdog periods without a step
    env.step(SHAPED)
    assert emu.status()["watchdog_trips"] == 0
    assert max(map(max, emu.status()["command_mm"])) == pytest.approx(6.0)


def test_wait_reset_returns_once_a_person_placed_the_ball(make_emulator, emulator_host_config):
    import threading

    from shapeball_env.hardware.hardware_display import ResetError

    emu = make_emulator(start_px=[[8.0, 8.0]])
    env = make_hardware_env(
        emulator_host_config(emu, reset={"mode": "wait", "timeout_s": 1.0}),
        "position",
        {"task_params": {"start": [START], "goal": [GOAL]}},
    )
    try:
        t = time.monotonic()
        with pytest.raises(ResetError, match="not placed at their starts within 1.0 s"):
            env.reset(seed=0)
        assert time.monotonic() - t < 2.0
        timer = threading.Timer(0.4, emu.place, args=([START],))
        timer.start()
        try:
            obs, _ = env.reset(seed=0)
        finally:
            timer.join()
        assert np.linalg.norm(obs["achieved_goal"] - START) < 0.5
    finally:
        env.close()


def test_overrun_periods_are_reported_as_deadline_misses(running):
    emu, env = running()
    _, _, _, _, info = env.step(SHAPED)
    before = info["hardware"]["deadline_misses"]
    for _ in range(3):
        time.sleep(0.06)  # a policy slower than the 38 ms control period
        _, _, _, _, info = env.step(SHAPED)
    assert info["hardware"]["deadline_misses"] == before + 3
    assert info["hardware"]["worst_lateness_s"] > 0.015


def test_device_with_other_geometry_is_refused(make_emulator, emulator_host_config):
    from shapeball_env.display import BallSpec
    from shapeball_env.hardware.hardware_display import HardwareDisplay

    emu = make_emulator(rows=8, cols=8)
    cfg = emulator_host_config(emu, display={"rows": 10, "cols": 10})
    with pytest.raises(ValueError, match="has 8x8 actuators, config says 10x10"):
        HardwareDisplay(cfg, [BallSpec("orange")])


def test_hidden_ball_truncates_the_multi_ball_env(make_emulator, emulator_host_config, wait_until):
    emu = make_emulator(n_balls=2, start_px=[[3.0, 6.0], [7.0, 6.0]])
    env = make_hardware_env(
        emulator_host_config(emu, reset={"mode": "none"}),
        "position",
        {"task_params": {"start": [[3.0, 6.0], [7.0, 6.0]], "goal": [[3.0, 3.0], [7.0, 3.0]]}},
        n_balls=2,
    )
    try:
        env.reset(seed=0)
        emu.inject("hide_ball", index=1, duration_s=3.0)
        for _ in range(60):
            _, _, terminated, truncated, info = env.step(np.zeros((10, 10)))
            if truncated:
                break
        assert truncated and not terminated and "ball 1 (blue) not seen" in info["truncated_reason"]
        assert info["hardware"]["unseen_s"][1] > 0.5 and info["ball_visible"].tolist() == [True, False]
    finally:
        env.close()
    assert _flat(emu, wait_until)
