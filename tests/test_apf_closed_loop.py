"""The APF (Table I) in closed loop on the default simulation, seeded. Figures in the README."""

import math

import gymnasium as gym
import numpy as np
import pytest

from baselines.apf import APFPolicy
from shapeball_env.fields import direction


def _run(env_id, seed=0, options=None, steps=None, config=None, **policy_kwargs):
    env = gym.make(env_id, config=config, **({"max_episode_steps": steps} if steps else {}))
    policy = APFPolicy.from_env(env, **policy_kwargs)
    obs, info = env.reset(seed=seed, options=options)
    infos = [info]
    done = False
    while not done:
        action, _ = policy.predict(obs)
        obs, _, terminated, truncated, info = env.step(action)
        infos.append(info)
        done = terminated or truncated
    env.close()
    return infos


def test_position_control_reaches_the_goal_and_stays_within_one_pixel():
    infos = _run("ShapeBall-v2", options={"start": (2, 8), "goal": (8, 2)})
    d = np.array([i["distance_to_goal"][0] for i in infos])
    assert not infos[-1]["balls_lost"][0]
    reached = np.flatnonzero(d < 0.5)
    assert len(reached), f"never within 0.5 pixel (closest {d.min():.2f})"
    assert reached[0] / 26 < 5.0
    assert d[reached[0] :].max() < 1.0
    assert infos[-1]["is_success"]


def test_position_control_from_random_starts():
    for seed in (1, 2):
        d = np.array([i["distance_to_goal"][0] for i in _run("ShapeBall-v2", seed=seed)])
        assert d[-26:].max() < 1.0, f"seed {seed}: not settled near the goal (last second max {d[-26:].max():.2f})"


@pytest.mark.parametrize("n_theta", range(5))
def test_uniform_field_direction_is_kept_off_axis_too(n_theta):
    infos = _run("ShapeBallVelocityField-v2", options={"speed": 4.0, "n_theta": n_theta})
    p = np.array([i["ball_positions"][0] for i in infos])
    v = np.array([i["ball_velocities"][0] for i in infos])
    travel = p[-1] - p[0]
    error = math.degrees(math.atan2(travel[1], travel[0])) - 22.5 * n_theta
    assert abs(error) < 10.0
    assert (v @ direction(n_theta)).max() > 0.55 * 4.0


@pytest.mark.xfail(
    strict=True,
    reason="Table I APF on the default physics peaks at 60-61 % of v = 4 pixel/s "
    "before the ball crosses the surface (README, 'Known gaps'): Eq. 7's push fades as (v - u)^2",
)
def test_uniform_field_reaches_ninety_percent_of_the_field_speed():
    infos = _run("ShapeBallVelocityField-v2", options={"speed": 4.0, "n_theta": 0})
    v = np.array([i["ball_velocities"][0, 0] for i in infos])
    assert v.max() >= 0.9 * 4.0


def test_limit_cycle_stays_in_band_and_orbits():
    """Band 2.5-3.5 pixel about (5, 5); tolerance 0.1 pixel (one camera pixel of the paper's rig is
    about 1.5 mm = 0.025 pixel; 0.1 pixel allows for the ball's rolling through the band edges)."""
    for seed in (1, 2):
        infos = _run("ShapeBallLimitCycle-v2", seed=seed)
        r = np.array([i["orbit_radius"][0] for i in infos])
        p = np.array([i["ball_positions"][0] for i in infos]) - 5.0
        turns = np.sum(np.diff(np.unwrap(np.arctan2(p[:, 1], p[:, 0])))) / (2 * math.pi)
        assert r.min() > 2.4 and r.max() < 3.6, f"seed {seed}: radius {r.min():.2f}-{r.max():.2f}"
        assert turns > 0.9, f"seed {seed}: only {turns:.2f} counter-clockwise orbits in 20 s"


def test_obstacle_task_reaches_the_goal_around_the_obstacle():
    """Random episodes with goals 1.5 pixel in from the edges (on goals within about 1.2 pixel of an
    edge the APF overshoots and loses the ball: 3 of 8 seeds with the default 1 pixel margin): the
    ball reaches the goal and never touches the obstacle (centres 2 radii = 0.67 pixel apart). The
    paper's 1 pixel clearance is not always kept (0.94 and 0.96 pixel in 2 of 6 seeds; see below)."""
    contact = 2 * 20.0 / 60.0
    for seed in (0, 1, 2):
        infos = _run("ShapeBallObstacle-v2", seed=seed, config={"task_params": {"margin": 1.5}})
        d = np.array([i["distance_to_goal"][0] for i in infos])
        clearance = min(i["obstacle_clearance"][0] for i in infos)
        assert d[-1] < 0.5 and clearance > contact + 0.2, f"seed {seed}: final {d[-1]:.2f}, clearance {clearance:.2f}"


@pytest.mark.xfail(
    strict=True,
    reason="on the paper's collinear layout (2, 8) -> (5, 5) -> (8, 2) the Table I repulsor "
    "(sigma_v = 0.5 pixel) brakes too late: the ball passes 0.81 pixel from the obstacle (contact at 0.67)",
)
def test_obstacle_paper_layout_keeps_one_pixel_clearance():
    infos = _run("ShapeBallObstacle-v2", options={"start": (2, 8), "goal": (8, 2)})
    assert min(i["obstacle_clearance"][0] for i in infos) >= 1.0


def test_policy_runs_under_sb3_evaluate_policy_on_a_vector_env():
    evaluation = pytest.importorskip("stable_baselines3.common.evaluation")
    from stable_baselines3.common.env_util import make_vec_env

    venv = make_vec_env("ShapeBall-v2", n_envs=2, seed=0, env_kwargs={})
    single = gym.make("ShapeBall-v2")
    policy = APFPolicy.from_env(single)
    mean, _ = evaluation.evaluate_policy(policy, venv, n_eval_episodes=2)
    zero_like = -float(np.linalg.norm([6, 6])) * 260
    assert mean > zero_like / 4, "the APF must do far better than standing still"
    venv.close(), single.close()


def test_policy_works_with_normalised_actions():
    from gymnasium.wrappers import RescaleAction

    env = RescaleAction(gym.make("ShapeBall-v2"), -1.0, 1.0)
    policy = APFPolicy.from_env(env)
    obs, _ = env.reset(seed=0, options={"start": (2, 8), "goal": (8, 2)})
    for _ in range(130):
        obs, _, term, _, info = env.step(policy.predict(obs)[0])
    assert info["distance_to_goal"][0] < 1.0
    env.close()


def test_policy_with_the_control_rate_velocity_filter_still_settles():
    infos = _run("ShapeBall-v2", options={"start": (2, 8), "goal": (8, 2)}, estimate_velocity=True)
    d = np.array([i["distance_to_goal"][0] for i in infos])
    assert d[-26:].max() < 1.0


def test_policy_gives_flat_heights_for_a_ball_off_the_surface_and_rejects_nan():
    env = gym.make("ShapeBall-v2")
    policy = APFPolicy.from_env(env)
    obs, _ = env.reset(seed=0)
    off = {k: v.copy() for k, v in obs.items()}
    off["observation"][:2] = [-1.0, 5.0]
    assert np.all(policy.predict(off)[0] == 0.0)
    bad = {k: v.copy() for k, v in obs.items()}
    bad["observation"][2] = np.nan
    with pytest.raises(ValueError, match="non-finite"):
        policy.predict(bad)
    env.close()
