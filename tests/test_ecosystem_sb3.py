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


def _vec(n: int, **kwargs):
    return gym.make_vec("ShapeBall-v0", num_envs=n, vectorization_mode="vector_entry_point", **kwargs)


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
    args = ["evaluate", "--policy", str(adapter_model / "model.zip"), "--task", "ShapeBall-v0", "--episodes", "2"]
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
    env = gym.make("ShapeBall-v0", config={"backend": "analytic"})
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
    args = ["evaluate", "--policy", str(adapter_model / "model.zip"), "--task", "ShapeBall-v0", "--episodes", "1"]
    args += ["--config", '{"observe_heights": false}', "--out", str(tmp_path / "eval")]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert "observations of shape (106,)" in err and "observe_heights" in err and "Traceback" not in err
