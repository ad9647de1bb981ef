"""The three commands together: ``shapeball emulate`` as its own process (in lock-step, so that the
machine's load cannot make the run miss its goal), ``shapeball calibrate`` from its camera stream,
then ``shapeball run`` with the calibrated config and the APF."""

import json
import select
import signal
import subprocess
import sys
import time
import urllib.request

import numpy as np
import pytest

from shapeball_env.cli import main
from shapeball_env.hardware.homography import apply_homography


@pytest.fixture
def emulator_process(tmp_path):
    cfg = tmp_path / "emulator.json"
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "shapeball_env.cli",
            "emulate",
            "--balls",
            "2",
            "--start",
            "4,6;8,8",
            "--noise",
            "2",
            "--seconds",
            "60",
            "--lockstep",
            "--write-config",
            str(cfg),
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        ready, _, _ = select.select([proc.stdout], [], [], 30.0)
        assert ready, "emulator did not start within 30 s"
        info = json.loads(proc.stdout.readline())
        yield proc, info, cfg
    finally:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(10.0)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(5.0)


def _status(info):
    with urllib.request.urlopen(info["status_url"], timeout=5.0) as r:
        return json.loads(r.read())


@pytest.mark.realtime
def test_emulate_calibrate_run(emulator_process, tmp_path, capsys):
    proc, info, true_cfg = emulator_process
    out = tmp_path / "calibrated.json"
    assert (
        main(
            [
                "calibrate",
                "--camera",
                info["stream_url"],
                "--base",
                str(true_cfg),
                "--colours",
                "orange,blue",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    report = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert report["reference_points"] == 16 and (tmp_path / "calibrated.check.png").stat().st_size > 1000
    truth, cal = json.loads(true_cfg.read_text()), json.loads(out.read_text())
    H_true, H_cal = truth["calibration"]["homography"], cal["calibration"]["homography"]
    grid = np.stack(np.meshgrid(np.linspace(0, 10, 11), np.linspace(0, 10, 11)), -1).reshape(-1, 2)
    img = apply_homography(np.linalg.inv(H_true), grid)
    assert np.abs(apply_homography(H_cal, img) - grid).max() < 0.02  # surface pixels (1.2 mm)
    assert set(cal["colours"]) == {"orange", "blue"}
    assert np.hypot(*(np.array(report["balls"]["orange"]) - [4, 6])) < 0.1  # before parallax correction

    # one controlled ball (orange); the blue ball is a bystander the tracker ignores
    params = json.dumps({"start": [[3.5, 6.5]], "goal": [[6.5, 3.5]]})
    t = time.monotonic()
    assert (
        main(
            [
                "run",
                "--hardware",
                str(out),
                "--policy",
                "apf",
                "--task",
                "position",
                "--task-params",
                params,
                "--steps",
                "70",
                "--record",
                str(tmp_path / "rec"),
            ]
        )
        == 0
    )
    assert time.monotonic() - t < 25.0
    episode = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert episode["is_success"] and episode["distance_to_goal"][0] < 0.5 and episode["steps"] == 70
    from shapeball_env.evaluation.trajectory import Trajectory

    rec = Trajectory.load(episode["recorded"])  # what `shapeball sysid` reads: states, commands, measured heights
    assert rec.commands_mm.shape == (70, 10, 10) and rec.heights_mm.shape == (71, 10, 10)
    assert rec.positions.shape == (71, 1, 2) and np.linalg.norm(rec.positions[-1, 0] - [6.5, 3.5]) < 0.5
    assert rec.heights_mm.max() > 0.5 and rec.meta["hardware"] == str(out)
    s = _status(info)
    assert s["violations"] == 0 and s["frames_received"] > 70
    assert np.hypot(*(np.array(s["ball_positions"][0]) - [6.5, 3.5])) < 0.6


def test_run_reports_a_missing_device(tmp_path, capsys):
    cfg = tmp_path / "bad.json"
    cfg.write_text(json.dumps({"serial": {"port": str(tmp_path / "no-such-tty")}}))
    assert main(["run", "--hardware", str(cfg), "--policy", "apf"]) == 1
    assert "cannot open serial port" in capsys.readouterr().err


def test_run_refuses_a_tracker_that_is_not_one_before_opening_the_device(tmp_path, capsys):
    cfg = tmp_path / "hw.json"
    cfg.write_text(json.dumps({"serial": {"port": str(tmp_path / "no-such-tty")}, "tracking": {"kind": "os:system"}}))
    assert main(["run", "--hardware", str(cfg), "--policy", "apf"]) == 1
    _one_clear_line(capsys, "shapeball run:", "tracking.kind 'os:system'", "not a ball source class")


def test_core_package_and_cli_work_without_the_hardware_extra():
    script = (
        "import sys; sys.modules['cv2'] = None; sys.modules['serial'] = None\n"
        "import gymnasium as gym, shapeball_env\n"
        "from shapeball_env.cli import main\n"
        "env = gym.make('ShapeBall-v2'); env.reset(seed=0); env.close()\n"
        "assert gym.spec('ShapeBallHardware-v0').nondeterministic\n"
        "sys.exit(main(['emulate', '--seconds', '0']))\n"
    )
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=60)
    assert out.returncode == 2, out.stderr[-2000:]
    assert "install the hardware extra" in out.stderr


BAD_CONFIGS = {
    "missing": (None, "not found"),
    "malformed": ('{"serial": {"port": "/dev/ttyACM0",}}', "not valid JSON (line 1"),
    "not an object": ("[1, 2]", "must be a JSON object"),
    "unknown key": ('{"serail": {}}', "serail"),
    "wrong type": ('{"serial": {"retries": "two"}}', "serial.retries must be int, got 'two'"),
    "bad value": ('{"reset": {"mode": "fast"}}', "reset.mode"),
    "bad tracker": ('{"tracking": {"kind": "aruco"}}', "tracking.kind must be 'opencv' or 'udp-json'"),
}


def _one_clear_line(capsys, *needles, after_notice=False):
    """stderr is one line naming the problem (after calibrate's notice of what it looks for, if asked)."""
    err = capsys.readouterr().err.strip().splitlines()
    if after_notice:
        assert err and "looking for" in err[0], err
        err = err[1:]
    assert len(err) == 1 and "Traceback" not in err[0] and all(n in err[0] for n in needles), err


@pytest.mark.parametrize("case", BAD_CONFIGS)
def test_run_with_a_bad_config_file_says_why_in_one_line(case, tmp_path, capsys):
    text, why = BAD_CONFIGS[case]
    cfg = tmp_path / "hw.json"
    if text is not None:
        cfg.write_text(text)
    assert main(["run", "--hardware", str(cfg), "--policy", "apf"]) == 2
    _one_clear_line(capsys, "shapeball run:", str(cfg), why)


@pytest.mark.parametrize("case", ["missing", "malformed", "wrong type"])
def test_calibrate_with_a_bad_base_config_says_why_in_one_line(case, tmp_path, capsys):
    text, why = BAD_CONFIGS[case]
    base = tmp_path / "base.json"
    if text is not None:
        base.write_text(text)
    out = tmp_path / "o.json"
    assert main(["calibrate", "--image", str(tmp_path / "x.png"), "--base", str(base), "--out", str(out)]) == 2
    _one_clear_line(capsys, "shapeball calibrate:", str(base), why)


def test_calibrate_with_an_unopenable_camera_says_why_in_one_line(tmp_path, capsys):
    assert main(["calibrate", "--camera", str(tmp_path / "no-such-video"), "--out", str(tmp_path / "o.json")]) == 1
    _one_clear_line(capsys, "shapeball calibrate:", "cannot open camera", after_notice=True)


@pytest.mark.parametrize(
    "args, why",
    [
        (["--write-config", "/nonexistent-dir/emu.json"], "cannot write /nonexistent-dir/emu.json"),
        (["--size", "480"], "--size must be WIDTHxHEIGHT"),
        (["--start", "4,6;8"], "--start must be"),
    ],
)
def test_emulate_with_bad_arguments_says_why_in_one_line(args, why, capsys):
    t = time.monotonic()
    assert main(["emulate", "--seconds", "0", *args]) == 2
    assert time.monotonic() - t < 5.0
    _one_clear_line(capsys, "shapeball emulate:", why)
