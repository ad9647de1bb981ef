"""The multi-ball APF: the formation field's equilibrium, per-agent vs centralised decisions, and
seeded closed loops in the simulator (formation with Table II, two balls crossing with Table I)."""

import gymnasium as gym
import numpy as np
import pytest

import shapeball_env  # noqa: F401
from baselines.apf import TABLE_I, TABLE_II, kpf
from baselines.apf.multi_policy import APFAgents, CentralAPFPolicy
from shapeball_env.config import display_config
from shapeball_env.envs.multi_ball import MultiBallEnv
from shapeball_env.envs.parallel import parallel_env
from shapeball_env.observation import ObservationSpec
from shapeball_env.tasks.formation import FORMATION_SIDE_PX, PAPER_SIDE_PX, equilateral_side, side_lengths

FAST = {"preset": "fast"}


def test_formation_field_settles_on_the_closed_form_triangle():
    """Integrate Eq. (25) (Table II) itself: the balls come to rest on an equilateral triangle whose
    side is ``equilateral_side`` (~4.12 pixel, NOTES.md item 5), not the paper's 3.8."""
    p = TABLE_II
    x = np.array([[1.6, 1.4], [8.3, 1.7], [1.5, 8.6]])
    for _ in range(4000):
        x = x + 0.01 * kpf.formation(x, p.c_v, p.r_v, p.sigma_v2)
    assert np.abs(kpf.formation(x, p.c_v, p.r_v, p.sigma_v2)).max() < 1e-6
    np.testing.assert_allclose(side_lengths(x), equilateral_side(p.c_v, p.r_v, p.sigma_v2), atol=1e-4)
    assert side_lengths(x).mean() == pytest.approx(FORMATION_SIDE_PX, abs=1e-4)
    assert abs(side_lengths(x).mean() - PAPER_SIDE_PX) > 0.3


@pytest.mark.parametrize("task,n", [("formation", 3), ("obstacle", 2), ("position", 3), ("limit_cycle", 2)])
def test_per_agent_decisions_composed_by_max_equal_the_centralised_surface(task, n):
    """Eq. (23): the max over APFAgents' per-ball surfaces equals CentralAPFPolicy's surface."""
    penv = parallel_env(task=task, n_balls=n, config=FAST)
    genv = MultiBallEnv(task, n_balls=n, config=FAST)
    agents, central = APFAgents.from_env(penv), CentralAPFPolicy.from_env(genv)
    obs, _ = penv.reset(seed=5)
    gobs, _ = genv.reset(seed=5)
    for _ in range(15):
        np.testing.assert_array_equal(gobs, penv.state())
        actions = agents(obs)
        composed = np.max(np.stack(list(actions.values())), axis=0)
        np.testing.assert_allclose(composed, central(gobs), atol=1e-5)
        assert central(gobs).max() > 0.5  # the APF is doing something
        obs, *_ = penv.step(actions)
        gobs, *_ = genv.step(central(gobs))


@pytest.mark.parametrize("task,n", [("formation", 3), ("obstacle", 2), ("position", 3), ("limit_cycle", 2)])
def test_agent_observation_gives_the_central_apf_surface_of_that_ball(task, n):
    """``APFAgents`` on agent i's vector (``spec.split_agent``) is ball i's own surface (Eqs. 6-11, 9)
    of the central APF on the global vector (``spec.split``); all agents in one ``__call__``."""
    penv = parallel_env(task=task, n_balls=n, config=FAST)
    agents, central = APFAgents.from_env(penv), CentralAPFPolicy.from_env(MultiBallEnv(task, n_balls=n, config=FAST))
    spec = ObservationSpec.of(penv)
    obs, _ = penv.reset(seed=2)
    for _ in range(10):
        parts = spec.split(penv.state())
        desired = central.desired(parts)[0]
        for i, agent in enumerate(penv.possible_agents):
            ball = central.controller.surface(parts.positions[0, i], parts.velocities[0, i], desired[i])
            np.testing.assert_allclose(agents.surface(obs[agent]), ball, rtol=0, atol=1e-9)
        actions = agents(obs)
        for agent in obs:
            np.testing.assert_allclose(actions[agent], agents.act(obs[agent]), rtol=0, atol=1e-6)
        obs, *_ = penv.step(actions)


def test_each_agent_shapes_only_its_own_ball():
    penv = parallel_env(task="formation", config=FAST)
    obs, infos = penv.reset(seed=0)
    agents = APFAgents.from_env(penv)
    assert agents.params is TABLE_II  # formation defaults to Table II, other tasks to Table I
    assert APFAgents.from_env(parallel_env(n_balls=2, config=FAST)).params is TABLE_I
    with pytest.raises(ValueError, match="not a multi-ball"):
        CentralAPFPolicy.from_env(gym.make("ShapeBall-v2", config=FAST))
    pos = infos["ball_0"]["episode_summary"]["ball_positions"]
    for i, a in enumerate(penv.possible_agents):
        h = agents.act(obs[a])
        peak = np.array(np.unravel_index(h.argmax(), h.shape)) + 0.5
        assert np.linalg.norm(peak - pos[i]) < 1.5  # the bump sits at (behind) this agent's ball
        others = np.delete(pos, i, axis=0)
        assert all(h[int(x), int(y)] < 0.05 * h.max() for x, y in others)


