"""Copies and pickles of PyBullet envs step exactly like the original (the analytic backend's copy
is plain Python state already)."""

import copy
import multiprocessing
import pickle

import gymnasium as gym
import numpy as np
import pytest

from shapeball_env.config import display_config
from shapeball_env.display import BallSpec
from shapeball_env.envs.parallel import parallel_env
from shapeball_env.sim.sim_display import SimDisplay

FAST = {"preset": "fast"}
SLOPE = np.tile(np.linspace(12.0, 0.0, 10)[:, None], (1, 10)).astype(np.float32)  # mm, falling towards x = 10


def _rollout(env, actions):
    """(T, n, 2) ball positions (pixel) and (T,) rewards of a Gymnasium env stepping ``actions``."""
    positions, rewards = [], []
    for a in actions:
        _, r, _, _, info = env.step(a)
        positions.append(info["ball_positions"])
        rewards.append(r)
    return np.array(positions), np.array(rewards)


def test_a_deep_copy_mid_episode_rolls_on_exactly_like_the_original():
    env = gym.make("ShapeBall-v2", config=FAST)
    reference = gym.make("ShapeBall-v2", config=FAST)
    for e in (env, reference):
        e.reset(seed=5, options={"start": [[3.0, 5.0]], "goal": [[8.0, 8.0]]})
        _rollout(e, [SLOPE] * 5)
    twin = copy.deepcopy(env)
    start = twin.unwrapped.core.positions.copy()
    actions = [SLOPE] * 20
    pos, rew = _rollout(env, actions)
    twin_pos, twin_rew = _rollout(twin, actions)
    ref_pos, _ = _rollout(reference, actions)
    assert pos[-1, 0, 0] > start[0, 0, 0] + 0.5  # the ball rolled down the slope, in the copy too
    np.testing.assert_array_equal(twin_pos, pos)
    np.testing.assert_array_equal(twin_rew, rew)
    np.testing.assert_array_equal(ref_pos, pos)  # copying left the original as it was
    assert twin.unwrapped.display.client_id != env.unwrapped.display.client_id
    twin.close()
    env.step(SLOPE)  # closing the copy freed its own client only


def test_a_copied_display_replays_its_draws_gains_noise_latency_and_set_heights():
    cfg = display_config("fast", gain_spread=0.1, actuator_delay_s=0.08)
    display = SimDisplay(cfg, [BallSpec("orange"), BallSpec("blue")], None)
    display.reset(np.array([[3.0, 3.0], [6.0, 6.5]]))  # no seed: fresh entropy, which the copy must share
    display.set_actual_heights_mm(np.full((10, 10), 4.0))
    for _ in range(4):
        display.command(SLOPE)
        display.advance()
    display.command(SLOPE[::-1])  # pending, not yet advanced
    twin = copy.deepcopy(display)
    for d in (display, twin):
        for _ in range(10):
            d.advance()
    np.testing.assert_array_equal(twin.state().positions, display.state().positions)
    np.testing.assert_array_equal(twin.heights_mm(), display.heights_mm())
    assert twin.time_s == display.time_s


def test_a_copy_of_the_pettingzoo_env_goes_on_with_its_agents():
    env = parallel_env(n_balls=3, config=FAST, max_cycles=30)
    env.reset(seed=2)
    for _ in range(3):
        env.step({a: SLOPE for a in env.agents})
    twin = copy.deepcopy(env)
    for _ in range(10):
        obs, rew, *_ = env.step({a: SLOPE for a in env.agents})
        twin_obs, twin_rew, *_ = twin.step({a: SLOPE for a in twin.agents})
        assert twin_rew == rew
        for a in obs:
            np.testing.assert_array_equal(twin_obs[a], obs[a])


def test_a_closed_env_copies_as_closed():
    env = gym.make("ShapeBall-v2", config=FAST)
    env.reset(seed=0)
    env.close()
    twin = pickle.loads(pickle.dumps(env))
    assert twin.unwrapped.core.closed
    with pytest.raises(RuntimeError, match="closed"):
        twin.step(SLOPE)
    twin.reset(seed=0)  # it opens again as the original would
    twin.step(SLOPE)
    twin.close()


def _steps_in_another_process(pickled_env: bytes, n_steps: int) -> np.ndarray:
    env = pickle.loads(pickled_env)
    return _rollout(env, [SLOPE] * n_steps)[0]


def test_a_pickled_env_steps_like_the_original_in_a_spawned_process():
    env = gym.make("ShapeBall-v2", config=FAST)
    env.reset(seed=7, options={"start": [[3.0, 5.0]], "goal": [[8.0, 8.0]]})
    _rollout(env, [SLOPE] * 5)
    data = pickle.dumps(env)
    with multiprocessing.get_context("spawn").Pool(1) as pool:
        there = pool.apply(_steps_in_another_process, (data, 20))
    here, _ = _rollout(env, [SLOPE] * 20)
    np.testing.assert_array_equal(there, here)


def test_a_display_run_too_long_to_replay_refuses_a_copy_until_its_next_reset(monkeypatch):
    from shapeball_env.sim import sim_display

    monkeypatch.setattr(sim_display, "MAX_LOGGED_COMMANDS", 3)
    display = SimDisplay(display_config("fast"), [BallSpec("orange")])
    for k in range(5):
        display.command(np.full((10, 10), float(k)))
        display.advance()
    with pytest.raises(RuntimeError, match=r"more than 3 different commands .* reset\(\) it before copying"):
        copy.deepcopy(display)
    display.reset(np.array([[5.0, 5.0]]), seed=0)
    for _ in range(10):  # repeats count once
        display.command(SLOPE)
        display.advance()
    twin = copy.deepcopy(display)
    np.testing.assert_array_equal(twin.state().positions, display.state().positions)
