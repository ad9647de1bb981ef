"""The vector envs refuse what they cannot run, at once and saying why: a first reset that leaves
worlds out, an episode limit that is not a positive int, more PyBullet worlds than memory holds."""

import numpy as np
import pytest

from shapeball_env.envs import backends, world_memory
from shapeball_env.envs.vector import MultiBallVectorEnv, ShapeBallVectorEnv

BACKENDS = ["analytic", "pybullet"]


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("cls", [ShapeBallVectorEnv, MultiBallVectorEnv])
def test_a_first_reset_must_reset_every_world(cls, backend):
    env = cls(2, backend=backend)
    try:
        with pytest.raises(ValueError, match=r"world\(s\) \[0, 1\] out .*the first reset must reset every world"):
            env.reset(seed=0, options={"reset_mask": np.zeros(2, bool)})
        with pytest.raises(ValueError, match=r"world\(s\) \[1\] out"):
            env.reset(seed=0, options={"reset_mask": np.array([True, False])})
        obs, _ = env.reset(seed=0)
        env.step(np.zeros(env.action_space.shape))
        again, _ = env.reset(options={"reset_mask": np.array([False, True])})  # later: some worlds only
        assert np.array_equal(_first(again)[0], _first(env.core.observations())[0])
        env.reset(options={"reset_mask": np.zeros(2, bool)})  # nothing to reset: allowed once started
    finally:
        env.close()


def _first(obs):
    return obs["observation"] if isinstance(obs, dict) else obs


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize(
    "limit, error, why",
    [
        (-1, ValueError, "got -1"),
        (0, ValueError, "got 0"),
        ("3", TypeError, "got '3' \\(str\\)"),
        (3.0, TypeError, "got 3.0 \\(float\\)"),
        (True, TypeError, "got True \\(bool\\)"),
    ],
)
def test_max_episode_steps_is_checked_at_construction(backend, limit, error, why, monkeypatch):
    built = []
    monkeypatch.setattr(backends, "check_pybullet_worlds", lambda *a: built.append(a))
    with pytest.raises(error, match=f"max_episode_steps must be a positive int.*{why}"):
        ShapeBallVectorEnv(2, max_episode_steps=limit, backend=backend)
    assert not built  # refused before any PyBullet world was considered


@pytest.mark.parametrize("backend", BACKENDS)
def test_a_positive_episode_limit_truncates_after_that_many_steps(backend):
    env = ShapeBallVectorEnv(2, max_episode_steps=np.int64(2), backend=backend)
    try:
        env.reset(seed=0)
        flat = np.zeros(env.action_space.shape)
        assert not env.step(flat)[3].any() and env.step(flat)[3].all()
    finally:
        env.close()


def test_the_estimate_refuses_3000_worlds_under_a_3_gb_limit(monkeypatch):
    """The check alone (it allocates nothing): ~37 MB per default world, 1.25x headroom."""
    monkeypatch.setattr(world_memory, "available_memory_bytes", lambda: 3 * 2**30)
    with pytest.raises(ValueError) as e:
        world_memory.check_pybullet_worlds(3000, "default")
    msg = str(e.value)
    assert "about 108.4 GB" in msg and "~37 MB per world" in msg and "3.0 GB is available" in msg
    assert "at most 66 fit" in msg and "backend='analytic'" in msg
    world_memory.check_pybullet_worlds(66, "default")


def test_too_many_pybullet_worlds_are_refused_before_any_is_built(monkeypatch):
    """Small counts, so that a broken check costs a few worlds, not the machine."""
    monkeypatch.setattr(world_memory, "available_memory_bytes", lambda: 50 * 2**20)  # 50 MB
    with pytest.raises(ValueError, match="~37 MB per world of preset 'default'.*backend='analytic'"):
        ShapeBallVectorEnv(2, backend="pybullet")
    with pytest.raises(ValueError, match="~34 MB per world of preset 'fast'"):
        MultiBallVectorEnv(2, n_balls=2, backend="pybullet", config={"preset": "fast"})
    ShapeBallVectorEnv(64, backend="analytic").close()  # the analytic backend is not limited


def test_a_count_that_fits_is_built(monkeypatch):
    monkeypatch.setattr(
        world_memory, "available_memory_bytes", lambda: int(2.5 * 37 * world_memory.SAFETY_FACTOR * 2**20)
    )  # room for 2.5 worlds
    env = ShapeBallVectorEnv(2, backend="pybullet")
    env.reset(seed=0)
    env.close()
    with pytest.raises(ValueError, match="num_envs=3 PyBullet worlds need"):
        ShapeBallVectorEnv(3, backend="pybullet")


def test_the_hard_cap_refuses_more_worlds_whatever_the_memory(monkeypatch):
    monkeypatch.setattr(world_memory, "available_memory_bytes", lambda: None)  # nothing readable: no memory check
    with pytest.raises(ValueError, match="num_envs=3 PyBullet worlds exceeds max_pybullet_worlds=2"):
        ShapeBallVectorEnv(3, backend="pybullet", max_pybullet_worlds=2)
    with pytest.raises(ValueError, match=r"max_pybullet_worlds must be in \[1, inf\], got 0"):
        ShapeBallVectorEnv(1, backend="pybullet", max_pybullet_worlds=0)
    ShapeBallVectorEnv(2, backend="pybullet", max_pybullet_worlds=2).close()


def test_the_memory_probe_reads_the_tightest_limit(monkeypatch, tmp_path):
    assert world_memory.available_memory_bytes() > 0  # this machine's /proc/meminfo
    (tmp_path / "memory.max").write_text("1073741824\n")
    (tmp_path / "memory.current").write_text("268435456\n")
    assert world_memory._cgroup_available(tmp_path) == 768 * 2**20
    (tmp_path / "memory.max").write_text("max\n")
    assert world_memory._cgroup_available(tmp_path) is None
    monkeypatch.setattr(world_memory, "_system_available", lambda: 8 * 2**30)
    monkeypatch.setattr(world_memory, "_cgroup_available", lambda: 2 * 2**30)
    monkeypatch.setattr(world_memory, "_address_space_available", lambda: None)
    assert world_memory.available_memory_bytes() == 2 * 2**30
