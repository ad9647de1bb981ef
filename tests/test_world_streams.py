"""Batched episode draws: one SplitMix64 stream per world, no per-world loop, the same episodes
whatever the batch size, and the task's constraints held on every drawn world."""

import gymnasium as gym
import numpy as np
import pytest

import shapeball_env  # noqa: F401  (registers the envs)
from shapeball_env.tasks import make_task
from shapeball_env.tasks.base import Task
from shapeball_env.world_streams import WorldStreams, _mix


def test_splitmix64_known_answer():
    # SplitMix64 from state 0: the first outputs of the reference C implementation
    state = np.array([0x9E3779B97F4A7C15, (2 * 0x9E3779B97F4A7C15) % 2**64], dtype=np.uint64)
    assert [hex(int(z)) for z in _mix(state)] == ["0xe220a8397b1dcdaf", "0x6e789e6aa1b965f4"]


def test_a_worlds_numbers_do_not_depend_on_who_draws_with_it():
    rngs = [np.random.default_rng(s) for s in range(5)]
    together, alone = WorldStreams(5), WorldStreams(5)
    together.seed(range(5), rngs)
    alone.seed(range(5), [np.random.default_rng(s) for s in range(5)])
    a = together.random(np.arange(5), 100)
    b = np.concatenate([alone.random(np.array([w]), 60) for w in (3, 1, 0, 4, 2)])[[2, 1, 4, 0, 3]]
    b = np.concatenate([b, np.concatenate([alone.random(np.array([w]), 40) for w in range(5)])], axis=1)
    assert np.array_equal(a, b)
    assert a.min() >= 0 and a.max() < 1 and abs(a.mean() - 0.5) < 0.03 and len(np.unique(a)) == a.size


def _starts(num_envs, seed, steps=36):
    """World 0's start positions over ``steps`` flat steps of 5-step episodes (autoresets), the other
    worlds also reset on their own (a partial reset every 7 steps)."""
    vec = gym.make_vec(
        "ShapeBall-v2", num_envs=num_envs, vectorization_mode="vector_entry_point", max_episode_steps=5,
        config={"backend": "analytic"},
    )  # fmt: skip
    _, info = vec.reset(seed=seed)
    starts, ended = [info["ball_positions"][0, 0].copy()], False
    for t in range(steps):
        _, _, _, trunc, info = vec.step(np.zeros((num_envs, 10, 10), np.float32))
        if ended:  # world 0 restarted at this step (next-step autoreset)
            starts.append(info["ball_positions"][0, 0].copy())
        ended = bool(trunc[0])
        if t % 7 == 6 and num_envs > 1:
            mask = np.zeros(num_envs, bool)
            mask[1:] = True
            vec.reset(options={"reset_mask": mask})
    vec.close()
    return np.array(starts)


def test_a_vector_world_draws_its_episodes_whatever_the_batch_size():
    one, many = _starts(1, 11), _starts(16, 11)
    assert len(one) == 7 and len(np.unique(one, axis=0)) == 7  # a fresh draw each episode
    assert np.array_equal(one, many)


def test_batched_draws_call_no_per_world_draw(monkeypatch):
    vec = gym.make_vec("ShapeBallMultiObstacle-v2", num_envs=512, vectorization_mode="vector_entry_point")

    def refuse(*args, **kwargs):
        raise AssertionError("a built-in task drew one world at a time")

    monkeypatch.setattr(Task, "draw", refuse)
    _, info = vec.reset(seed=0)
    assert info["ball_positions"].shape == (512, 3, 2)  # two balls and the obstacle


@pytest.mark.parametrize(
    "task, kwargs",
    [
        ("position", {"n_agents": 3, "obstacles": [(5, 5)], "obstacle_gap": 1.5}),
        ("velocity_field", {"n_agents": 2}),
        ("limit_cycle", {}),
        ("formation", {"n_agents": 3}),
    ],
)
def test_every_drawn_world_keeps_the_tasks_constraints(task, kwargs):
    t = make_task(task, **kwargs)
    streams = WorldStreams(4000)
    streams.seed(range(4000), [np.random.default_rng([7, w]) for w in range(4000)])
    starts, params = t.draw_batch(streams.draw(np.arange(4000)))
    assert starts.shape == (4000, t.n_agents, 2) and np.all(np.isfinite(starts))
    for key, shape in t.episode_shapes().items():
        assert params[key].shape == (4000, *shape)
    if task == "position":
        goals = params["goals"]
        m = t.margin
        for pts in (starts, goals):
            assert np.all(pts >= m) and np.all(pts[..., 0] <= t.rows - m) and np.all(pts[..., 1] <= t.cols - m)
        allpts = np.concatenate([starts, goals, np.broadcast_to(t.obstacles, (4000, 1, 2))], axis=1)
        gaps = np.linalg.norm(allpts[:, :, None] - allpts[:, None], axis=-1) + np.eye(7) * 99
        assert gaps[:, :3, :3].min() >= t.obstacle_gap and gaps[:, :3, 6].min() >= t.obstacle_gap
        assert gaps[:, 3:6, :6].min() >= 1.5
        assert np.linalg.norm(goals - starts, axis=-1).min() >= t.min_start_goal_distance
        # uniform over the allowed area: the mean start lies near the centre, the spread fills it
        assert np.allclose(starts[:, 0].mean(axis=0), [5, 5], atol=0.15) and starts[:, 0].std(axis=0).min() > 2
    if task == "velocity_field":
        angle = np.arctan2(params["direction"][:, 1], params["direction"][:, 0])
        assert abs(np.cos(angle).mean()) < 0.05 and abs(np.sin(angle).mean()) < 0.05
        lo, hi = t.speed_range
        assert params["speed"].min() >= lo and params["speed"].max() <= hi
    if task == "limit_cycle":
        r = np.linalg.norm(starts - t.centre, axis=-1)
        assert r.min() >= t.r_inner and r.max() <= t.r_outer
    if task == "formation":
        corners = t.corners()
        nearest = np.linalg.norm(starts[:, :, None] - corners[None, None], axis=-1).argmin(axis=-1)
        assert all(len(set(row)) == 3 for row in nearest[:200])  # three distinct corners each
        counts = np.bincount(nearest[:, 0], minlength=4) / 4000
        assert np.all(np.abs(counts - 0.25) < 0.04)


def test_a_seeded_reset_repeats_its_episodes_and_the_single_draw_is_the_batched_one():
    t = make_task("position")
    a, pa = t.draw(np.random.default_rng(3))
    b, pb = t.draw(np.random.default_rng(3))
    assert np.array_equal(a, b) and np.array_equal(pa["goals"], pb["goals"])
    env = gym.make("ShapeBall-v2", config={"backend": "analytic"})
    first = env.reset(seed=5)[1]["ball_positions"]
    second = env.reset()[1]["ball_positions"]
    again = env.reset(seed=5)[1]["ball_positions"]
    assert np.array_equal(first, again) and not np.array_equal(first, second)
    env.unwrapped.np_random = np.random.default_rng(123)  # a replaced generator keys the stream anew
    replaced = env.reset()[1]["ball_positions"]
    env.unwrapped.np_random = np.random.default_rng(123)
    assert np.array_equal(replaced, env.reset()[1]["ball_positions"])
