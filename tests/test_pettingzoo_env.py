"""The PettingZoo env: API conformance, seeding, the max-composition rule, bad input, vectorisation."""

import numpy as np
import pytest
from pettingzoo.test import api_test, max_cycles_test, parallel_api_test, parallel_seed_test, render_test

from shapeball_env.config import BALL_COLOURS
from shapeball_env.envs import parallel as shapeball_parallel
from shapeball_env.envs.multi_ball import MultiBallEnv
from shapeball_env.envs.parallel import env as aec_env
from shapeball_env.envs.parallel import parallel_env

FAST = {"preset": "fast"}
WALL_OFF_X0 = np.zeros((10, 10), np.float32)
WALL_OFF_X0[1, :] = 20.0  # with a ball at x = 0.4 this wall rolls it off the x = 0 edge


@pytest.mark.parametrize("task,n", [("position", 3), ("obstacle", 2), ("formation", 3), ("limit_cycle", 2)])
def test_parallel_api(task, n):
    parallel_api_test(parallel_env(task=task, n_balls=n, config=FAST), num_cycles=300)


def test_aec_api():
    api_test(aec_env(n_balls=3, config=FAST), num_cycles=100)


def test_max_cycles():
    max_cycles_test(shapeball_parallel)


def test_render(monkeypatch):
    pytest.importorskip("pygame", reason="pygame is not installed (viewer extra)")
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")  # render_mode="human" opens a window
    render_test(lambda render_mode=None: aec_env(render_mode=render_mode, config={**FAST, "render_scale": 8}))


def test_pettingzoo_seed_test():
    parallel_seed_test(lambda: parallel_env(n_balls=2, config=FAST), num_cycles=20)


def _rollout(seed, actions, **kwargs):
    env = parallel_env(n_balls=3, max_cycles=len(actions), **kwargs)
    obs, _ = env.reset(seed=seed)
    trace = [np.stack([obs[a] for a in env.possible_agents])]
    t = 0
    while env.agents:
        obs, rew, *_ = env.step({a: actions[t, env.possible_agents.index(a)] for a in env.agents})
        trace.append(np.concatenate([np.concatenate([obs[a], [rew[a]]]) for a in sorted(obs)]))
        t += 1
    env.close()
    return t, trace


@pytest.mark.slow
def test_500_step_determinism():
    rng = np.random.default_rng(123)
    actions = rng.uniform(0.0, 3.0, (500, 3, 10, 10)).astype(np.float32)
    # seed-driven display randomness (actuator gains, sensor noise); a rim keeps the balls on for 500 steps
    cfg = {**FAST, "display": {"gain_spread": 0.05, "rim": True}, "sensing": {"noise_px": 0.01}}
    steps_a, a = _rollout(7, actions, config=cfg)
    steps_b, b = _rollout(7, actions, config=cfg)
    steps_c, c = _rollout(8, actions, config=cfg)
    assert steps_a == steps_b == 500
    assert all(np.array_equal(x, y) for x, y in zip(a, b)), "same seed and actions must give bit-identical runs"
    assert not np.array_equal(a[0], c[0]) and not np.array_equal(a[-1][:4], c[-1][:4])


def test_max_composition_rule():
    env = parallel_env(n_balls=2, config={**FAST, "display": {"actuator_tau_s": 0.0}})
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    p0 = rng.uniform(-5.0, 25.0, (10, 10))  # beyond both actuator limits
    p1 = rng.uniform(-5.0, 25.0, (10, 10))
    _, _, _, _, infos = env.step({"ball_0": p0, "ball_1": p1})
    expected = np.clip(np.maximum(p0, p1), 0.0, 20.0)
    assert not np.array_equal(expected, np.clip(p0, 0, 20)) and not np.array_equal(expected, np.clip(p1, 0, 20))
    np.testing.assert_array_equal(env.core.commands[0], expected)
    np.testing.assert_allclose(env.display.heights_mm(), expected)  # no lag: the display reached it
    assert infos["ball_0"]["action_clipped"] == np.count_nonzero((p0 < 0) | (p0 > 20))
    assert env.display._step_count == 1  # the physics advanced once for both proposals


def test_bad_input():
    env = parallel_env(n_balls=2, config=FAST)
    with pytest.raises(RuntimeError, match="reset"):
        env.step({"ball_0": np.zeros((10, 10)), "ball_1": np.zeros((10, 10))})
    env.reset(seed=0)
    ok = np.zeros((10, 10))
    with pytest.raises(ValueError, match=r"missing action.*ball_1"):
        env.step({"ball_0": ok})
    with pytest.raises(ValueError, match=r"unknown agent.*ball_7"):
        env.step({"ball_0": ok, "ball_1": ok, "ball_7": ok})
    with pytest.raises(ValueError, match=r"action of ball_1 must have shape \(10, 10\)"):
        env.step({"ball_0": ok, "ball_1": np.zeros(100)})
    with pytest.raises(ValueError, match="action of ball_0 contains NaN"):
        env.step({"ball_0": np.full((10, 10), np.nan), "ball_1": ok})
    with pytest.raises(ValueError, match="dict"):
        env.step([ok, ok])
    with pytest.raises(ValueError, match="unknown agent"):
        env.observation_space("ball_2")
    with pytest.raises(ValueError, match="reward_mix"):
        parallel_env(reward_mix=1.5)


