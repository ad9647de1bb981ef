"""Hardening of the data tools: the physics grid, sysid, the lens calibration and the demo's output."""

import argparse
import json

import pytest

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
        "ShapeBall-v0",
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

    model = Path(__file__).parents[1] / "benchmarks/results/rl/models/ShapeBall-v0/ppo_repulsor.zip"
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
