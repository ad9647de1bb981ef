"""Hardening of the data tools: the physics grid, sysid, the lens calibration and the demo's output."""

import argparse
import importlib
import json
import re

import numpy as np
import pytest

from shapeball_env import atomic_file
from shapeball_env.cli import main
from shapeball_env.evaluation import physics_grid as pg
from shapeball_env.evaluation.cli import add_parser
from shapeball_env.evaluation.cli import run as evaluate_cli

FAST = {"preset": "fast", "backend": "analytic"}
OPTIONS = {"start": [[2.0, 8.0]], "goal": [[8.0, 2.0]]}


def grid_args(out, grid, *extra):
    parser = argparse.ArgumentParser()
    add_parser(parser.add_subparsers())
    argv = ["evaluate", "--policy", "apf", "--episodes", "1", "--max-steps", "20", "--no-plots", "--out", str(out)]
    argv += ["--config", json.dumps(FAST), "--options", json.dumps(OPTIONS), "--physics-grid", json.dumps(grid)]
    return parser.parse_args(argv + list(extra))


# -- physics grid ---------------------------------------------------------------------------------------
def test_grid_values_win_over_the_base_randomisation_and_grid_json_records_the_physics(tmp_path):
    base = {**FAST, "display": {"randomization": {"damping_per_s": [0.0, 20.0], "latency_s": [0.0, 0.05]}}}
    result = pg.physics_grid(
        "apf",
        "ShapeBall-v2",
        {"damping_per_s": [0.0, 20.0]},
        episodes=1,
        env_kwargs={"config": base},
        options=OPTIONS,
        max_steps=40,
        progress=False,
    )
    a, b = (s["apf"]["settling_error"] for s in result.summaries)
    assert a != pytest.approx(b, abs=1e-6), "damping 0 and 20 /s must give different rows"
    data = json.loads((result.save(tmp_path, plots=False) / "grid.json").read_text())
    for point, damping in zip(data["points"], (0.0, 20.0)):
        assert point["physics"]["values"]["damping_per_s"] == damping
        assert point["physics"]["randomized"] == {"latency_s": [0.0, 0.05]}  # the other range stays


def test_a_grid_over_the_limit_is_refused_naming_the_limit_and_the_way_to_raise_it():
    big = {"damping_per_s": [0.1 * i for i in range(100)], "latency_s": [0.001 * i for i in range(100)]}
    with pytest.raises(ValueError, match=r"10000 points.*limit of 1000.*--max-grid-points 10000"):
        pg.parse_grid(big)
    assert pg.grid_size(pg.parse_grid(big, max_points=10_000)) == 10_000


def test_the_cli_refuses_a_big_grid_before_running_anything(tmp_path, capsys):
    big = {"damping_per_s": [0.01 * i for i in range(40)], "latency_s": [0.001 * i for i in range(40)]}
    assert evaluate_cli(grid_args(tmp_path / "g", big)) == 2
    err = capsys.readouterr().err.strip()
    assert "1600 points" in err and "--max-grid-points" in err and len(err.splitlines()) == 1
    assert not (tmp_path / "g").exists()


def test_ctrl_c_keeps_the_completed_points_and_resume_runs_only_the_rest(tmp_path, monkeypatch, capsys):
    grid = {"damping_per_s": [0.0, 1.0, 5.0]}
    real, calls = pg.evaluate, []

    def interrupted_at_the_third(*a, **k):
        calls.append(k["env_kwargs"]["config"]["display"]["dissipation"]["damping_per_s"])
        if len(calls) == 3:
            raise KeyboardInterrupt
        return real(*a, **k)

    monkeypatch.setattr(pg, "evaluate", interrupted_at_the_third)
    out = tmp_path / "g"
    assert evaluate_cli(grid_args(out, grid)) == 130
    assert "kept 2 of 3" in capsys.readouterr().err
    assert sorted(p.name for p in (out / "points").iterdir()) == ["point_00000.json", "point_00001.json", "run.json"]
    saved = json.loads((out / "grid.json").read_text())
    assert saved["complete"] is False and len(saved["points"]) == 2

    assert evaluate_cli(grid_args(out, {"damping_per_s": [0.0, 2.0]}, "--resume")) == 2  # another grid
    assert "other grid" in capsys.readouterr().err
    calls.clear()
    assert evaluate_cli(grid_args(out, grid, "--resume")) == 0
    assert calls == [5.0], "only the missing point runs"
    done = json.loads((out / "grid.json").read_text())
    assert done["complete"] is True and [p["values"]["damping_per_s"] for p in done["points"]] == [0.0, 1.0, 5.0]
    assert done["points"][:2] == saved["points"]


