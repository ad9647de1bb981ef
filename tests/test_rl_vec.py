"""RL at scale: batched action maps, training on the analytic vector env, the model on the
PyBullet env unchanged, the residual agent exactly the APF before training, resume, the Ray sweep."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
pytest.importorskip("numba")

import shapeball_env  # noqa: E402,F401
from agents.loader import load_agent  # noqa: E402
from agents.train import RunSpec, build_model, make_analytic_env, resume, train, zip_timesteps  # noqa: E402
from agents.vec_adapter import make_analytic_vec_env  # noqa: E402
from agents.wrappers import ActionMapWrapper, ScaleObservation  # noqa: E402
from baselines.apf import APFPolicy  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
BATCHED = str(ROOT / "agents" / "hyperparams" / "ppo_batched.yml")
NO_HEIGHTS = {"config": {"observe_heights": False}}
TINY = {"n_envs": 16, "n_steps": 8, "batch_size": 64, "n_epochs": 1}  # 128 steps per update


def _worlds(obs, n):
    return [{k: v[i] for k, v in obs.items()} if isinstance(obs, dict) else obs[i] for i in range(n)]


@pytest.mark.parametrize(
    "env_id, action",
    [
        ("ShapeBall-v2", "raw"),
        ("ShapeBall-v2", "dct"),
        ("ShapeBall-v2", "repulsor"),
        ("ShapeBallObstacle-v2", "residual"),
        ("ShapeBallVelocityField-v2", "residual"),
        ("ShapeBallMulti-v2", "repulsors"),
    ],
)
def test_batched_maps_equal_the_per_world_maps(env_id, action):
    wrappers = [{"agents.wrappers.ActionMapWrapper": {"action": action}}]
    env = make_analytic_vec_env(env_id, 6, NO_HEIGHTS, wrappers, seed=3)
    env.reset()
    for _ in range(20):  # moving balls, so the APF has something to correct
        env.step(np.zeros((6, *env.action_space.shape)))
    raw = env._obs
    a = np.random.default_rng(0).uniform(-1.2, 1.2, (6, *env.action_space.shape))
    batch = env.map.heights_batch(a, raw)
    single = np.stack([env.map.heights(ai, oi) for ai, oi in zip(a, _worlds(raw, 6))])
    np.testing.assert_allclose(batch, single, rtol=0, atol=1e-12)
    assert batch.shape == (6, 10, 10) and batch.min() >= 0 and batch.max() <= 20


def test_vec_spaces_match_the_single_env_with_the_same_wrappers():
    wrappers = [{"agents.wrappers.ActionMapWrapper": {"action": "repulsor"}}, "agents.wrappers.ScaleObservation"]
    vec = make_analytic_vec_env("ShapeBallObstacle-v2", 4, NO_HEIGHTS, wrappers, seed=0)
    single = ScaleObservation(ActionMapWrapper(gym.make("ShapeBallObstacle-v2", **NO_HEIGHTS), "repulsor"))
    assert vec.observation_space == single.observation_space and vec.action_space == single.action_space
    obs = vec.reset()
    assert all(single.observation_space[k].contains(v[0]) for k, v in obs.items())
    _, _, done, infos = vec.step(np.zeros((4, 3), np.float32))
    assert done.shape == (4,) and len(infos) == 4


def test_cli_trains_on_the_analytic_backend_and_the_model_runs_on_pybullet(tmp_path):
    from shapeball_env.cli import main

    run = tmp_path / "run"
    args = ["train", "--algo", "ppo", "--task", "position", "--backend", "analytic", "--n-envs", "256"]
    args += ["-f", BATCHED, "--timesteps", "2048", "--run-dir", str(run), "--no-progress"]
    args += ["--hyperparams", "n_steps=8", "--hyperparams", "batch_size=512", "--hyperparams", "n_epochs=1"]
    args += ["--eval-freq", "1024", "--eval-episodes", "2", "--checkpoint-freq", "1024"]
    assert main(args) == 0
    assert (run / "vecnormalize.pkl").exists()  # the YAML asks for VecNormalize (rewards only)
    assert (run / "monitor" / "train.monitor.csv").exists()
    assert zip_timesteps(run / "model.zip") >= 2048
    env = gym.make("ShapeBall-v2")  # PyBullet, observes heights: the loader drops them
    policy = load_agent(run, env)
    ref = ScaleObservation(ActionMapWrapper(gym.make("ShapeBall-v2", **NO_HEIGHTS), "repulsor"))
    assert policy.model.observation_space == ref.observation_space
    assert policy.model.action_space == ref.action_space
    obs, _ = env.reset(seed=5)
    for _ in range(5):
        action, _ = policy.predict(obs)
        assert action.shape == (10, 10) and env.action_space.contains(action)
        obs, *_ = env.step(action)
    env.close()


def test_untrained_residual_agent_is_exactly_the_apf_on_pybullet(tmp_path):
    spec = RunSpec(
        "ppo",
        "ShapeBallObstacle-v2",
        seed=0,
        action="residual",
        action_kwargs={"scale_mm": 3.0},
        hyperparams_file=BATCHED,
        backend="analytic",
        overrides=TINY,
    ).resolve()
    venv = make_analytic_env(spec, 16, 0, None)
    model = build_model(spec, venv)
    run = tmp_path / "res"
    run.mkdir()
    from agents.train import save_config

    save_config(spec, run)
    model.save(run / "model.zip")
    env = gym.make("ShapeBallObstacle-v2")
    policy, apf = load_agent(run, env), APFPolicy.from_env(env)
    obs, _ = env.reset(seed=11)
    for _ in range(40):
        action, _ = policy.predict(obs)
        np.testing.assert_array_equal(action, apf.predict(obs)[0])
        obs, *_ = env.step(action)
    env.close()
    venv.close()


def test_analytic_run_resumes_from_its_checkpoint(tmp_path):
    spec = RunSpec(
        "ppo",
        "ShapeBallVelocityField-v2",
        seed=1,
        n_timesteps=256,
        hyperparams_file=BATCHED,
        backend="analytic",
        overrides=TINY,
        eval_freq=128,
        n_eval_episodes=2,
        checkpoint_freq=128,
    )
    run = tmp_path / "vf"
    train(spec, run)
    assert (run / "checkpoints" / "model_vecnormalize_256_steps.pkl").exists()
    resume(run, 512)
    assert zip_timesteps(run / "model.zip") == 512
    assert (run / "monitor" / "train_resume_256.monitor.csv").exists()


@pytest.mark.skipif(importlib.util.find_spec("ray") is None, reason="ray[tune] not installed")
@pytest.mark.slow
def test_tiny_ray_sweep_on_a_local_instance(tmp_path, monkeypatch):
    sys.path.insert(0, str(ROOT / "benchmarks"))
    import sweep_rl

    monkeypatch.setenv("PYTHONPATH", ":".join([str(ROOT), *sys.path[:1]]))
    configs = [("ShapeBallVelocityField-v0", "ppo_repulsor")]  # train_rl.py's configurations (the v0 results)
    # a budget of 200 steps trains 2 whole rollouts of 128: Tune must report the 256 trained
    grid = sweep_rl.sweep(configs, [0, 1], tmp_path / "runs", num_cpus=1, steps_override=200, overrides=TINY)
    import ray

    ray.shutdown()
    assert len(grid) == 2 and not any(r.error for r in grid)
    for r in grid:
        run = tmp_path / "runs" / "ShapeBallVelocityField-v0" / f"ppo_repulsor_s{r.config['seed']}"
        assert zip_timesteps(run / "model.zip") == 256
        assert r.metrics["steps"] == r.metrics["timesteps_total"] == 256
        assert np.isfinite(r.metrics["eval_return"])  # evaluated within the small budget


MODELS = ROOT / "benchmarks" / "results" / "rl" / "models"


SINGLE_BALL = sorted(p for p in MODELS.glob("*/*/model.zip") if "n_balls" not in gym.spec(p.parent.parent.name).kwargs)


@pytest.mark.skipif(not MODELS.exists(), reason="no kept models")
@pytest.mark.parametrize("model", SINGLE_BALL, ids=lambda p: f"{p.parent.parent.name}/{p.parent.name}")
def test_kept_models_load_as_they_are_and_act_on_pybullet(model):
    from shapeball_env.evaluation import load_policy

    env = gym.make(model.parent.parent.name)  # the harness's default PyBullet env
    policy = load_policy(str(model), env)
    obs, _ = env.reset(seed=0)
    for _ in range(3):
        action, _ = policy.predict(obs)
        assert env.action_space.contains(action)
        obs, *_ = env.step(action)
    env.close()


def test_the_allow_list_covers_a_run_folders_vecnormalize_pickle(tmp_path):
    """A run with normalised observations unpickles its vecnormalize.pkl: under an allow-list that
    file must be listed too, and a planted one is refused before it is read."""
    import pickle

    from agents.train import save_config
    from shapeball_env.evaluation import load_policy
    from shapeball_env.evaluation.policies import sha256_of

    spec = RunSpec(
        "ppo", "ShapeBall-v2", hyperparams_file=BATCHED, backend="analytic", overrides={**TINY, "normalize": True}
    ).resolve()
    venv = make_analytic_env(spec, 16, 0, None)
    run = tmp_path / "run"
    run.mkdir()
    save_config(spec, run)
    build_model(spec, venv).save(run / "model.zip")
    venv.close()
    marker = tmp_path / "pwned"

    class Payload:
        def __reduce__(self):
            return (marker.write_text, ("ran",))

    (run / "vecnormalize.pkl").write_bytes(pickle.dumps(Payload()))
    allow = tmp_path / "SHA256SUMS"
    allow.write_text("".join(f"{sha256_of(run / f)}  {f}\n" for f in ("model.zip", "config.yml")))
    env = gym.make("ShapeBall-v2", config={"backend": "analytic"})
    try:
        with pytest.raises(ValueError, match="not in the allow-list"):
            load_policy(str(run), env, allow_list=allow)
        assert not marker.exists()
    finally:
        env.close()
