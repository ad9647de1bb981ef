"""rl-zoo3 with the project's YAML: a zoo-trained agent scored by ``shapeball evaluate``."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("rl_zoo3")

import shapeball_env  # noqa: E402,F401
from agents.zoo import read_yaml, zoo_spec  # noqa: E402
from shapeball_env.cli import main  # noqa: E402
from shapeball_env.evaluation import load_policy  # noqa: E402
from shapeball_env.evaluation.policies import sha256_of  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
ENV_KWARGS = "dict(config=dict(observe_heights=False, off_surface_penalty=1000.0, backend='analytic'))"


@pytest.fixture(autouse=True)
def gymnasium_time_limit_kept():
    """Importing rl_zoo3 replaces Gymnasium's ``TimeLimit`` process-wide (its ``PatchedTimeLimit``
    reports truncated only where the episode did not terminate); put Gymnasium's own back after each
    test so the tests that follow see Gymnasium's rule."""
    import gymnasium.envs.registration as registration
    import gymnasium.wrappers as wrappers
    import gymnasium.wrappers.common as common

    yield
    own = next(c for c in common.TimeLimit.__mro__ if c.__module__ == "gymnasium.wrappers.common")
    for module in (registration, wrappers, common):
        module.TimeLimit = own
    env = gym.make("ShapeBall-v2", config={"backend": "analytic"})
    assert type(env) is own, type(env)
    env.close()