def test_lost_ball_ends_its_agent_or_the_episode():
    options = {"start": [[0.4, 5.0], [5.0, 5.0]], "goal": [[8.0, 8.0], [2.0, 8.0]]}
    for ends_episode in (False, True):
        env = parallel_env(n_balls=2, config=FAST, lost_ball_ends_episode=ends_episode)
        env.reset(seed=0, options=options)
        for _ in range(80):
            obs, rew, term, trunc, infos = env.step({a: WALL_OFF_X0 for a in env.agents})
            if term["ball_0"]:
                break
        assert term["ball_0"] and infos["ball_0"]["lost"] and not infos["ball_1"]["lost"]
        assert rew["ball_0"] < -env.config.off_surface_penalty
        assert term["ball_1"] == ends_episode
        assert env.agents == ([] if ends_episode else ["ball_1"])
        if not ends_episode:
            with pytest.raises(ValueError, match="finished agent"):
                env.step({"ball_0": WALL_OFF_X0, "ball_1": WALL_OFF_X0})
            env.step({"ball_1": np.zeros((10, 10))})  # the others go on


def test_reward_mix():
    options = {"start": [[2.0, 2.0], [7.0, 7.0]], "goal": [[8.0, 8.0], [3.0, 8.0]]}
    results = {}
    for mix in (0.0, 0.5, 1.0):
        env = parallel_env(n_balls=2, config=FAST, reward_mix=mix)
        env.reset(seed=0, options=options)
        _, rew, _, _, infos = env.step({a: np.zeros((10, 10)) for a in env.agents})
        results[mix] = (rew, infos)
    own = np.array([results[0.0][1][a]["reward_own"] for a in ("ball_0", "ball_1")])
    assert own[0] != own[1]
    np.testing.assert_allclose([results[0.0][0][a] for a in ("ball_0", "ball_1")], own)
    np.testing.assert_allclose([results[1.0][0][a] for a in ("ball_0", "ball_1")], [own.mean()] * 2)
    np.testing.assert_allclose([results[0.5][0][a] for a in ("ball_0", "ball_1")], 0.5 * own + 0.5 * own.mean())


def test_observations_state_and_truncation():
    env = parallel_env(task="obstacle", n_balls=2, config=FAST, max_cycles=3)
    obs, infos = env.reset(seed=4)
    ep = infos["ball_0"]["episode_summary"]
    pos, vel, goals = ep["ball_positions"], ep["ball_velocities"], ep["goals"]
    o1 = obs["ball_1"]  # own ball, own goal, the other ball, the obstacle, heights
    np.testing.assert_allclose(o1[0:2], pos[1], atol=1e-5)
    np.testing.assert_allclose(o1[4:6], goals[1], atol=1e-5)
    np.testing.assert_allclose(o1[6:8], pos[0], atol=1e-5)
    np.testing.assert_allclose(o1[8:10], vel[0], atol=1e-5)
    np.testing.assert_allclose(o1[10:12], [5.0, 5.0])
    assert env.observation_space("ball_1").contains(o1)
    central = MultiBallEnv("obstacle", n_balls=2, config=FAST)
    central_obs, _ = central.reset(seed=4)
    np.testing.assert_array_equal(env.state(), central_obs)  # same global layout, same seeded episode
    assert env.state_space.contains(env.state())
    for _ in range(3):
        _, _, term, trunc, _ = env.step({a: np.zeros((10, 10)) for a in env.agents})
    assert all(trunc.values()) and not any(term.values()) and env.agents == []
    assert env.agent_colours == {"ball_0": "orange", "ball_1": "blue"}


def test_static_obstacles_are_balls_but_not_agents():
    env = parallel_env(n_balls=2, config={**FAST, "task_params": {"obstacles": [[5.0, 5.0], [3.0, 7.0]]}})
    obs, infos = env.reset(seed=0)
    assert env.possible_agents == ["ball_0", "ball_1"]
    assert [b.static for b in env.display.balls] == [False, False, True, True]
    np.testing.assert_allclose(obs["ball_0"][10:14], [5.0, 5.0, 3.0, 7.0])
    for _ in range(5):
        _, _, _, _, infos = env.step({a: np.full((10, 10), 5.0) for a in env.agents})
    positions = infos["ball_0"]["episode_summary"]["ball_positions"]
    np.testing.assert_allclose(positions[2:], [[5.0, 5.0], [3.0, 7.0]], atol=1e-6)


def test_render_shows_each_agents_colour():
    env = parallel_env(n_balls=3, config={**FAST, "render_scale": 8}, render_mode="rgb_array")
    env.reset(seed=2)
    img = env.render()
    present = {tuple(c) for c in img.reshape(-1, 3)}
    assert all(BALL_COLOURS[c] in present for c in env.agent_colours.values())
    with pytest.warns(UserWarning, match="render_mode"):
        assert parallel_env(n_balls=2, config=FAST).render() is None


def test_supersuit_vector_env():
    ss = pytest.importorskip("supersuit", reason="SuperSuit is not installed")
    penv = parallel_env(n_balls=3, config=FAST, max_cycles=4, lost_ball_ends_episode=True)
    venv = ss.pettingzoo_env_to_vec_env_v1(penv)
    obs, _ = venv.reset(seed=0)
    assert obs.shape == (3,) + penv.observation_space("ball_0").shape
    for t in range(6):  # crosses one truncation: the vector env resets itself
        obs, rew, term, trunc, infos = venv.step(np.zeros((3, 10, 10), np.float32))
        assert obs.shape[0] == 3 and rew.shape == (3,)
        if t == 3:
            assert trunc.all() and "terminal_observation" in infos[0]
    venv.close()
