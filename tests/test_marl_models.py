"""The kept parameter-shared multi-agent models: small, loaded by name through the harness, acting on
the centralised env and on the PettingZoo env unchanged."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
pytest.importorskip("numba")

import shapeball_env  # noqa: E402,F401
from shapeball_env.envs.parallel import parallel_env  # noqa: E402
from shapeball_env.evaluation import evaluate, load_policy  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
MODELS = ROOT / "benchmarks" / "results" / "rl" / "models"
KEPT = sorted(p for p in MODELS.glob("*/*/model.zip") if "n_balls" in gym.spec(p.parent.parent.name).kwargs)


def test_every_kept_model_is_under_300_kb():
    assert KEPT, "no kept shared-agent models"
    for path in [*MODELS.glob("*/*/model.zip"), *MODELS.glob("*/*.zip")]:
        assert path.stat().st_size < 300_000, path


@pytest.mark.parametrize("path", KEPT, ids=lambda p: f"{p.parent.parent.name}/{p.parent.name}")
def test_kept_model_acts_through_the_harness_and_on_the_pettingzoo_env(path):
    env_id = path.parent.parent.name
    config = {"backend": "analytic"}
    result = evaluate(
        {"model": str(path)}, env_id, episodes=1, seed=900_000, env_kwargs={"config": config}, progress=False
    )
    assert len(result.rows) == 1 and np.isfinite(result.rows[0]["return"]) and result.rows[0]["steps"] > 10
    kwargs = gym.spec(env_id).kwargs
    env = parallel_env(task=kwargs["task"], n_balls=kwargs["n_balls"], config=config)
    policy = load_policy(str(path), env)
    obs, _ = env.reset(seed=0)
    actions = policy(obs)
    assert set(actions) == set(obs) and all(a.shape == (10, 10) and a.max() <= 20.0 for a in actions.values())
    env.step(actions)
    env.close()
