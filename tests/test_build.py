"""One build path for every env, and one backend table that config.backend reaches in every env kind."""

import gymnasium as gym
import numpy as np
import pytest

import shapeball_env  # noqa: F401  (registers the ids)
from shapeball_env.analytic import AnalyticBatch, AnalyticDisplay
from shapeball_env.batch_display import DisplayList
from shapeball_env.envs import backends
from shapeball_env.envs.build import build_core
from shapeball_env.envs.parallel import ShapeBallParallelEnv
from shapeball_env.sim.sim_display import SimDisplay

FAST = {"preset": "fast"}


def test_config_backend_is_honoured_by_the_vector_env():
    vec = gym.make_vec(
        "ShapeBall-v2", 3, vectorization_mode="vector_entry_point", config={**FAST, "backend": "pybullet"}
    )
    try:
        batch = vec.unwrapped.core.display
        assert isinstance(batch, DisplayList) and all(isinstance(d, SimDisplay) for d in batch.displays)
    finally:
        vec.close()
    vec = gym.make_vec("ShapeBall-v2", 3, vectorization_mode="vector_entry_point")  # the vector envs' default
    assert isinstance(vec.unwrapped.core.display, AnalyticBatch)
    vec.close()
    with pytest.raises(ValueError, match="backend='analytic' but config names backend 'pybullet'"):
        gym.make_vec(
            "ShapeBall-v2",
            2,
            vectorization_mode="vector_entry_point",
            backend="analytic",
            config={"backend": "pybullet"},
        )


class Recorder:
    """A backend that builds analytic worlds and remembers what it was asked for."""

    def __init__(self):
        self.calls = []

    def world(self, config, balls):
        self.calls.append(("world", len(balls)))
        return backends.BACKENDS["analytic"].world(config, balls)

    def batch(self, config, balls, num_worlds, **options):
        self.calls.append(("batch", num_worlds))
        return backends.BACKENDS["analytic"].batch(config, balls, num_worlds, **options)


@pytest.fixture
def recorder():
    rec = Recorder()
    backends.register_backend("recorder", backends.Backend(rec.world, rec.batch))
    yield rec
    del backends.BACKENDS["recorder"]


def test_a_registered_backend_drives_every_env_kind(recorder):
    cfg = {"backend": "recorder"}
    made = [
        gym.make("ShapeBall-v2", config=cfg),
        gym.make("ShapeBallObstacle-v2", config=cfg),
        gym.make("ShapeBallMulti-v2", config=cfg),
        ShapeBallParallelEnv("formation", config=cfg),
    ]
    vec = gym.make_vec("ShapeBallLimitCycle-v2", 4, vectorization_mode="vector_entry_point", config=cfg)
    # one world for each Gymnasium and PettingZoo env (with its balls: the obstacle counts), then four
    assert recorder.calls[:2] == [("world", 1), ("world", 2)] and recorder.calls[3] == ("world", 3)
    assert [kind for kind, _ in recorder.calls] == ["world"] * 4 + ["batch"] and recorder.calls[-1] == ("batch", 4)
    env = made[0]
    env.reset(seed=0, options={"start": [[5.0, 5.0]], "goal": [[8.0, 5.0]]})
    ramp = np.tile(np.linspace(8.0, 0.0, 10)[:, None], (1, 10)).astype(np.float32)  # downhill toward +x
    for _ in range(26):
        _, _, terminated, _, info = env.step(ramp)
    assert info["ball_positions"][0, 0] > 5.3 and not terminated  # the ball rolled on the recorder's world
    env.close()
    env.reset(seed=0)  # a closed env builds its world again through the same backend
    assert recorder.calls[-1] == ("world", 1)
    for e in [*made, vec]:
        e.close()


def test_an_unknown_backend_names_the_choices():
    with pytest.raises(ValueError, match=r"backend must be one of \['analytic', 'pybullet'\], got 'mujoco'"):
        gym.make("ShapeBall-v2", config={"backend": "mujoco"})
    with pytest.raises(ValueError, match="exists; pass replace=True"):
        backends.register_backend("analytic", backends.BACKENDS["analytic"])


def test_build_core_gives_the_env_s_parts_for_one_world_or_many():
    one = build_core("obstacle", 1, {"backend": "analytic"})
    assert isinstance(one.display, AnalyticDisplay) and one.core.world is one.display and one.core.reopens
    assert [b.static for b in one.balls] == [False, True] and one.spec is one.core.spec
    many = build_core("formation", 3, {"backend": "analytic"}, num_worlds=5, dict_goals=False)
    assert many.display is None and many.core.num_worlds == 5 and not many.core.reopens
    with pytest.raises(ValueError, match="a display .* or num_worlds, not both"):
        build_core("position", 1, None, num_worlds=2, display=one.display)
    one.core.close()
    many.core.close()
