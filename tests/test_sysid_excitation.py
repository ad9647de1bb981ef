"""The sysid excitation ``apf-coast``: the APF launches the ball, then the skin goes flat and the ball
coasts, decelerated by the losses alone (models.rolling_losses: (3/5) g b / r + c u)."""

import math

import gymnasium as gym
import numpy as np
import pytest

import shapeball_env  # noqa: F401
from shapeball_env import units
from shapeball_env.evaluation import evaluate, load_policy
from shapeball_env.sysid.excitation import LaunchThenCoast

T = 1 / 26
B_MM, C_PER_S = 0.1, 0.3  # rolling resistance, damping


def _coast(launch: str = "apf-coast:0.5", speed: float = 8.0):
    config = {
        "backend": "analytic",
        "display": {"dissipation": {"rolling_resistance_mm": B_MM, "damping_per_s": C_PER_S}},
    }
    env = gym.make("ShapeBallVelocityField-v2", config=config)
    try:
        run = evaluate(launch, env, 1, 17, options={"speed": speed}, progress=False)
    finally:
        env.close()
    return run.trajectories[launch][0]


def test_the_skin_goes_flat_after_the_launch_and_the_ball_decelerates_by_the_losses_alone():
    traj = _coast()
    launch = round(0.5 / T)
    assert np.abs(traj.commands_mm[:launch]).max() > 1.0  # the APF pushed
    assert np.all(traj.commands_mm[launch:] == 0.0)
    assert np.abs(traj.heights_mm[launch + 20 :]).max() < 1e-3  # the actuators followed to flat
    # On the flat skin: du/dt = -(k + c u), k = (3/5) g b / r, so u(t) = (u0 + k/c) exp(-c t) - k/c.
    pitch = traj.meta.get("pitch_mm", 60.0)
    k = units.m_to_px(0.6 * 9.81 * B_MM / 20.0, pitch)  # pixel/s^2, ball radius 20 mm
    i0, i1 = launch + 20, launch + 46  # one second on the flat skin
    speed = np.linalg.norm(traj.velocities[:, 0], axis=-1)
    assert speed[i0] > 1.0  # still rolling
    t = (i1 - i0) * T
    expected = (speed[i0] + k / C_PER_S) * math.exp(-C_PER_S * t) - k / C_PER_S
    assert speed[i1] == pytest.approx(expected, rel=0.02)
    assert speed[i1] < speed[i0] - 0.5 * (k + C_PER_S * speed[i1]) * t  # it did slow down


def test_the_launch_time_is_the_spec_argument_and_each_episode_restarts_it():
    env = gym.make("ShapeBallVelocityField-v2", config={"backend": "analytic"})
    try:
        policy = load_policy("apf-coast:0.2", env)
        assert isinstance(policy, LaunchThenCoast) and policy.launch_steps == round(0.2 / T)
        for _ in range(2):  # the second episode launches again
            obs, _ = env.reset(seed=3, options={"speed": 5.0})
            actions = []
            for i in range(8):
                a, _ = policy.predict(obs, episode_start=np.array([i == 0]))
                actions.append(a)
                obs, *_ = env.step(a)
            assert np.abs(actions[0]).max() > 0 and all(np.all(a == 0) for a in actions[policy.launch_steps :])
        with pytest.raises(ValueError, match="launch time in seconds"):
            load_policy("apf-coast:soon", env)
    finally:
        env.close()
    with pytest.raises(ValueError, match="launch_s"):
        LaunchThenCoast(None, -1.0, T, np.zeros((10, 10)))