def test_closed_loop_formation_table_ii():
    """Three balls from three corners (seeded), one 10 s episode at 26 Hz with the centralised APF
    on the gym env: no ball lost; over the last 5 s the triangle stays near-equilateral and its mean
    side is close to the field's 4.12 pixel (the paper: 3.8). The triangle breathes (side std about
    0.7 pixel), so only averages are checked; the figures are printed."""
    env = gym.make("ShapeBallFormation-v2")
    policy = CentralAPFPolicy.from_env(env)
    obs, info = env.reset(seed=0)
    sides, done = [], False
    while not done:
        obs, _, terminated, truncated, info = env.step(policy(obs))
        assert not terminated, "a ball left the surface"
        sides.append(info["side_lengths"])
        done = truncated
    last = np.array(sides[-5 * 26 :])
    irregularity = (last.max(axis=1) - last.min(axis=1)) / last.mean(axis=1)
    mean_side = last.mean()
    print(
        f"formation: mean side {mean_side:.3f} px over the last 5 s (field {FORMATION_SIDE_PX:.2f}, paper "
        f"{PAPER_SIDE_PX}), irregularity {irregularity.mean():.3f}, side std {last.std():.3f}"
    )
    assert len(sides) == 260 and not info["balls_lost"].any()
    assert irregularity.mean() < 0.15
    assert abs(mean_side - FORMATION_SIDE_PX) < 0.25
    assert np.ptp(last.mean(axis=0)) < 0.4  # the three sides alike on average
    env.close()


CROSSING = {"start": [[3.0, 3.0], [3.0, 7.0]], "goal": [[7.0, 7.0], [7.0, 3.0]]}  # paths cross at (5, 5)


def _crossing_run(config=None, **param_changes):
    """Two balls on crossing paths under APFAgents (Table I with ``param_changes``), 8 s on the
    simulation of ``config`` (default: the default one): (closest approach of the centres in pixel, last
    episode info)."""
    env = parallel_env(task="position", n_balls=2, max_cycles=8 * 26, config=config)
    agents = APFAgents.from_env(env, params=TABLE_I.replace(**param_changes))
    obs, _ = env.reset(seed=0, options=CROSSING)
    closest = np.inf
    while env.agents:
        obs, _, _, _, infos = env.step(agents(obs))
        ep = infos["ball_0"]["episode_summary"]
        closest = min(closest, np.linalg.norm(ep["ball_positions"][0] - ep["ball_positions"][1]))
    env.close()
    return closest, ep


WIDE = {"sigma_v2": 0.75}  # inter-ball repulsor variance, pixel^2 (Table I: 0.25)


def test_two_balls_with_crossing_goals_avoid_each_other():
    """Crossing paths (Eqs. 19-21, Table I with the wider repulsor sigma_v^2 = 0.75 pixel^2): the
    balls never touch (centres beyond one ball diameter, 0.667 pixel, with margin) and stay on the
    surface; with r_v = 0 they come much closer. (Table I's 0.25 keeps them 1.05 pixel apart on the
    precise preset: see below.)"""
    contact = 2 * display_config().ball_radius_px
    closest, ep = _crossing_run(**WIDE)
    closest_without, _ = _crossing_run(r_v=0.0)
    print(
        f"crossing (sigma_v^2 = 0.75): closest approach {closest:.3f} px, {closest_without:.3f} px without repulsion "
        f"(contact at {contact:.3f}); final distances to goal {np.round(ep['distance_to_goal'], 2)}"
    )
    assert not ep["balls_lost"].any()
    assert closest > contact + 0.1
    assert closest_without < closest - 0.2


@pytest.mark.xfail(
    strict=True,
    reason="a local minimum of the composed field (Eq. 23): with the wide repulsor each "
    "ball settles on the other's path, 3.3-3.4 pixel from its goal after 8 s, on the corrected contact "
    "with air-drag damping (it reached the goals with the former 1.5 /s damping)",
)
def test_two_balls_with_crossing_goals_both_reach_them():
    assert (_crossing_run(**WIDE)[1]["distance_to_goal"] < 1.0).all()


def test_table_i_crossing_keeps_one_pixel_apart():
    """Table I's inter-ball repulsor (sigma_v = 0.5 pixel) keeps the crossing balls 1.05 pixel apart on the
    precise preset (the converged reference: 1.06; 0.78 while PyBullet's first skin update after a reset pushed
    the resting balls sideways). Judged on precise: the symmetric crossing is sensitive to the skin's
    triangulation (0.88 pixel at the default's 10 skin vertices per pixel, 1.15 at 4)."""
    assert _crossing_run({"preset": "precise"})[0] >= 1.0
