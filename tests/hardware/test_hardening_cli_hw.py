"""``shapeball emulate`` and ``shapeball run`` refuse bad arguments in one line, before they start
servers or touch the device; ``run`` records into a folder it checked first and takes an allow-list."""

import hashlib
import json
import time

import pytest

from shapeball_env.cli import main


def _exit_status(argv) -> int:
    """main's return value, or argparse's exit status for a value its type refused."""
    try:
        return main(argv)
    except SystemExit as e:
        return e.code


def _last_line(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert err and not any("Traceback" in line for line in err), err
    return err[-1]


@pytest.mark.parametrize(
    "args, why",
    [
        (["--frames-per-control", "0"], "argument --frames-per-control: must be in [1, inf], got 0"),
        (["--frames-per-control", "two"], "argument --frames-per-control: must be an integer, got 'two'"),
        (["--balls", "0"], "argument --balls: must be in [1, inf], got 0"),
        (["--obstacles", "-1"], "argument --obstacles: must be in [0, inf], got -1"),
        (["--preset", "bogus"], "argument --preset: invalid choice: 'bogus'"),
        (["--k1", "nan"], "argument --k1: must be a finite number, got nan"),
        (["--tilt", "inf"], "argument --tilt: must be a finite number, got inf"),
        (["--watchdog-s", "0"], "argument --watchdog-s: must be in (0, inf], got 0"),
        (["--max-slew-mm", "-2"], "argument --max-slew-mm: must be in (0, inf], got -2"),
        (["--noise", "-1"], "argument --noise: must be in [0, inf], got -1"),
        (["--seconds", "-5"], "argument --seconds: must be in [0, inf], got -5"),
        (["--start", "11,5"], "--start puts ball(s) [0] off the surface"),
        (["--start", "5,-0.5"], "--start puts ball(s) [0] off the surface"),
        (["--balls", "2", "--start", "4,6;8,nan"], "--start must be 'x,y'"),
    ],
)
def test_emulate_refuses_each_bad_argument_before_starting(args, why, capsys):
    t = time.monotonic()
    assert _exit_status(["emulate", "--seconds", "0", *args]) == 2
    assert time.monotonic() - t < 5.0  # s: no emulator was started
    line = _last_line(capsys)
    assert line.startswith("shapeball emulate:") and why in line, line


def test_emulate_still_starts_with_good_arguments(capsys):
    argv = ["emulate", "--seconds", "0", "--balls", "2", "--start", "0,0;10,10", "--noise", "0", "--k1", "-0.1"]
    assert main(argv) == 0
    assert "port" in json.loads(capsys.readouterr().out.splitlines()[0])


def _no_device_config(tmp_path):
    """A config whose serial port does not exist: reaching the device fails with exit 1."""
    cfg = tmp_path / "hw.json"
    cfg.write_text(json.dumps({"serial": {"port": str(tmp_path / "no-such-tty")}}))
    return cfg


@pytest.mark.parametrize(
    "args, why",
    [
        (["--steps", "-3"], "argument --steps: must be in [1, inf], got -3"),
        (["--steps", "0"], "argument --steps: must be in [1, inf], got 0"),
        (["--episodes", "0"], "argument --episodes: must be in [1, inf], got 0"),
        (["--view-port", "99999"], "argument --view-port: must be in [0, 65535], got 99999"),
        (["--view-port", "-1"], "argument --view-port: must be in [0, 65535], got -1"),
        (["--n-balls", "0"], "argument --n-balls: must be in [1, inf], got 0"),
    ],
)
def test_run_refuses_bad_numbers_before_touching_the_device(args, why, tmp_path, capsys):
    assert _exit_status(["run", "--hardware", str(_no_device_config(tmp_path)), *args]) == 2
    line = _last_line(capsys)
    assert line.startswith("shapeball run:") and why in line, line


@pytest.mark.parametrize(
    "params, why", [("{'goal': 1}", "--task-params is not valid JSON"), ("[1, 2]", "must be a JSON object, got list")]
)
def test_run_refuses_bad_task_params_before_touching_the_device(params, why, tmp_path, capsys):
    assert main(["run", "--hardware", str(_no_device_config(tmp_path)), "--task-params", params]) == 2
    line = _last_line(capsys)
    assert line.startswith("shapeball run:") and why in line, line


def test_run_refuses_an_unwritable_record_folder_before_touching_the_device(tmp_path, capsys):
    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder")
    record = blocker / "rec"
    rc = main(["run", "--hardware", str(_no_device_config(tmp_path)), "--record", str(record)])
    assert rc == 2  # not 1: the missing device was never reached
    line = _last_line(capsys)
    assert line.startswith("shapeball run: cannot record into") and str(record) in line and "--no-record" in line


def test_run_refuses_a_missing_policy_file_before_touching_the_device(tmp_path, capsys):
    missing = tmp_path / "no-such-model.zip"
    assert main(["run", "--hardware", str(_no_device_config(tmp_path)), "--policy", str(missing)]) == 2
    line = _last_line(capsys)
    assert line.startswith("shapeball run:") and str(missing) in line and "no such file" in line


def _emulated(make_emulator, emulator_host_config, tmp_path):
    emu = make_emulator(start_px=[[3.5, 6.5]], lockstep=True)
    cfg = tmp_path / "hw.json"
    cfg.write_text(json.dumps(emulator_host_config(emu, reset={"mode": "none"})))
    return cfg


def _fake_zip(tmp_path):
    """A file that is not a model: the allow-list must refuse it before anything reads it."""
    model = tmp_path / "model.zip"
    model.write_bytes(b"not a zip")
    return model


def test_run_refuses_a_model_the_allow_list_does_not_name(make_emulator, emulator_host_config, tmp_path, capsys):
    cfg, model = _emulated(make_emulator, emulator_host_config, tmp_path), _fake_zip(tmp_path)
    allow = tmp_path / "SHA256SUMS"
    allow.write_text(f"{'0' * 64}  other.zip\n")
    rc = main(["run", "--hardware", str(cfg), "--policy", str(model), "--allow-list", str(allow), "--no-record"])
    assert rc == 2
    line = _last_line(capsys)
    assert line.startswith("shapeball run:") and "not in the allow-list" in line and str(allow) in line


def test_run_passes_a_listed_model_on_to_its_loader(make_emulator, emulator_host_config, tmp_path, capsys):
    """Listed, the file is read (and found not to be a model): the allow-list let it through."""
    cfg, model = _emulated(make_emulator, emulator_host_config, tmp_path), _fake_zip(tmp_path)
    allow = tmp_path / "SHA256SUMS"
    allow.write_text(f"{hashlib.sha256(model.read_bytes()).hexdigest()}  model.zip\n")
    rc = main(["run", "--hardware", str(cfg), "--policy", f"sac:{model}", "--allow-list", str(allow), "--no-record"])
    assert rc == 2
    line = _last_line(capsys)
    assert line.startswith("shapeball run:") and "allow-list" not in line, line


def test_run_refuses_a_missing_allow_list_file(tmp_path, capsys):
    rc = main(["run", "--hardware", str(_no_device_config(tmp_path)), "--allow-list", str(tmp_path / "nope")])
    assert rc == 2
    assert "--allow-list" in _last_line(capsys)


def test_run_records_every_episode_as_it_finishes(make_emulator, emulator_host_config, tmp_path, capsys):
    cfg = _emulated(make_emulator, emulator_host_config, tmp_path)
    record = tmp_path / "new" / "rec"  # created by the run
    params = json.dumps({"start": [[3.5, 6.5]], "goal": [[6.5, 3.5]]})
    argv = ["run", "--hardware", str(cfg), "--task-params", params, "--steps", "3", "--episodes", "2"]
    assert main([*argv, "--record", str(record)]) == 0
    lines = [json.loads(line) for line in capsys.readouterr().out.strip().splitlines()]
    assert [line["recorded"] for line in lines] == [str(record / f"episode_{i:03d}.npz") for i in range(2)]
    assert sorted(p.name for p in record.iterdir()) == ["episode_000.npz", "episode_001.npz"]  # no temporaries


def test_a_recording_that_cannot_be_saved_stops_the_run_in_one_line(
    make_emulator, emulator_host_config, tmp_path, capsys, monkeypatch
):
    from shapeball_env.evaluation.trajectory import Trajectory

    save, calls = Trajectory.save, []

    def full_disk_on_the_second(self, path):
        calls.append(path)
        if len(calls) == 2:
            raise OSError(28, "No space left on device")
        return save(self, path)

    monkeypatch.setattr(Trajectory, "save", full_disk_on_the_second)
    cfg, record = _emulated(make_emulator, emulator_host_config, tmp_path), tmp_path / "rec"
    argv = ["run", "--hardware", str(cfg), "--steps", "2", "--episodes", "3", "--record", str(record)]
    assert main(argv) == 1
    line = _last_line(capsys)
    assert "cannot save" in line and "episode_001.npz" in line and "No space left" in line, line
    assert [p.name for p in record.iterdir()] == ["episode_000.npz"] and len(calls) == 2  # the third never ran