@pytest.fixture(scope="module")
def zoo_run(tmp_path_factory):
    """``python -m rl_zoo3.train`` on agents/hyperparams/ppo.yml: 512 steps of PPO (the analytic backend,
    for speed), observations normalised; returns the log folder."""
    tmp = tmp_path_factory.mktemp("zoo")
    cmd = [sys.executable, "-m", "rl_zoo3.train", "--algo", "ppo", "--env", "ShapeBall-v2", "-n", "512"]
    cmd += ["--gym-packages", "shapeball_env", "-conf", str(ROOT / "agents" / "hyperparams" / "ppo.yml")]
    cmd += ["-f", str(tmp / "logs"), "--eval-freq", "-1", "--seed", "0", "--verbose", "0", "--device", "cpu"]
    cmd += ["--num-threads", "1"]
    cmd += ["-params", "n_steps:64", "batch_size:64", "n_epochs:1", "normalize:True", f"env_kwargs:{ENV_KWARGS}"]
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
    done = subprocess.run(cmd, cwd=tmp, env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    run = tmp / "logs" / "ppo" / "ShapeBall-v2_1"
    assert (run / "ShapeBall-v2.zip").is_file() and (run / "ShapeBall-v2" / "vecnormalize.pkl").is_file()
    return run


@pytest.mark.parametrize("what", ["log_folder", "model_zip"])
def test_shapeball_evaluate_scores_a_zoo_trained_agent(zoo_run, what, tmp_path, capsys):
    policy = zoo_run if what == "log_folder" else zoo_run / "ShapeBall-v2.zip"
    args = ["evaluate", "--policy", str(policy), "--task", "ShapeBall-v2", "--episodes", "2", "--max-steps", "8"]
    args += ["--out", str(tmp_path / "eval"), "--no-plots", "--no-trajectories"]
    assert main(args) == 0, capsys.readouterr().err
    rows = json.loads((tmp_path / "eval" / "results.json").read_text())["episodes_detail"]
    assert len(rows) == 2 and all(np.isfinite(r["return"]) for r in rows)
    assert {r["policy"] for r in rows} == {"ShapeBall-v2_1"}  # the run's name, for the folder and its zip alike


def test_the_harness_acts_as_the_zoo_does(zoo_run):
    """rl-zoo3's own test env (its wrappers and VecNormalize statistics, as ``rl_zoo3.enjoy`` builds it)
    and the harness's policy on the raw env give the same heights (mm) on the same observation."""
    from rl_zoo3.utils import create_test_env, get_saved_hyperparams

    from agents.wrappers import ActionMapWrapper, heights_to_action

    params = zoo_run / "ShapeBall-v2"
    spec = zoo_spec(params)
    hp, stats = get_saved_hyperparams(str(params), test_mode=True)  # rl_zoo3.enjoy's steps
    env_kwargs = hp.pop("env_kwargs")
    assert env_kwargs == spec.hyperparams["env_kwargs"]
    venv = create_test_env("ShapeBall-v2", 1, stats, 0, None, False, hyperparams=hp, env_kwargs=env_kwargs)
    zoo_obs = venv.reset()
    wrapper = venv.envs[0]
    while not isinstance(wrapper, ActionMapWrapper):
        wrapper = wrapper.env
    raw = wrapper._obs  # the raw observation the zoo's action map reads
    env = gym.make("ShapeBall-v2", **spec.hyperparams["env_kwargs"])
    policy = load_policy(str(zoo_run), env)
    zoo_action = policy.model.predict(zoo_obs, deterministic=True)[0][0]
    assert zoo_action.shape == (3,)  # the repulsor's parameters, not heights
    expected = heights_to_action(wrapper.map.heights(zoo_action, raw), env.action_space, wrapper.map.h_max)
    np.testing.assert_allclose(policy.predict(raw)[0], expected, rtol=1e-6, atol=1e-6)
    venv.close()
    env.close()


def test_zoo_yaml_is_read_without_running_anything(zoo_run, tmp_path):
    config = read_yaml(zoo_run / "ShapeBall-v2" / "config.yml")
    assert config["policy"] == "MultiInputPolicy" and config["normalize"] is True
    assert config["env_wrapper"][0] == {"agents.wrappers.ActionMapWrapper": {"action": "repulsor"}}
    marker = tmp_path / "ran"
    bad = tmp_path / "config.yml"
    bad.write_text(f"!!python/object/apply:os.system ['touch {marker}']\n")
    with pytest.raises(ValueError, match="not an rl-zoo3 config"):
        read_yaml(bad)
    assert not marker.exists()


def test_a_zoo_runs_statistics_must_be_in_the_allow_list(zoo_run, tmp_path):
    params = zoo_run / "ShapeBall-v2"
    allow = tmp_path / "SHA256SUMS"
    files = [zoo_run / "ShapeBall-v2.zip", params / "config.yml", params / "args.yml"]
    allow.write_text("".join(f"{sha256_of(f)}  {f.name}\n" for f in files))
    env = gym.make("ShapeBall-v2", config={"backend": "analytic", "observe_heights": False})
    with pytest.raises(ValueError, match="vecnormalize.pkl.*not in the allow-list"):
        load_policy(str(zoo_run), env, allow_list=allow)
    allow.write_text(allow.read_text() + f"{sha256_of(params / 'vecnormalize.pkl')}  vecnormalize.pkl\n")
    assert load_policy(str(zoo_run), env, allow_list=allow).predict(env.reset(seed=0)[0])[0].shape == (10, 10)
    env.close()


def test_a_zoo_run_with_a_wrapper_the_harness_cannot_replay_is_refused(zoo_run, tmp_path):
    import shutil

    run = tmp_path / "run"
    shutil.copytree(zoo_run, run)
    config = run / "ShapeBall-v2" / "config.yml"
    config.write_text(config.read_text().replace("agents.wrappers.ScaleObservation", "sb3_contrib.TimeFeatureWrapper"))
    env = gym.make("ShapeBall-v2", config={"backend": "analytic"})
    with pytest.raises(ValueError, match="TimeFeatureWrapper is not one the harness replays"):
        load_policy(str(run), env)
    env.close()


def test_the_zoo_layout_is_found_from_any_of_its_paths(zoo_run, tmp_path):
    import shutil

    from shapeball_env.evaluation.policies import zoo_run as find

    run = tmp_path / "ShapeBall-v2_1"
    shutil.copytree(zoo_run, run)
    params, final = run / "ShapeBall-v2", run / "ShapeBall-v2.zip"
    for name in ("best_model.zip", "rl_model_512_steps.zip", "mine.zip"):
        shutil.copy(final, run / name)
    assert find(run) == find(final) == find(params) == (params, final)
    assert find(run / "best_model.zip") == (params, run / "best_model.zip")
    assert find(run / "rl_model_512_steps.zip") == (params, run / "rl_model_512_steps.zip")
    assert find(run / "mine.zip") is None and find(tmp_path) is None  # not files the zoo writes
    final.unlink()
    assert find(run) == (params, run / "best_model.zip")
    (run / "best_model.zip").unlink()
    with pytest.raises(FileNotFoundError, match="rl-zoo3 log folder without"):
        find(run)
