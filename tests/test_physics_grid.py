"""``shapeball evaluate --physics-grid``: policies scored at every point of a grid of physics values."""

import json

import numpy as np
import pytest

from shapeball_env.evaluation import evaluate
from shapeball_env.evaluation.cli import run as cli_run
from shapeball_env.evaluation.physics_grid import parse_grid, physics_grid, point_config

BASE = {"preset": "fast", "display": {"dissipation": {"rolling_resistance_mm": 0.02, "damping_per_s": 0.1}}}
OPTIONS = {"start": [[2.0, 8.0]], "goal": [[8.0, 2.0]]}


def test_each_point_scores_as_an_evaluation_with_those_physics_values():
    grid = {"damping_per_s": [0.05, 2.0], "latency_s": [0.0, 0.15]}
    result = physics_grid(
        ["apf", "zero"],
        "ShapeBall-v2",
        grid,
        episodes=1,
        env_kwargs={"config": BASE},
        options=OPTIONS,
        max_steps=60,
        progress=False,
    )
    assert [tuple(p.values()) for p in result.points] == [(0.05, 0.0), (0.05, 0.15), (2.0, 0.0), (2.0, 0.15)]
    k = 3  # damping 2 /s, 0.15 s camera latency; rolling resistance kept from the base
    cfg = {
        "preset": "fast",
        "display": {"dissipation": {"rolling_resistance_mm": 0.02, "damping_per_s": 2.0}},
        "sensing": {"latency_s": 0.15},
    }
    direct = evaluate(
        "apf", "ShapeBall-v2", 1, 0, env_kwargs={"config": cfg}, options=OPTIONS, max_steps=60, progress=False
    ).summary["apf"]
    assert result.summaries[k]["apf"]["settling_error"] == direct["settling_error"]
    apf = [s["apf"]["settling_error"] for s in result.summaries]
    assert len(set(np.round(apf, 9))) == 4, "every point must change the physics"
    assert all(s["zero"]["settling_error"] == result.summaries[0]["zero"]["settling_error"] for s in result.summaries)


def test_point_config_keeps_the_base_and_puts_each_value_where_it_belongs():
    cfg = point_config(BASE, {"damping_per_s": 1.0, "latency_s": 0.1, "actuator_tau_s": 0.08})
    assert cfg["display"]["dissipation"] == {"rolling_resistance_mm": 0.02, "damping_per_s": 1.0}
    assert cfg["sensing"]["latency_s"] == 0.1 and cfg["display"]["actuator_tau_s"] == 0.08
    assert cfg["preset"] == "fast" and BASE["display"]["dissipation"]["damping_per_s"] == 0.1  # base untouched


@pytest.mark.parametrize(
    "grid,match",
    [
        ({}, "non-empty"),
        ({"gravity": [1]}, "unknown parameter"),
        ({"damping_per_s": []}, "non-empty list"),
        ({"damping_per_s": [float("nan")]}, "finite"),
    ],
)
def test_a_bad_grid_is_refused_naming_the_problem(grid, match):
    with pytest.raises(ValueError, match=match):
        parse_grid(grid)


def test_the_cli_writes_the_grid_files_and_refuses_a_full_folder(tmp_path, capsys):
    import argparse

    from shapeball_env.evaluation.cli import add_parser

    parser = argparse.ArgumentParser()
    add_parser(parser.add_subparsers())
    out = tmp_path / "grid"
    argv = [
        "evaluate",
        "--policy",
        "zero",
        "--episodes",
        "1",
        "--max-steps",
        "5",
        "--out",
        str(out),
        "--config",
        json.dumps({"preset": "fast"}),
        "--physics-grid",
        '{"ball_mass_g": [2.7, 5.0]}',
    ]
    assert cli_run(parser.parse_args(argv)) == 0
    assert {p.name for p in out.iterdir()} == {"grid.md", "grid.csv", "grid.json", "grid.png", "points"}
    assert len(json.loads((out / "grid.json").read_text())["points"]) == 2
    assert cli_run(parser.parse_args(argv)) == 2 and "--overwrite" in capsys.readouterr().err
    assert cli_run(parser.parse_args(argv[:-1] + ['{"nope": [1]}', "--overwrite"])) == 2
