"""End to end: device emulator (pty + MJPEG camera) + hardware env + APF.

One test runs the emulator in real time (its physics on the wall clock, as a real display would
be); the others in lock-step (the host's commands drive the simulation, the host reads the frames
each command produced), so that a loaded machine cannot make them miss their goals.

The automatic reset drives the ball from where the emulator placed it to the task's start, then
the APF brings it to the goal; the ball *in the emulator's simulation* must end at the goal, the
emulator must never have received an out-of-limit command, and the surface must end flat.
"""

import time

import gymnasium as gym
import numpy as np
import pytest

import shapeball_env  # noqa: F401  (registers the ids)
from baselines.apf.multi_policy import CentralAPFPolicy
from baselines.apf.policy import APFPolicy


def _flat(emu):
    """The device commands 0 mm everywhere, and (in real time, where the skin goes on moving) its skin
    has followed; a lock-step skin stays where the last command's period left it."""
    s = emu.status()
    return max(map(max, s["command_mm"])) == 0 and (s["lockstep"] or s["max_height_mm_now"] < 0.1)


def _run(env, policy, max_steps, hold_steps=13):
    """Run until success, then hold the goal for ``hold_steps`` more (0.5 s); the last info and
    whether success was reached."""
    obs, info = env.reset(seed=0)
    reached, left = False, hold_steps
    for _ in range(max_steps):
        obs, _, terminated, truncated, info = env.step(policy.predict(obs)[0])
        reached |= info["is_success"]
        left -= reached
        if terminated or truncated or left < 0:
            break
    return info, reached


@pytest.mark.realtime
def test_single_ball_position_control_reaches_goal_in_real_time(make_emulator, emulator_host_config, wait_until):
    emu = make_emulator(start_px=[[4.5, 5.5]], noise_std=2.0, k1=-0.1)
    start, goal = [3.5, 6.5], [6.5, 3.5]
    env = gym.make(
        "ShapeBallHardware-v0",
        hardware=emulator_host_config(emu),
        config={"task_params": {"start": [start], "goal": [goal]}},
    )
    try:
        sim = gym.make("ShapeBall-v2")
        assert env.observation_space == sim.observation_space and env.action_space == sim.action_space
        sim.close()
        obs, info = env.reset(seed=0)
        assert np.linalg.norm(obs["achieved_goal"] - start) < 0.5  # the automatic reset brought it there
        assert np.linalg.norm(np.array(emu.status()["ball_positions"][0]) - start) < 0.55
        t = time.monotonic()
        info, reached = _run(env, APFPolicy.from_env(env), 150)
        elapsed = time.monotonic() - t
        hw = info["hardware"]
        assert reached, info["distance_to_goal"]
        true = np.array(emu.status()["ball_positions"][0])
        # the simulated ball is there, not just the estimate: held within 1 pixel (the position task's
        # criterion; the lightly damped ball still swings 0.5 s after first reaching) and tracked closely
        assert np.linalg.norm(true - goal) < 1.0, true
        assert np.linalg.norm(true - info["ball_positions"][0]) < 0.25, (true, info["ball_positions"][0])
        assert elapsed >= 0.9 * hw["steps"] / 26.0  # paced in real time
        assert {"deadline_misses", "round_trip_s", "device_faults", "camera_fps"} <= set(hw)
        assert hw["device_faults"] == [] and hw["device_violations"] == 0
    finally:
        env.close()
    s = emu.status()
    assert s["violations"] == 0 and s["max_received_mm"] <= 20.0 and s["max_step_received_mm"] <= 8.0 + 1e-9
    assert wait_until(lambda: _flat(emu), 1.0)


def test_two_balls_reach_their_goals(make_emulator, emulator_host_config, wait_until):
    emu = make_emulator(n_balls=2, start_px=[[3.0, 6.0], [7.0, 6.0]], lockstep=True)
    goals = [[3.5, 3.5], [6.5, 3.5]]
    env = gym.make(
        "ShapeBallHardwareMulti-v0",
        hardware=emulator_host_config(emu),
        config={"task_params": {"start": [[3.0, 7.0], [7.0, 7.0]], "goal": goals}},
    )
    try:
        info, reached = _run(env, CentralAPFPolicy.from_env(env), 160)
        assert reached, info["distance_to_goal"]
        true = np.array(emu.status()["ball_positions"])
        assert np.linalg.norm(true - goals, axis=1).max() < 1.0, true
        assert np.linalg.norm(true - info["ball_positions"], axis=1).max() < 0.25, (true, info["ball_positions"])
        assert info["hardware"]["device_violations"] == 0
    finally:
        env.close()
    assert emu.status()["violations"] == 0
    assert wait_until(lambda: _flat(emu), 1.0)


def test_pettingzoo_agents_on_hardware(make_emulator, emulator_host_config, wait_until):
    """The PettingZoo env on the hardware: one APF agent per ball, proposals composed by Eq. (23)."""
    from baselines.apf.multi_policy import APFAgents
    from shapeball_env.hardware.envs import hardware_parallel_env

    emu = make_emulator(n_balls=2, start_px=[[3.0, 7.0], [7.0, 7.0]], lockstep=True)
    goals = [[3.5, 4.0], [6.5, 4.0]]
    env = hardware_parallel_env(
        emulator_host_config(emu, reset={"mode": "none"}),
        "position",
        2,
        {"task_params": {"start": [[3.0, 7.0], [7.0, 7.0]], "goal": goals}},
        max_cycles=120,
    )
    try:
        agents = APFAgents.from_env(env)
        obs, infos = env.reset(seed=0)
        assert set(obs) == {"ball_0", "ball_1"} and "hardware" in infos["ball_0"]
        reached = {"ball_0": False, "ball_1": False}
        while env.agents and not all(reached.values()):
            obs, _, _, _, infos = env.step(agents({a: obs[a] for a in env.agents}))
            for a in reached:
                reached[a] |= infos[a]["is_success"]
        assert all(reached.values()), infos["ball_0"]["distance_to_goal"]
        true = np.array(emu.status()["ball_positions"])
        assert np.linalg.norm(true - goals, axis=1).max() < 0.8, true
        assert infos["ball_1"]["hardware"]["device_violations"] == 0
    finally:
        env.close()
    assert emu.status()["violations"] == 0
    assert wait_until(lambda: _flat(emu), 1.0)
