"""The evaluation harness, policy loading, the CLI and a reduced reproduction of the paper."""

import csv
import importlib.util
import json
import math
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import shapeball_env  # noqa: F401  (registers the ids)
from shapeball_env.cli import main as cli_main
from shapeball_env.evaluation import Trajectory, evaluate, load_policy, policy_name
from shapeball_env.evaluation import metrics as M
from shapeball_env.evaluation.policies import RandomPolicy, SB3Policy, ZeroPolicy, algorithm_of

ROOT = Path(__file__).resolve().parents[1]


def _rows_equal(a, b):
    assert len(a) == len(b)
    for x, y in zip(a, b):
        assert x.keys() == y.keys()
        for k in x:
            same = (x[k] == y[k]) or (isinstance(x[k], float) and math.isnan(x[k]) and math.isnan(y[k]))
            assert same, (k, x[k], y[k])


def test_same_seeds_give_the_same_numbers_and_policies_share_episodes():
    kw = dict(episodes=2, seed=5, max_steps=25, progress=False)
    r1 = evaluate(["apf", "random", "zero"], "ShapeBallObstacle-v2", **kw)
    r2 = evaluate(["apf", "random", "zero"], "ShapeBallObstacle-v2", **kw)
    _rows_equal(r1.rows, r2.rows)
    assert [r["seed"] for r in r1.rows] == [5, 6] * 3
    for i in range(2):  # every policy faced the same start and goal in episode i
        starts = [r1.trajectories[p][i].positions[0] for p in ("apf", "random", "zero")]
        goals = [r1.trajectories[p][i].goals for p in ("apf", "random", "zero")]
        assert all(np.array_equal(s, starts[0]) for s in starts) and all(np.array_equal(g, goals[0]) for g in goals)
    assert not np.array_equal(r1.trajectories["apf"][0].positions[0], r1.trajectories["apf"][1].positions[0])
    assert "path_spread" not in r1.bundle["apf"]  # different starts and goals: no bundle
    # the policies did act differently
    assert r1.summary["zero"]["effort_max_mm"] == 0.0 and r1.summary["random"]["effort_mean_mm"] > 5.0


def test_apf_reaches_the_paper_goal_and_zero_does_not():
    opts = [{"start": [[2.0, 8.0]], "goal": [[8.0, 2.0]]}, {"start": [[2.1, 8.0]], "goal": [[8.0, 2.0]]}]
    r = evaluate(
        {"APF": "apf", "flat": "zero"}, "ShapeBall-v2", episodes=2, seed=0, options=opts, max_steps=130, progress=False
    )
    s = r.summary
    assert 0.0 < s["APF"]["path_spread"] < 1.0 and s["APF"]["success_rate"] == 1.0  # a tight bundle of two trials
    assert s["APF"]["reached"] == 1.0 and 1.0 < s["APF"]["time_to_goal"] < 5.0
    assert s["flat"]["reached"] == 0.0 and math.isnan(s["flat"]["time_to_goal"])
    assert s["flat"]["final_distance"] == pytest.approx(6 * math.sqrt(2), abs=0.05)  # never moved
    t = r.trajectories["APF"][0]
    assert t.commands_mm.shape == (130, 10, 10) and t.positions.shape == (131, 1, 2) and t.rewards.shape == (130, 1)
    assert "| APF |" in r.table_markdown()


def test_load_policy_builtins_and_callables():
    env = gym.make("ShapeBallVelocityField-v2")
    try:
        assert isinstance(load_policy("random", env), RandomPolicy)
        z = load_policy("zero", env)
        assert isinstance(z, ZeroPolicy) and np.all(z.predict(None)[0] == 0)
        fn = load_policy(lambda obs: np.full((10, 10), 3.0), env)
        assert np.all(fn.predict(None)[0] == 3.0)
        apf = load_policy("apf", env)
        assert load_policy(apf, env) is apf
        obs, _ = env.reset(seed=0, options={"speed": 4, "n_theta": 0})
        assert apf.predict(obs)[0].max() > 0  # a ball at rest in a field gets a bump
        with pytest.raises(FileNotFoundError):
            load_policy("no/such/model.zip", env)
        assert [
            policy_name(s)
            for s in ("apf:table2", "runs/sac_s0/model.zip", "sac:runs/x/checkpoints/model_600_steps.zip", "a/tiny.zip")
        ] == ["apf:table2", "sac_s0.model", "x.model_600_steps", "tiny"]
        with pytest.raises(FileNotFoundError, match="not one of random, zero, apf"):
            load_policy("APF", env)  # names are case-sensitive
    finally:
        env.close()


