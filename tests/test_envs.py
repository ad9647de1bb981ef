"""The single-ball Gymnasium envs: API conformance, validation, determinism, termination, rendering."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import shapeball_env
from shapeball_env.envs import ShapeBallEnv, ShapeBallGoalEnv

IDS = list(shapeball_env.ENV_IDS)


@pytest.mark.parametrize("env_id", IDS)
def test_gymnasium_check_env_passes(env_id):
    env = gym.make(env_id, render_mode="rgb_array")
    check_env(env.unwrapped)
    env.close()


@pytest.mark.parametrize("env_id", IDS)
def test_sb3_check_env_passes(env_id):
    sb3_checker = pytest.importorskip("stable_baselines3.common.env_checker")
    env = gym.make(env_id)
    with pytest.warns(UserWarning, match="symmetric and normalized Box action space"):
        sb3_checker.check_env(env.unwrapped)
    env.close()


def test_action_space_is_the_actuator_heights_in_mm():
    env = gym.make("ShapeBall-v2")
    assert env.action_space == gym.spaces.Box(0.0, 20.0, (10, 10), np.float32)
    assert env.metadata["render_fps"] == pytest.approx(26.0)
    env.close()


@pytest.mark.parametrize(
    "bad,match",
    [
        (np.zeros((10, 9)), r"shape \(10, 10\)"),
        (np.zeros(100), r"shape \(10, 10\)"),
        (np.full((10, 10), np.nan), "NaN"),
        (np.full((10, 10), np.inf), "inf"),
    ],
)
def test_bad_actions_are_rejected_with_a_message(bad, match):
    env = gym.make("ShapeBall-v2")
    env.reset(seed=0)
    with pytest.raises(ValueError, match=match):
        env.step(bad)
    env.close()


def test_out_of_range_heights_are_clipped_and_reported():
    env = gym.make("ShapeBall-v2")
    env.reset(seed=0)
    a = np.zeros((10, 10))
    a[0, 0], a[9, 9] = -5.0, 99.0
    _, _, _, _, info = env.step(a)
    assert info["action_clipped"] == 2
    _, _, _, _, info = env.step(np.zeros((10, 10)))
    assert info["action_clipped"] == 0
    env.close()


def test_info_holds_positions_velocities_heights_and_success():
    env = gym.make("ShapeBall-v2")
    _, info = env.reset(seed=0, options={"start": (2, 8), "goal": (8, 2)})
    np.testing.assert_allclose(info["ball_positions"], [[2, 8]], atol=1e-6)
    assert info["ball_velocities"].shape == (1, 2) and info["heights"].shape == (10, 10)
    assert info["is_success"] is False
    _, info = env.reset(seed=0, options={"start": (5, 5), "goal": (5.2, 5.0)})
    assert info["is_success"] is True
    env.close()


def _rollout(env, seed, steps, actions):
    obs, _ = env.reset(seed=seed)
    traj = [obs["observation"].copy()]
    for a in actions[:steps]:
        obs, r, term, trunc, info = env.step(a)
        traj.append(obs["observation"].copy())
        if term:
            break
    return np.array(traj)


def _actions(n, seed=7):
    rng = np.random.default_rng(seed)
    cx = np.arange(10) + 0.5
    out = []
    for k in range(n):  # a slowly wandering bump, so the ball moves but stays on the surface mostly
        c = 5 + 3 * np.array([np.cos(k / 20), np.sin(k / 17)]) + rng.normal(0, 0.1, 2)
        out.append(6.0 * np.exp(-((cx[:, None] - c[0]) ** 2 + (cx[None, :] - c[1]) ** 2) / 2))
    return out


def test_same_seed_gives_bit_identical_300_step_trajectories_and_other_seeds_differ():
    env = gym.make("ShapeBall-v2", config={"display": {"rim": True}}, max_episode_steps=1000)
    acts = _actions(300)
    a = _rollout(env, 3, 300, acts)
    b = _rollout(env, 3, 300, acts)
    c = _rollout(env, 4, 300, acts)
    env.close()
    assert len(a) == 301
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a[: len(c)], c[: len(a)])


def test_two_envs_stepped_alternately_match_each_run_alone():
    acts = _actions(120)
    alone = []
    for seed in (1, 2):
        env = gym.make("ShapeBall-v2", config={"display": {"rim": True}})
        alone.append(_rollout(env, seed, 120, acts))
        env.close()
    e1, e2 = (gym.make("ShapeBall-v2", config={"display": {"rim": True}}) for _ in range(2))
    t1, t2 = [e1.reset(seed=1)[0]["observation"]], [e2.reset(seed=2)[0]["observation"]]
    for a in acts:
        t1.append(e1.step(a)[0]["observation"])
        t2.append(e2.step(a)[0]["observation"])
    np.testing.assert_array_equal(np.array(t1), alone[0])
    np.testing.assert_array_equal(np.array(t2), alone[1])


def test_a_ball_leaving_the_surface_terminates_with_the_penalty():
    env = gym.make("ShapeBall-v2", config={"off_surface_penalty": 100.0})
    env.reset(seed=0, options={"start": (2.0, 5.0), "goal": (5, 5)})
    ramp = np.repeat(np.minimum(20.0, 8.0 * np.arange(10))[:, None], 10, axis=1)  # rises with x: rolls to x<0
    for _ in range(200):
        obs, r, term, trunc, info = env.step(ramp)
        if term:
            break
    assert term and info["balls_lost"][0] and info["ball_lost_now"]
    assert r < -100.0
    assert env.observation_space.contains(obs)
    env.close()


def test_a_rim_keeps_the_episode_going():
    env = gym.make("ShapeBall-v2", config={"display": {"rim": True}})
    env.reset(seed=0, options={"start": (2.0, 5.0), "goal": (5, 5)})
    ramp = np.repeat(np.minimum(20.0, 8.0 * np.arange(10))[:, None], 10, axis=1)
    for _ in range(100):
        _, _, term, _, _ = env.step(ramp)
        assert not term
    env.close()


def test_compute_reward_is_vectorised_for_her():
    env = gym.make("ShapeBall-v2")
    obs, info = env.reset(seed=0)
    obs, r, *_, info = env.step(np.zeros((10, 10)))
    base = env.unwrapped
    assert r == base.compute_reward(obs["achieved_goal"], obs["desired_goal"], info)
    ag = np.array([[1.0, 1.0], [5.0, 5.0], [5.0, 5.3]])
    dg = np.array([[4.0, 5.0], [5.0, 5.0], [5.0, 5.0]])
    infos = np.array([{"ball_lost_now": False}, {"ball_lost_now": True}, {"ball_lost_now": False}])
    np.testing.assert_allclose(base.compute_reward(ag, dg, infos), [-5.0, -1000.0, -0.3])
    sparse = gym.make("ShapeBall-v2", config={"task_params": {"reward_type": "sparse"}}).unwrapped
    np.testing.assert_allclose(sparse.compute_reward(ag, dg, infos), [-1.0, -1000.0, 0.0])
    env.close()


def test_observation_layout_matches_the_docs():
    env = gym.make("ShapeBallObstacle-v2")
    obs, info = env.reset(seed=0, options={"start": (2, 8), "goal": (8, 2)})
    v = obs["observation"]
    np.testing.assert_allclose(v[0:2], [2, 8], atol=1e-5)
    np.testing.assert_allclose(v[2:4], [0, 0], atol=1e-3)
    np.testing.assert_allclose(v[4:6], [5, 5])  # the obstacle
    assert v.shape == (4 + 2 + 100,)
    np.testing.assert_allclose(obs["desired_goal"], [8, 2])
    env.close()
    field = gym.make("ShapeBallVelocityField-v2", config={"observe_heights": False})
    obs, _ = field.reset(seed=0, options={"speed": 4.0, "n_theta": 2})
    np.testing.assert_allclose(obs[4:6], 4.0 * np.array([np.cos(np.pi / 4), np.sin(np.pi / 4)]), atol=1e-6)
    assert obs.shape == (6,)
    field.close()


def test_random_starts_and_goals_are_on_the_surface_and_apart():
    env = gym.make("ShapeBall-v2")
    for seed in range(20):
        _, info = env.reset(seed=seed)
        start, goal = info["ball_positions"][0], info["goals"][0]
        assert np.all((start >= 1) & (start <= 9)) and np.all((goal >= 1) & (goal <= 9))
        assert np.linalg.norm(start - goal) >= 3.0
    env.close()


@pytest.mark.parametrize(
    "config,match",
    [
        ({"preset": "ultra"}, "unknown preset"),
        ({"display": {"pitch_mm": -1}}, "pitch_mm"),
        ({"display": {"physics_hz": 1000}}, "whole number of substeps"),
        ({"display": {"no_such_field": 1}}, "unknown SimConfig field"),
        ({"sensing": {"noise_px": -1}}, "noise_px"),
        ({"task_params": {"reward_type": "shaped"}}, "reward_type"),
        ({"bogus": 1}, "unknown EnvConfig field"),
    ],
)
def test_invalid_config_fails_at_construction(config, match):
    with pytest.raises(ValueError, match=match):
        gym.make("ShapeBall-v2", config=config)


def test_goal_and_field_tasks_use_the_matching_class():
    with pytest.raises(ValueError, match="ShapeBallGoalEnv"):
        ShapeBallEnv("position")
    with pytest.raises(ValueError, match="ShapeBallEnv"):
        ShapeBallGoalEnv("limit_cycle")


def test_rgb_array_render_shows_the_ball_in_its_colour():
    env = gym.make("ShapeBall-v2", render_mode="rgb_array")
    env.reset(seed=0, options={"start": (2, 8), "goal": (8, 2)})
    img = env.render()
    assert img.dtype == np.uint8 and img.shape == (480, 480, 3)
    # ball at x=2, y=8 pixel -> image column 2*48, row (10-8)*48; orange (255, 140, 0)
    np.testing.assert_array_equal(img[2 * 48, 2 * 48], [255, 140, 0])
    assert not np.array_equal(img[2 * 48, 8 * 48], [255, 140, 0])
    env.close()


def test_record_video_wrapper_writes_a_video(tmp_path):
    pytest.importorskip("moviepy")
    from gymnasium.wrappers import RecordVideo

    env = RecordVideo(
        gym.make("ShapeBall-v2", render_mode="rgb_array", max_episode_steps=10),
        str(tmp_path),
        episode_trigger=lambda e: True,
        disable_logger=True,
    )
    env.reset(seed=0)
    done = False
    while not done:
        _, _, term, trunc, _ = env.step(np.zeros((10, 10)))
        done = term or trunc
    env.close()
    videos = list(tmp_path.glob("*.mp4"))
    assert videos and videos[0].stat().st_size > 1000


def test_rescale_action_wrapper_maps_minus_one_to_one_onto_the_height_range():
    from gymnasium.wrappers import RescaleAction

    env = RescaleAction(gym.make("ShapeBall-v2"), -1.0, 1.0)
    env.reset(seed=0)
    a = -np.ones((10, 10), dtype=np.float32)
    a[4, 4] = 1.0
    *_, info = env.step(a)
    *_, info = env.step(a)
    assert info["heights"][4, 4] > 15.0 and info["heights"][0, 0] == 0.0
    env.close()


def test_sensing_noise_and_the_velocity_filter_change_what_is_observed():
    clean = gym.make("ShapeBall-v2")
    noisy = gym.make("ShapeBall-v2", config={"sensing": {"noise_px": 0.05, "velocity_filter": True}})
    o1, _ = clean.reset(seed=0, options={"start": (5, 5), "goal": (8, 8)})
    o2, _ = noisy.reset(seed=0, options={"start": (5, 5), "goal": (8, 8)})
    for _ in range(3):
        o1, *_ = clean.step(np.zeros((10, 10)))
        o2, *_ = noisy.step(np.zeros((10, 10)))
    assert np.all(np.abs(o1["observation"][:4] - [5, 5, 0, 0]) < 1e-3)
    err = np.abs(o2["observation"][:2] - 5)
    assert 0 < err.max() < 0.3
    assert np.abs(o2["observation"][2:4]).max() > 0.05  # filtered noise shows up as velocity
    *_, info = noisy.step(np.zeros((10, 10)))
    np.testing.assert_allclose(info["true_ball_positions"], [[5, 5]], atol=1e-3)  # the truth beside the estimate
    clean.close(), noisy.close()


@pytest.mark.parametrize("env_id", ["ShapeBall-v2", "ShapeBallVelocityField-v2", "ShapeBallFormation-v2"])
def test_the_analytic_backend_gives_the_same_env_that_passes_the_env_checker(env_id):
    from shapeball_env.analytic import AnalyticDisplay

    env = gym.make(env_id, config={"backend": "analytic", "analytic": {"backend": "numpy"}})
    assert isinstance(env.unwrapped.display, AnalyticDisplay)
    reference = gym.make(env_id)
    assert env.observation_space == reference.observation_space and env.action_space == reference.action_space
    reference.close()
    check_env(env.unwrapped, skip_render_check=True)
    env.close()


def test_the_apf_reaches_the_goal_on_the_analytic_backend_as_on_pybullet():
    from baselines.apf import APFPolicy

    finals = {}
    for backend in ("pybullet", "analytic"):
        env = gym.make("ShapeBall-v2", config={"backend": backend})
        policy = APFPolicy.from_env(env)
        obs, _ = env.reset(seed=0, options={"start": (2, 8), "goal": (8, 2)})
        for _ in range(130):
            obs, _, _, _, info = env.step(policy.predict(obs)[0])
        finals[backend] = info["ball_positions"][0]
        env.close()
    assert np.linalg.norm(finals["analytic"] - [8, 2]) < 0.5
    assert np.linalg.norm(finals["analytic"] - finals["pybullet"]) < 0.2


def test_an_unknown_backend_is_refused_naming_the_choices():
    with pytest.raises(ValueError, match="backend must be one of"):
        gym.make("ShapeBall-v2", config={"backend": "mujoco"})