def test_ctrl_c_during_overwrite_swaps_in_the_completed_points_and_leaves_no_staging(tmp_path, monkeypatch):
    out = tmp_path / "g"
    assert evaluate_cli(grid_args(out, {"latency_s": [0.0]})) == 0
    real, calls = pg.evaluate, []

    def interrupted_at_the_second(*a, **k):
        calls.append(1)
        if len(calls) == 2:
            raise KeyboardInterrupt
        return real(*a, **k)

    monkeypatch.setattr(pg, "evaluate", interrupted_at_the_second)
    assert evaluate_cli(grid_args(out, {"damping_per_s": [0.0, 1.0]}, "--overwrite")) == 130
    saved = json.loads((out / "grid.json").read_text())
    assert saved["grid"] == {"damping_per_s": [0.0, 1.0]} and len(saved["points"]) == 1
    assert [p.name for p in tmp_path.iterdir()] == ["g"], "no staging folder left beside --out"


def test_grid_output_and_vecnormalize_problems_are_one_line_before_the_run(tmp_path, capsys):
    a_file = tmp_path / "a_file"
    a_file.write_text("x")
    assert evaluate_cli(grid_args(a_file, {"damping_per_s": [0.0]})) == 2
    assert "is a file" in capsys.readouterr().err
    not_pickle = tmp_path / "stats.pkl"
    not_pickle.write_text('{"mean": 0}')
    for spec, match in ((not_pickle, "not a pickle"), (tmp_path / "nope.pkl", "no such file")):
        assert evaluate_cli(grid_args(tmp_path / "g", {"damping_per_s": [0.0]}, "--vecnormalize", str(spec))) == 2
        err = capsys.readouterr().err.strip()
        assert match in err and len(err.splitlines()) == 1
    assert not (tmp_path / "g").exists()