def test_sb3_zip_is_loaded_with_its_algorithm_and_rescaled_actions(tmp_path):
    from stable_baselines3 import PPO

    train_env = gym.wrappers.RescaleAction(gym.make("ShapeBallVelocityField-v2"), -1.0, 1.0)
    model = PPO(
        "MlpPolicy", train_env, n_steps=16, batch_size=16, seed=0, device="cpu", policy_kwargs={"net_arch": [8]}
    )
    model.save(tmp_path / "tiny")
    train_env.close()
    assert algorithm_of(tmp_path / "tiny.zip") == "ppo"
    env = gym.make("ShapeBallVelocityField-v2")
    try:
        for spec in (str(tmp_path / "tiny.zip"), f"ppo:{tmp_path / 'tiny.zip'}"):
            pol = load_policy(spec, env)
            assert isinstance(pol, SB3Policy) and pol.rescale
        obs, _ = env.reset(seed=1)
        raw, _ = model.predict(obs, deterministic=True)
        act, _ = pol.predict(obs)
        np.testing.assert_allclose(act, (np.clip(raw, -1, 1) + 1) / 2 * 20.0, rtol=1e-5, atol=1e-5)
        assert act.shape == (10, 10) and act.min() >= 0 and act.max() <= 20
    finally:
        env.close()
    r = evaluate(
        str(tmp_path / "tiny.zip"), "ShapeBallVelocityField-v2", episodes=1, seed=0, max_steps=5, progress=False
    )
    assert r.policies == ["tiny"] and r.rows[0]["steps"] == 5


def test_cli_writes_tables_plots_and_reanalysable_trajectories(tmp_path):
    out = tmp_path / "ev"
    rc = cli_main(
        [
            "evaluate",
            "--policy",
            "apf",
            "--policy",
            "zero",
            "--task",
            "ShapeBallVelocityField-v2",
            "--episodes",
            "2",
            "--seed",
            "2",
            "--max-steps",
            "30",
            "--options",
            '{"speed": 4, "n_theta": 0}',
            "--out",
            str(out),
        ]
    )
    assert rc == 0
    for name in ("results.md", "results.csv", "summary.csv", "results.json", "speed_along_field.png", "paths_apf.png"):
        assert (out / name).stat().st_size > 0, name
    rows = list(csv.DictReader(open(out / "results.csv")))
    assert [r["policy"] for r in rows] == ["apf", "apf", "zero", "zero"]
    # re-analysis from the saved file gives the table's number without re-running
    t = Trajectory.load(out / "trajectories" / "apf_001.npz")
    assert t.meta["seed"] == 3 and t.task["field_speed"] == 4.0
    assert M.trajectory_metrics(t)["peak_speed"] == pytest.approx(float(rows[1]["peak_speed"]))
    summary = json.loads((out / "results.json").read_text())["summary"]
    assert summary["apf"]["peak_speed"] > 1.0 > summary["zero"]["peak_speed"]
    assert cli_main(["evaluate", "--policy", "apf", "--episodes", "0", "--out", str(out)]) == 2


@pytest.mark.slow
def test_reduced_reproduction_smoke(tmp_path):
    spec = importlib.util.spec_from_file_location("reproduce_paper", ROOT / "benchmarks" / "reproduce_paper.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    assert mod.main(["--quick", "--trials", "1", "--out", str(tmp_path)]) == 0
    readme = (tmp_path / "README.md").read_text()
    for title in ("Step response", "Position control", "static obstacle", "Limit cycle", "Formation"):
        assert title in readme
    assert "| measure | paper | simulated |" in readme and "< 0.5" in readme and "20 over 4 trials" in readme
    for fig in (
        "fig4a_rise_time.png",
        "fig4b_directions.png",
        "fig5a_position.png",
        "fig5b_obstacle.png",
        "fig5c_limit_cycle.png",
        "fig6_formation.png",
    ):
        assert (tmp_path / fig).stat().st_size > 1000, fig
    pos = json.loads((tmp_path / "position.json").read_text())
    assert pos["trials"] == 1 and pos["data"]["episodes"][0]["reached"] == 1.0


def test_an_env_instance_or_factory_is_used_as_given():
    env = gym.make("ShapeBallLimitCycle-v2")
    try:
        r = evaluate(["zero", "apf"], env, episodes=1, seed=0, max_steps=4, progress=False)
        assert r.rows[0]["steps"] == 4 and r.rows[0]["time_in_band"] == 1.0  # a ball at rest in the band
        env.reset(seed=0)  # not closed by the harness
    finally:
        env.close()
    r = evaluate("zero", lambda: gym.make("ShapeBallLimitCycle-v2"), episodes=1, seed=0, max_steps=2, progress=False)
    assert r.rows[0]["steps"] == 2


def test_named_dissipation_presets_reach_the_display_config():
    from shapeball_env.config import NO_DISSIPATION, Dissipation, SimConfig, display_config

    assert display_config(dissipation="none").dissipation == NO_DISSIPATION
    assert SimConfig(dissipation="default").dissipation == Dissipation()
    with pytest.raises(ValueError, match="unknown dissipation preset"):
        SimConfig(dissipation="sticky")
