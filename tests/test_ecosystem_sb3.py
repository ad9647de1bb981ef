"""The vector env with Stable-Baselines3's own tools: a model trained through ``SB3VecAdapter`` scored
by ``shapeball evaluate``, ``VecVideoRecorder`` on the adapter, HER on the vector env."""

from __future__ import annotations

import json

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

import shapeball_env  # noqa: E402,F401
from agents.vec_adapter import SB3VecAdapter  # noqa: E402
from shapeball_env.cli import main  # noqa: E402
from shapeball_env.evaluation import load_policy  # noqa: E402
from shapeball_env.flat_observation import flatten_goal  # noqa: E402


@pytest.fixture(autouse=True, scope="module")
def one_torch_thread():
    """Tiny networks: one thread is faster than several fighting over shared cores."""
    import torch

    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


def _vec(n: int, **kwargs):
    return gym.make_vec("ShapeBall-v2", num_envs=n, vectorization_mode="vector_entry_point", **kwargs)


@pytest.fixture(scope="module")
def adapter_model(tmp_path_factory):
    """PPO trained 256 steps the README's way: ``PPO("MlpPolicy", VecNormalize(SB3VecAdapter(vec)))``."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecNormalize

    out = tmp_path_factory.mktemp("adapter_model")
    venv = VecNormalize(SB3VecAdapter(_vec(8)))
    model = PPO("MlpPolicy", venv, n_steps=32, batch_size=64, n_epochs=1, seed=0, device="cpu")
    model.learn(256)
    model.save(out / "model.zip")
    venv.save(out / "vecnormalize.pkl")
    venv.close()
    return out


@pytest.mark.parametrize("normalized", [False, True], ids=["plain", "vecnormalize"])
def test_shapeball_evaluate_scores_a_model_trained_through_the_adapter(adapter_model, tmp_path, normalized, capsys):
    args = ["evaluate", "--policy", str(adapter_model / "model.zip"), "--task", "ShapeBall-v2", "--episodes", "2"]
    args += ["--max-steps", "8", "--out", str(tmp_path / "eval"), "--no-plots", "--no-trajectories"]
    if normalized:
        args += ["--vecnormalize", str(adapter_model / "vecnormalize.pkl")]
    assert main(args) == 0, capsys.readouterr().err
    result = json.loads((tmp_path / "eval" / "results.json").read_text())
    assert [r["episode"] for r in result["episodes_detail"]] == [0, 1]
    assert all(np.isfinite(r["return"]) for r in result["episodes_detail"])


def test_the_harness_gives_the_model_what_the_adapter_gave_it(adapter_model):
    """The same world seen by the adapter and by the single env: the harness's action is the model's
    action on the adapter's observation (normalised, then rescaled from [-1, 1] to mm)."""
    import pickle

    from stable_baselines3 import PPO

    model = PPO.load(adapter_model / "model.zip", device="cpu")
    with open(adapter_model / "vecnormalize.pkl", "rb") as f:
        norm = pickle.load(f)
    env = gym.make("ShapeBall-v2", config={"backend": "analytic"})
    policy = load_policy(str(adapter_model / "model.zip"), env, vecnormalize=adapter_model / "vecnormalize.pkl")
    adapter = SB3VecAdapter(_vec(1))
    adapter.seed(7)
    flat = adapter.reset()
    obs, _ = env.reset(seed=7)
    np.testing.assert_array_equal(flat[0], flatten_goal(obs))
    expected = model.predict(norm.normalize_obs(flat), deterministic=True)[0][0]
    np.testing.assert_allclose(policy.predict(obs)[0], (expected + 1.0) * 0.5 * 20.0, rtol=1e-5, atol=1e-5)
    env.close()
    adapter.close()


def test_a_model_of_another_observation_layout_gets_a_clear_error(adapter_model, tmp_path, capsys):
    args = ["evaluate", "--policy", str(adapter_model / "model.zip"), "--task", "ShapeBall-v2", "--episodes", "1"]
    args += ["--config", '{"observe_heights": false}', "--out", str(tmp_path / "eval")]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert "observations of shape (106,)" in err and "observe_heights" in err and "Traceback" not in err


def test_vec_video_recorder_writes_a_video_of_the_worlds(tmp_path):
    from stable_baselines3.common.vec_env import VecVideoRecorder

    adapter = SB3VecAdapter(_vec(2, render_mode="rgb_array"))
    adapter.reset()
    frames = adapter.get_images()
    assert len(frames) == 2 and frames[0].dtype == np.uint8 and frames[0].ndim == 3
    video = VecVideoRecorder(adapter, str(tmp_path), record_video_trigger=lambda step: step == 0, video_length=8)
    video.reset()
    for _ in range(10):
        video.step(np.stack([video.action_space.sample() for _ in range(2)]))
    video.close()
    files = list(tmp_path.glob("*.mp4"))
    assert len(files) == 1 and files[0].stat().st_size > 1000


