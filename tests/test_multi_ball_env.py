"""The centralised multi-ball Gymnasium env and the formation task."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import shapeball_env  # noqa: F401  (registers the ids)
from shapeball_env import ENV_IDS
from shapeball_env.config import BALL_COLOURS, display_config
from shapeball_env.envs.episode import ball_specs
from shapeball_env.envs.multi_ball import MultiBallEnv
from shapeball_env.sim.sim_display import SimDisplay
from shapeball_env.tasks import make_task
from shapeball_env.tasks.formation import FORMATION_SIDE_PX, equilateral_side, side_lengths, triangle_area

FAST = {"preset": "fast"}
MULTI_IDS = [i for i, (entry, _, _) in ENV_IDS.items() if entry.endswith("multi_ball:MultiBallEnv")]


def test_multi_ids_registered():
    assert set(MULTI_IDS) >= {"ShapeBallMulti-v2", "ShapeBallMultiObstacle-v2", "ShapeBallFormation-v2"}


@pytest.mark.parametrize("env_id", MULTI_IDS)
def test_check_env(env_id):
    env = gym.make(env_id, config=FAST)
    check_env(env.unwrapped, skip_render_check=True)
    env.close()


def test_observation_layout_matches_state():
    env = MultiBallEnv("obstacle", n_balls=2, config=FAST)
    obs, info = env.reset(seed=3)
    pos, vel, goals = info["ball_positions"][:2], info["ball_velocities"][:2], info["goals"]
    n = 2
    balls = obs[: 4 * n].reshape(n, 4)
    np.testing.assert_allclose(balls[:, :2], pos, atol=1e-5)
    np.testing.assert_allclose(balls[:, 2:], vel, atol=1e-5)
    np.testing.assert_allclose(obs[4 * n : 6 * n].reshape(n, 2), goals, atol=1e-5)
    np.testing.assert_allclose(obs[6 * n : 6 * n + 2], [5.0, 5.0])  # the static obstacle
    assert obs.shape == (6 * n + 2 + 100,)
    np.testing.assert_array_equal(env.state(), obs)
    env.close()


def test_reward_is_mean_of_ball_rewards_and_loss_terminates():
    env = MultiBallEnv("position", n_balls=2, config=FAST)
    env.reset(seed=0, options={"start": [[0.4, 5.0], [5.0, 5.0]], "goal": [[8.0, 8.0], [2.0, 2.0]]})
    heights = np.zeros((10, 10), np.float32)
    heights[1, :] = 20.0  # a wall just inside ball 0: it rolls off the x = 0 edge
    for _ in range(80):
        obs, reward, terminated, truncated, info = env.step(heights)
        assert reward == pytest.approx(info["reward_per_ball"].mean())
        if terminated:
            break
    assert terminated and info["balls_lost"][0] and not info["balls_lost"][1]
    assert info["balls_lost_now"].tolist() == [True, False]
    assert info["reward_per_ball"][0] == pytest.approx(-info["distance_to_goal"][0] - env.config.off_surface_penalty)
    env.close()


def test_collision_penalty_between_balls():
    env = MultiBallEnv("position", n_balls=2, config=FAST, ball_clearance_px=1.0, ball_collision_penalty=5.0)
    env.reset(seed=0, options={"start": [[5.0, 5.0], [5.0, 5.8]], "goal": [[8.0, 8.0], [2.0, 2.0]]})
    _, _, _, _, info = env.step(np.zeros((10, 10)))
    assert info["ball_clearance"][0] < 1.0
    np.testing.assert_allclose(info["reward_per_ball"], -info["distance_to_goal"] - 5.0)
    env.close()


def test_display_argument_plugs_in_a_backend():
    cfg = display_config("fast")
    display = SimDisplay(cfg, ball_specs(2, 1))
    env = MultiBallEnv("obstacle", config=FAST, display=display)
    assert env.display is display and env.n_balls == 2  # counted from the display's non-static balls
    env.reset(seed=0)
    env.step(np.full((10, 10), 3.0))
    np.testing.assert_allclose(display.heights_mm().mean(), 3.0, rtol=0.5)
    with pytest.raises(ValueError, match="display has 3 balls, task needs 4"):
        MultiBallEnv("obstacle", n_balls=3, config=FAST, display=SimDisplay(cfg, ball_specs(2, 1)))
    env.close()


def test_bad_action_and_render_colours():
    env = MultiBallEnv("position", n_balls=3, config={**FAST, "render_scale": 8}, render_mode="rgb_array")
    env.reset(seed=1)
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros((10, 9)))
    with pytest.raises(ValueError, match="NaN"):
        env.step(np.full((10, 10), np.nan))
    img = env.render()
    assert img.shape == (80, 80, 3) and img.dtype == np.uint8
    colours = {tuple(c) for c in img.reshape(-1, 3)}
    for name in ("orange", "blue", "green"):
        assert BALL_COLOURS[name] in colours
    env.close()


# -- formation task ------------------------------------------------------------------------------
def test_equilateral_side_is_the_table_ii_value():
    assert FORMATION_SIDE_PX == pytest.approx(4.12, abs=0.01)
    assert equilateral_side(1.5, 150.0, 1.96) ** 2 * np.sqrt(3) / 4 == pytest.approx(7.36, abs=0.01)
    with pytest.raises(ValueError):
        equilateral_side(1.5, 1.0, 1.96)


def test_formation_geometry_rewards_and_success():
    task = make_task("formation", n_agents=3)
    s = task.target_side_px
    tri = np.array([[0.0, 0.0], [s, 0.0], [s / 2, s * np.sqrt(3) / 2]]) + 3.0
    np.testing.assert_allclose(side_lengths(tri), [s, s, s])
    assert triangle_area(tri) == pytest.approx(np.sqrt(3) / 4 * s * s)
    np.testing.assert_allclose(task.reward({}, tri[None], np.zeros((1, 3, 2))), 0.0, atol=1e-12)
    assert task.success({}, tri[None], None).all()
    bent = tri.copy()
    bent[2] += [0.0, 1.0]  # only sides 1 (ball 1-2) and 2 (ball 2-0) change
    e = task.side_errors(bent)
    assert e[0] == pytest.approx(0.0) and e[1] > 0.5 and e[2] > 0.5
    both = np.stack([tri, bent])  # a batch of two worlds: each scored on its own
    reward = task.reward({}, both, None)
    np.testing.assert_allclose(reward[0], 0.0, atol=1e-12)
    np.testing.assert_allclose(reward[1], [-(e[0] + e[2]) / 2, -(e[0] + e[1]) / 2, -(e[1] + e[2]) / 2])
    assert reward[1].mean() == pytest.approx(-e.mean())  # shared = mean of individual
    assert task.success({}, both, None).tolist() == [[True] * 3, [False] * 3]
    m = task.metrics({}, both, None)
    assert m["side_error"][1] == pytest.approx(e.max()) and m["triangle_area"][1] > 0


def test_formation_starts_near_three_corners():
    task = make_task("formation", n_agents=3)
    corners = task.corners()
    for seed in range(5):
        start, _ = task.draw(np.random.default_rng(seed))
        d = np.linalg.norm(start[:, None] - corners[None], axis=-1)
        assert len(set(d.argmin(axis=1))) == 3 and d.min(axis=1).max() <= task.jitter_px * np.sqrt(2)
    with pytest.raises(ValueError, match="exactly 3"):
        make_task("formation", n_agents=2)


def test_formation_env_info():
    env = gym.make("ShapeBallFormation-v2", config=FAST)
    _, info = env.reset(seed=0)
    assert info["side_lengths"].shape == (3,) and info["triangle_area"] > 10.0  # corners: a big triangle
    assert not info["is_success"]
    env.close()
