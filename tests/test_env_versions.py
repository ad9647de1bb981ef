"""The env ids' versions: v2 resolves every preset's skin, v1 and v0 rebuild their own handling."""

import warnings

import gymnasium as gym
import numpy as np
import pytest

import shapeball_env
from shapeball_env.config import PRESETS, V1_PRESETS


def make(env_id: str, **kwargs):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        return gym.make(env_id, **kwargs)


def test_every_id_is_registered_at_v2_v1_and_v0_and_only_the_old_ones_warn():
    for v2, v1, v0 in zip(shapeball_env.ENV_IDS, shapeball_env.V1_ENV_IDS, shapeball_env.V0_ENV_IDS):
        assert v1 == v2.replace("-v2", "-v1") and v0 == v2.replace("-v2", "-v0")
    with warnings.catch_warnings():
        warnings.simplefilter("error", DeprecationWarning)
        gym.make("ShapeBall-v2").close()
    with pytest.warns(DeprecationWarning, match="upgrading to version `v2`"):
        gym.make("ShapeBall-v1").close()


def test_the_presets_and_their_v1_forms_set_the_same_fields():
    assert set(PRESETS) == set(V1_PRESETS)
    for name in PRESETS:
        assert set(PRESETS[name]) == set(V1_PRESETS[name]), name
    assert all(p["skin_vertices_per_pixel"] >= 10 for p in PRESETS.values()), "v2: every skin resolved"


@pytest.mark.parametrize("preset", sorted(PRESETS))
def test_the_v1_ids_build_the_v1_presets_skins_and_v2_its_own(preset):
    for env_id, table in (("ShapeBall-v2", PRESETS), ("ShapeBall-v1", V1_PRESETS), ("ShapeBallMulti-v0", V1_PRESETS)):
        env = make(env_id, config={"preset": preset})
        cfg = env.unwrapped.display.config
        assert (cfg.skin_vertices_per_pixel, cfg.physics_hz) == (
            table[preset]["skin_vertices_per_pixel"],
            table[preset]["physics_hz"],
        ), env_id
        env.close()


def test_a_skin_the_config_names_is_kept_on_the_v1_ids():
    env = make("ShapeBall-v1", config={"display": {"skin_vertices_per_pixel": 7}})
    assert env.unwrapped.display.config.skin_vertices_per_pixel == 7
    assert env.unwrapped.display.config.physics_hz == V1_PRESETS["default"]["physics_hz"]
    env.close()


def test_v1_and_v2_differ_on_pybullet_and_on_the_analytic_backend_by_the_flight_alone():
    """The same seeded episode under the same bump: PyBullet's finer v2 skin moves the ball differently; on the
    analytic backend (no skin mesh) v2 without the ball's flight gives v1's path bit for bit."""

    def path(env_id, config):
        env = make(env_id, config=config)
        env.reset(seed=3)
        action = np.zeros((10, 10), np.float32)
        out = []
        for _ in range(40):
            ball = env.unwrapped.display.state().positions[0]
            i, j = np.clip(np.round(ball).astype(int), 1, 8)
            action[:] = 0.0
            action[i - 1, j] = 6.0  # a bump beside the ball pushes it
            env.step(action)
            out.append(np.array(env.unwrapped.display.state().positions[0], float))
        env.close()
        return np.array(out)

    bullet = np.abs(path("ShapeBall-v2", None) - path("ShapeBall-v1", None)).max()
    assert bullet > 1e-4, "the skins differ, so the paths do"
    no_flight = {"backend": "analytic", "analytic": {"flight": False}}
    assert np.abs(path("ShapeBall-v2", no_flight) - path("ShapeBall-v1", {"backend": "analytic"})).max() == 0.0
    for env_id in ("ShapeBall-v1", "ShapeBall-v0"):
        assert make(env_id, config={"backend": "analytic"}).unwrapped.config.analytic["flight"] is False
    vec = gym.make_vec("ShapeBall-v1", 2, vectorization_mode="vector_entry_point")
    assert vec.unwrapped.config.analytic["flight"] is False
    vec.close()


def test_an_old_id_trains_with_its_v2_hyperparameters():
    pytest.importorskip("yaml")
    from agents import hyperparams

    for old in ("ShapeBall-v1", "ShapeBall-v0"):
        assert hyperparams.load("ppo", old) == hyperparams.load("ppo", "ShapeBall-v2")


@pytest.mark.parametrize("env_id", ["ShapeBall-v1", "ShapeBall-v0", "ShapeBallMulti-v1", "ShapeBallMulti-v0"])
def test_the_old_vector_ids_run_the_analytic_backend_unless_told_otherwise(env_id):
    """Like the v2 vector envs (the batched trainers' analytic backend), not PyBullet worlds."""
    from shapeball_env.analytic import AnalyticBatch

    def vec(**kwargs):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", DeprecationWarning)
            return gym.make_vec(env_id, num_envs=2, vectorization_mode="vector_entry_point", **kwargs)

    for kwargs, analytic in (({}, True), ({"config": {"preset": "fast"}}, True), ({"backend": "pybullet"}, False)):
        env = vec(**kwargs)
        assert isinstance(env.unwrapped.core.display, AnalyticBatch) == analytic, kwargs
        assert env.unwrapped.config.analytic.get("flight") is False  # still the v1 physics
        env.close()