@pytest.mark.parametrize("env_id", ["ShapeBall-v2", "ShapeBallObstacle-v2"])
def test_the_adapters_compute_reward_gives_back_every_step_reward(env_id):
    """HER recomputes rewards from (next achieved goal, desired goal, info): on the transitions the
    adapter returns, balls lost included, that gives each step's reward; and it is the goal env's own."""
    config = {"observe_heights": False, "off_surface_penalty": 1000.0}
    vec = gym.make_vec(env_id, num_envs=8, vectorization_mode="vector_entry_point", config=config)
    adapter = SB3VecAdapter(vec, flatten=False, rescale_actions=False)
    adapter.seed(0)
    obs = adapter.reset()
    rng = np.random.default_rng(0)
    lost = 0
    for _ in range(60):
        heights = rng.choice([0.0, 20.0], size=(8, 10, 10))  # a rough surface: balls get thrown off
        next_obs, reward, done, infos = adapter.step(heights)
        for w in range(8):
            final = infos[w]["terminal_observation"] if done[w] else {k: v[w] for k, v in next_obs.items()}
            r = adapter.env_method("compute_reward", final["achieved_goal"], final["desired_goal"], infos[w])[0]
            np.testing.assert_allclose(r, reward[w], rtol=1e-6, atol=1e-4)
            lost += infos[w]["ball_lost_now"]
        obs = next_obs
    assert lost > 0 and obs["observation"].shape[0] == 8
    single = gym.make(env_id, config={**config, "backend": "analytic"}).unwrapped
    a, d = rng.uniform(0, 10, (2, 32, 2))
    info = np.array([{"ball_lost_now": bool(i % 3 == 0)} for i in range(32)])
    np.testing.assert_array_equal(adapter.compute_reward(a, d, info), single.compute_reward(a, d, info))
    adapter.close()
    single.close()


def test_scaled_observations_relabel_on_unscaled_goals():
    from agents.vec_adapter import make_analytic_vec_env

    wrappers = [{"agents.wrappers.ActionMapWrapper": {"action": "repulsor"}}, "agents.wrappers.ScaleObservation"]
    vec = make_analytic_vec_env("ShapeBall-v2", 2, {"config": {"observe_heights": False}}, wrappers, seed=0)
    raw = vec.unwrapped
    a, d = np.random.default_rng(1).uniform(0, 10, (2, 16, 2))
    info = np.array([{} for _ in range(16)])
    scale = vec._scales
    scaled = vec.env_method("compute_reward", scale["achieved_goal"].scale(a), scale["desired_goal"].scale(d), info)
    np.testing.assert_allclose(scaled[0], raw.compute_reward(a, d, info), atol=1e-5)
    vec.close()


@pytest.mark.parametrize("wrapped", [False, True], ids=["adapter", "yaml_wrappers"])
def test_sac_with_her_trains_on_the_vector_env(wrapped):
    from stable_baselines3 import SAC, HerReplayBuffer

    from agents.vec_adapter import make_analytic_vec_env

    kwargs = {"config": {"observe_heights": False}, "max_episode_steps": 16}
    if wrapped:
        wrappers = [{"agents.wrappers.ActionMapWrapper": {"action": "repulsor"}}, "agents.wrappers.ScaleObservation"]
        venv = make_analytic_vec_env("ShapeBall-v2", 4, kwargs, wrappers, seed=0)
    else:
        venv = SB3VecAdapter(_vec(4, **kwargs), flatten=False)
    her = {"n_sampled_goal": 4, "goal_selection_strategy": "future", "copy_info_dict": True}
    model = SAC(
        "MultiInputPolicy",
        venv,
        replay_buffer_class=HerReplayBuffer,
        replay_buffer_kwargs=her,
        learning_starts=64,
        batch_size=32,
        buffer_size=2000,
        policy_kwargs={"net_arch": [32, 32]},
        seed=0,
        device="cpu",
    )
    model.learn(200)
    assert model.num_timesteps >= 200 and model._n_updates > 0  # gradient steps on relabelled samples
    venv.close()


def test_only_goal_tasks_offer_compute_reward():
    field_vec = gym.make_vec("ShapeBallVelocityField-v2", num_envs=2, vectorization_mode="vector_entry_point")
    field = SB3VecAdapter(field_vec)
    goal = SB3VecAdapter(_vec(2))
    assert goal.has_attr("compute_reward") and not field.has_attr("compute_reward")
    with pytest.raises(AttributeError):
        field.env_method("compute_reward", np.zeros(2), np.zeros(2), {})
    field.close()
    goal.close()