def test_a_truncated_vecnormalize_pickle_is_one_line(tmp_path, capsys):
    import shutil
    from pathlib import Path

    model = Path(__file__).parents[1] / "benchmarks/results/sim_to_real_base/model.zip"
    shutil.copy(model, tmp_path / "m.zip")  # without its run's config.yml beside it
    broken = tmp_path / "stats.pkl"
    broken.write_bytes(b"\x80\x04\x95garbage")
    argv = ["evaluate", "--policy", str(tmp_path / "m.zip"), "--vecnormalize", str(broken), "--episodes", "1"]
    assert main(argv + ["--max-steps", "2", "--out", str(tmp_path / "ev")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.splitlines()[-1].startswith("shapeball evaluate: --vecnormalize") and "Traceback" not in err


def test_demo_out_under_a_file_is_refused_before_the_run(tmp_path, capsys, monkeypatch):
    import shapeball_env.demo as demo

    monkeypatch.setattr(demo, "_run", lambda *a: pytest.fail("the episode must not run"))
    (tmp_path / "a_file").write_text("x")
    assert main(["demo", "--seconds", "1", "--no-video", "--out", str(tmp_path / "a_file" / "sub")]) == 2
    err = capsys.readouterr().err.strip()
    assert "cannot write there" in err and len(err.splitlines()) == 1
    assert main(["demo", "--seconds", "1", "--no-video", "--out", str(tmp_path / "a_file")]) == 2
    assert "is a file" in capsys.readouterr().err


# -- sysid ------------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def recording():
    """One APF episode (104 steps) on the analytic backend with known losses."""
    from shapeball_env.evaluation import evaluate

    cfg = {"backend": "analytic", "display": {"dissipation": {"rolling_resistance_mm": 0.05, "damping_per_s": 0.3}}}
    r = evaluate(
        "apf", "ShapeBallVelocityField-v2", 1, seed=2, options={"speed": 4}, env_kwargs={"config": cfg}, progress=False
    )
    return r.trajectories["apf"][0]


def hide(traj, first, last):
    """A copy with the ball not visible from step ``first`` to ``last`` - 1, held where it was last seen."""
    import copy

    t = copy.deepcopy(traj)
    t.visible[first:last, 0] = False
    t.positions[first:last, 0] = t.positions[first - 1, 0]
    t.velocities[first:last, 0] = 0.0
    return t


def test_samples_where_the_ball_is_hidden_are_left_out_of_the_ball_fit_with_a_warning(recording):
    from shapeball_env.config import SimConfig
    from shapeball_env.sysid.fit import fit_ball

    clean = fit_ball([recording], SimConfig(), 13, 0, 24)
    with pytest.warns(UserWarning, match=r"not visible in 40 recorded sample\(s\); the 9 window"):
        hidden = fit_ball([hide(recording, 30, 70)], SimConfig(), 13, 0, 24)
    for k in ("rolling_resistance_mm", "damping_per_s"):  # fewer windows: the same fit within its 1-sigma
        assert abs(hidden.values[k] - clean.values[k]) <= clean.sigma[k]
    assert hidden.residuals["hidden_samples"] == 40 and hidden.residuals["windows"] < clean.residuals["windows"]


def npz_arrays(traj) -> dict:
    from shapeball_env.evaluation.trajectory import _ARRAYS, FORMAT

    meta = json.dumps({k: v for k, v in traj.meta.items() if isinstance(v, (int, float, str))})
    return {"format": FORMAT, "meta": meta, **{k: getattr(traj, k) for k in _ARRAYS}}


def spoil(key, step, value):
    def f(folder, a):
        a[key] = a[key].copy()
        a[key][step] = value
        np.savez(folder / "ep_000.npz", **a)

    return f


def rewrite(**changes):
    def f(folder, a):
        np.savez(folder / "ep_000.npz", **{**a, **changes})

    return f


def drop(key):
    def f(folder, a):
        np.savez(folder / "ep_000.npz", **{k: v for k, v in a.items() if k != key})

    return f


def raw(data: bytes):
    def f(folder, a):
        (folder / "ep_000.npz").write_bytes(data)

    return f


def truncated(folder, a):
    np.savez_compressed(folder / "ep_000.npz", **a)
    data = (folder / "ep_000.npz").read_bytes()
    (folder / "ep_000.npz").write_bytes(data[: len(data) // 2])


def second_episode_of_another_display(folder, a):
    np.savez(folder / "ep_000.npz", **a)
    T = len(a["time_s"]) - 1
    b = {**a, "commands_mm": np.zeros((T, 8, 8)), "heights_mm": np.zeros((T + 1, 8, 8))}
    b["meta"] = json.dumps({**json.loads(a["meta"]), "rows": 8, "cols": 8})
    np.savez(folder / "ep_001.npz", **b)


def zero_steps(folder, a):
    keep = {k: v[:1] for k, v in a.items() if k in ("time_s", "positions", "velocities", "visible", "heights_mm")}
    np.savez(folder / "ep_000.npz", **{**a, **keep, "commands_mm": a["commands_mm"][:0], "lost": a["lost"][:1]})


def good(folder, a):
    np.savez(folder / "ep_000.npz", **a)


BAD_SYSID = [
    ("garbage", raw(b"not a zip archive at all"), [], "not a readable .npz"),
    ("truncated", truncated, [], "not a readable .npz"),
    ("foreign npz", lambda folder, a: np.savez(folder / "ep_000.npz", x=np.arange(3)), [], "not a shapeball"),
    ("missing key", drop("commands_mm"), [], "missing array.*commands_mm"),
    ("wrong geometry", rewrite(heights_mm=np.zeros((105, 9, 10))), [], "heights_mm has shape"),
    ("mixed geometry", second_episode_of_another_display, [], "one display at one control period"),
    ("zero steps", zero_steps, [], "at least 1 control step"),
    ("meta not JSON", rewrite(meta="{oops"), [], "meta is not JSON"),
    ("meta not an object", rewrite(meta="[1, 2]"), [], "meta must be a JSON object"),
    ("bad period", rewrite(meta=json.dumps({"control_period_s": "fast"})), [], "control_period_s"),
    ("object arrays", rewrite(positions=np.array([None] * 3, dtype=object)), [], "not a readable .npz"),
    ("text positions", rewrite(positions=np.full((105, 1, 2), "x")), [], "positions must hold numbers"),
    ("inf command", spoil("commands_mm", (17, 3, 4), np.inf), [], r"commands_mm holds 1 non-finite.*inf at step 17"),
    ("nan height", spoil("heights_mm", (5, 0, 0), np.nan), [], r"heights_mm holds 1 non-finite.*step 5"),
    ("nan position seen", spoil("positions", (9, 0, 1), np.nan), [], r"positions holds 1 non-finite.*step 9"),
    ("window 0", good, ["--window-steps", "0"], "--window-steps must be >= 1"),
    ("loss window 0", good, ["--loss-window-steps", "0"], "--loss-window-steps must be >= 1"),
    ("window too long", good, ["--window-steps", "500"], "no window of 500 steps"),
    ("negative delay range", good, ["--max-delay-steps", "-1"], "--max-delay-steps must be >= 0"),
    ("too few evaluations", good, ["--evals", "2"], "--evals must be >= 8"),
    ("config not JSON", good, ["--config", "{preset"], "--config"),
    ("config unknown key", good, ["--config", '{"nope": 1}'], "--config"),
    ("config a list", good, ["--config", "[1]"], "--config: must be a JSON object"),
    ("too many steps", good, ["--max-steps", "50"], "more than 50 control steps.*--max-steps"),
    ("too many bytes", good, ["--max-mib", "0.05"], r"more than 0 MiB.*--max-mib"),
    ("out a folder", good, ["--out", "{tmp}"], "is a folder"),
    ("out under a file", good, ["--out", "{tmp}/ep_000.npz/x.json"], "cannot write there"),
    ("no folder", good, ["--trajectories", "{tmp}/nope"], "no such folder"),
    ("a file for the folder", good, ["--trajectories", "{tmp}/ep_000.npz"], "not a folder"),
]


@pytest.mark.parametrize("make,extra,match", [c[1:] for c in BAD_SYSID], ids=[c[0] for c in BAD_SYSID])
def test_bad_sysid_input_is_one_line_and_a_non_zero_exit(recording, tmp_path, capsys, make, extra, match):
    make(tmp_path, npz_arrays(recording))
    out = tmp_path / "fit.json"
    argv = ["sysid", "--trajectories", str(tmp_path), "--out", str(out), "--no-progress", "--window-steps", "8"]
    rc = main(argv + [e.replace("{tmp}", str(tmp_path)) for e in extra])
    err = capsys.readouterr().err.strip()
    assert rc == 2, err
    assert len(err.splitlines()) == 1 and err.startswith("shapeball sysid: "), err
    assert re.search(match, err), err
    assert not out.exists()


def test_the_output_is_checked_before_the_fit_and_written_atomically(recording, tmp_path, capsys, monkeypatch):

    fit_module = importlib.import_module("shapeball_env.sysid.fit")  # the package's "fit" is the function

    (tmp_path / "rec").mkdir()
    good(tmp_path / "rec", npz_arrays(recording))
    argv = ["sysid", "--trajectories", str(tmp_path / "rec"), "--no-progress", "--window-steps", "8"]
    argv += ["--start-velocity", "recorded"]  # the cheaper fit: this test is about the output, not the fit
    monkeypatch.setattr(fit_module, "fit", lambda *a, **k: pytest.fail("the fit must not start"))
    assert main(argv + ["--out", str(tmp_path)]) == 2 and "is a folder" in capsys.readouterr().err
    monkeypatch.undo()

    out = tmp_path / "fit.json"
    out.write_text("the previous fit")

    def disk_full(fd):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(atomic_file.os, "fsync", disk_full)
    assert main(argv + ["--out", str(out)]) == 2
    assert "No space left on device" in capsys.readouterr().err.strip().splitlines()[-1]
    assert out.read_text() == "the previous fit"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fit.json", "rec"], "no temporary file left"


def test_long_recordings_replay_in_chunks_that_match_the_whole_replay():
    """An actuator replay costs at most CHUNK_STEPS + warm periods whatever the episode's length, and
    the chunks (each started from the recorded heights) give the whole replay's heights (mm)."""
    from shapeball_env.config import SimConfig
    from shapeball_env.evaluation.trajectory import Trajectory
    from shapeball_env.models.actuators import Actuators

    f = importlib.import_module("shapeball_env.sysid.fit")

    cfg, T = SimConfig(actuator_tau_s=0.06, actuator_delay_s=2 / 26), 3 * f.CHUNK_STEPS + 40
    rng = np.random.default_rng(0)
    commands = np.repeat(rng.uniform(0, 15, (T // 10 + 1, 1, 10, 10)), 10, axis=0)[:T]
    act, heights = Actuators(1, cfg), [np.zeros((10, 10))]
    for k in range(T):
        act.command[:] = commands[k]
        act.begin_period()
        for _ in range(cfg.skin_updates_per_step):
            act.update()
        heights.append(act.actual[0].copy())
    z = np.zeros
    traj = Trajectory(
        z(T + 1), z((T + 1, 1, 2)), z((T + 1, 1, 2)), np.ones((T + 1, 1), bool), np.array(heights), z((T, 10, 10)),
        commands[:, 0], z((T, 1)), z((T + 1, 1), bool), z((T + 1, 1), bool), z((T + 1, 1, 2)), z((0, 2)), z((0, 2)),
    )  # fmt: skip
    data = f._ActuatorData([traj], cfg, warm=6 + f.WARM_STEPS)
    assert data.C.shape[0] <= f.CHUNK_STEPS + 6 + f.WARM_STEPS and data.mask.sum() == T
    replayed = data.replay(2, 0.06, 0.0)
    assert np.abs(replayed - data.H)[data.mask].max() < 1e-4  # mm


def test_ball_windows_are_capped_and_spread_over_the_recording(recording):
    from shapeball_env.config import SimConfig
    from shapeball_env.sysid.fit import _BallData

    data = _BallData([recording], SimConfig(), 8, 0, 1, max_windows=10)
    assert len(data.starts) == 10 and data.starts[0][1] == 0 and data.starts[-1][1] == recording.n_steps - 8


def test_non_finite_positions_count_only_where_the_ball_was_seen(recording):
    from shapeball_env.sysid.recordings import RecordingError, check_recording

    t = hide(recording, 30, 40)
    t.positions[30:40, 0] = np.nan  # a tracker that reports nothing while the ball is hidden
    check_recording(t, "hidden")
    t.visible[35, 0] = True
    with pytest.raises(RecordingError, match=r"hidden \(episode 0\): positions holds 2 non-finite.*step 35"):
        check_recording(t, "hidden")
