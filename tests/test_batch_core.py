"""The batch-first core: one observation spec, stateless batched tasks, every env a
view on ``BatchCore``, PyBullet worlds and analytic worlds behind one ``BatchDisplay``."""

import gymnasium as gym
import numpy as np
import pytest

import shapeball_env  # noqa: F401  (registers the ids)
from shapeball_env.batch_display import BatchDisplay, DisplayList
from shapeball_env.config import display_config
from shapeball_env.display import BallSpec
from shapeball_env.envs import parallel_env
from shapeball_env.observation import ObservationSpec
from shapeball_env.sim.sim_display import SimDisplay
from shapeball_env.tasks import make_task

FAST = {"preset": "fast"}
SINGLE_IDS = ["ShapeBall-v2", "ShapeBallObstacle-v2", "ShapeBallVelocityField-v2", "ShapeBallLimitCycle-v2"]
MULTI_IDS = ["ShapeBallMulti-v2", "ShapeBallMultiObstacle-v2", "ShapeBallFormation-v2"]


@pytest.mark.parametrize("env_id", SINGLE_IDS + MULTI_IDS)
def test_the_spec_owns_every_env_space_and_reads_back_what_the_env_reports(env_id):
    env = gym.make(env_id, config={**FAST, "backend": "analytic"})
    spec = ObservationSpec.of(env)
    assert spec.space() == env.observation_space
    obs, info = env.reset(seed=3)
    rng = np.random.default_rng(0)
    for _ in range(15):
        obs, *_, info = env.step(rng.uniform(0, 20, (10, 10)))
    parts = spec.split(obs)
    n = spec.n_balls
    np.testing.assert_allclose(parts.positions[0], info["ball_positions"][:n], atol=1e-5)
    np.testing.assert_allclose(parts.velocities[0], info["ball_velocities"][:n], atol=1e-4)
    np.testing.assert_allclose(parts.obstacles[0], info["ball_positions"][n:], atol=1e-5)
    np.testing.assert_allclose(parts.heights[0], info["heights"], atol=1e-4)
    if "goals" in info:
        np.testing.assert_allclose(parts.goals[0], info["goals"], atol=1e-5)
    if "desired_velocity" in info:
        np.testing.assert_allclose(parts.desired[0], info["desired_velocity"], atol=1e-4)
    env.close()


def test_one_layout_rule_for_one_and_several_balls():
    """Balls, then their task block, then obstacles, then heights (a field task with obstacles too)."""
    cfg = display_config()
    field = make_task("velocity_field", obstacles=[(5.0, 5.0)])
    one = ObservationSpec.for_task(field, cfg, observe_heights=True, dict_goals=True)
    assert [name for name, _ in one.fields] == ["balls", "desired", "obstacles", "heights"]
    assert one.slices["desired"] == slice(4, 6) and one.slices["obstacles"] == slice(6, 8)
    goal = ObservationSpec.for_task(make_task("position", n_agents=2), cfg, observe_heights=False, dict_goals=False)
    assert [name for name, _ in goal.fields] == ["balls", "goals"] and goal.size == 12
    single_goal = ObservationSpec.for_task(make_task("obstacle"), cfg, observe_heights=False, dict_goals=True)
    assert single_goal.goal_dict and [name for name, _ in single_goal.fields] == ["balls", "obstacles"]
    with pytest.raises(ValueError, match="task_block"):
        ObservationSpec(10, 10, 20.0, 1, task_block="goal")


def test_agent_vectors_of_the_spec_are_the_pettingzoo_observations():
    env = parallel_env(task="obstacle", n_balls=3, config=FAST)
    obs, _ = env.reset(seed=2)
    spec = ObservationSpec.of(env)
    rng = np.random.default_rng(1)
    obs, *_ = env.step({a: rng.uniform(0, 20, (10, 10)) for a in env.agents})
    agents = spec.agent_vectors(env.state()[None])[0]
    for i, a in enumerate(env.possible_agents):
        assert np.array_equal(agents[i], obs[a]) and env.observation_space(a).contains(obs[a])
        part = spec.split_agent(obs[a])
        global_parts = spec.split(env.state())
        np.testing.assert_array_equal(part.position[0], global_parts.positions[0, i])
        np.testing.assert_array_equal(part.others[0, :, :2], np.delete(global_parts.positions[0], i, axis=0))
    assert spec.agent_space() == env.observation_space("ball_0") and spec.space() == env.state_space


@pytest.mark.parametrize("name", ["position", "obstacle", "velocity_field", "limit_cycle", "formation"])
def test_tasks_score_each_world_from_its_own_episode_arrays(name):
    """A batch of worlds with different episodes scores each exactly as a batch of one."""
    n = 3 if name == "formation" else 2
    task = make_task(name, n_agents=n)
    draws = [task.draw(np.random.default_rng(s)) for s in range(4)]
    episode = {k: np.stack([d[1][k] for d in draws]) for k in task.episode_shapes()}
    rng = np.random.default_rng(9)
    pos, vel = rng.uniform(0, 10, (4, n, 2)), rng.normal(0, 2, (4, n, 2))
    reward = task.reward(episode, pos, vel)
    assert reward.shape == (4, n)
    for w in range(4):
        one = {k: v[w : w + 1] for k, v in episode.items()}
        assert np.array_equal(task.reward(one, pos[w : w + 1], vel[w : w + 1])[0], reward[w])
        for key, value in task.metrics(episode, pos, vel).items():
            assert np.array_equal(task.metrics(one, pos[w : w + 1], vel[w : w + 1])[key][0], value[w]), key
    if task.goal_conditioned:  # different goals per world really are used
        assert not np.array_equal(episode["goals"][0], episode["goals"][1])
        assert not np.array_equal(reward[0], task.reward({"goals": episode["goals"][1:2]}, pos[:1], vel[:1])[0])


def test_draw_validates_options_and_changes_nothing():
    task = make_task("position")
    with pytest.raises(ValueError, match="surface"):
        task.draw(np.random.default_rng(0), {"start": (20, 8)})
    start, episode = task.draw(np.random.default_rng(0), {"start": (2, 8), "goal": (8, 2)})
    assert start.tolist() == [[2.0, 8.0]] and episode["goals"].tolist() == [[8.0, 2.0]]
    assert not hasattr(task, "goals")  # the task keeps no per-episode state


@pytest.mark.parametrize("env_id", ["ShapeBallVelocityField-v2", "ShapeBallMultiObstacle-v2"])
def test_a_vector_env_of_pybullet_worlds_equals_the_single_pybullet_env(env_id):
    vec = gym.make_vec(env_id, num_envs=2, vectorization_mode="vector_entry_point", config=FAST, backend="pybullet")
    single = gym.make(env_id, config=FAST)
    obs, _ = vec.reset(seed=5)
    s_obs, _ = single.reset(seed=6)
    assert np.array_equal(obs[1], s_obs)
    rng = np.random.default_rng(0)
    for _ in range(20):
        a = rng.uniform(0, 20, (2, 10, 10)).astype(np.float32)
        obs, reward, term, trunc, info = vec.step(a)
        s_obs, s_reward, s_term, _, s_info = single.step(a[1])
        assert np.array_equal(obs[1], s_obs) and reward[1] == s_reward and term[1] == s_term
        assert np.array_equal(info["ball_positions"][1], s_info["ball_positions"])
        if s_term:  # the vector env starts the next episode; the single one waits for reset()
            break
    assert isinstance(vec.unwrapped.core.display, DisplayList)
    vec.close()
    single.close()
    with pytest.raises(ValueError, match="backend"):
        gym.make_vec(env_id, num_envs=2, vectorization_mode="vector_entry_point", backend="mujoco")


def test_display_list_is_a_batch_display_and_rejects_mixed_worlds():
    a = SimDisplay(display_config("fast"), [BallSpec()])
    b = SimDisplay(display_config("fast", max_height_mm=10.0), [BallSpec()])
    with pytest.raises(ValueError, match="same config"):
        DisplayList([a, b])
    batch = DisplayList([a, SimDisplay(display_config("fast"), [BallSpec()])])
    assert isinstance(batch, BatchDisplay) and batch.num_worlds == 2
    state = batch.reset([1], np.array([[[3.0, 4.0]]]), [0])  # only world 1: world 0 not reset yet
    assert state.positions.shape == (2, 1, 2) and state.visible.tolist() == [[False], [True]]
    batch.reset([0], np.array([[[6.0, 2.0]]]), [0])
    state = batch.step(np.zeros((2, 10, 10)))
    np.testing.assert_allclose(state.positions[:, 0], [[6.0, 2.0], [3.0, 4.0]], atol=1e-3)
    assert state.timestamps.shape == (2,) and batch.heights_mm().shape == (2, 10, 10)
    batch.close()
    batch.close()  # safe twice


def test_a_failed_vector_reset_leaves_the_worlds_unstarted():
    vec = gym.make_vec("ShapeBall-v2", num_envs=2, vectorization_mode="vector_entry_point")
    with pytest.raises(ValueError):
        vec.reset(seed=0, options={"start": (20, 8)})
    with pytest.raises(RuntimeError, match="reset"):
        vec.step(np.zeros((2, 10, 10)))
    vec.reset(seed=0)
    vec.step(np.zeros((2, 10, 10)))


def test_the_aec_env_and_its_wrappers_expose_the_parallel_envs_spec():
    from shapeball_env.envs import env as aec_env

    aec = aec_env(task="position", n_balls=2, config=FAST)
    aec.reset(seed=0)
    spec = ObservationSpec.of(aec)
    assert spec == parallel_env(task="position", n_balls=2, config=FAST).observation_spec
    obs = aec.observe(aec.agent_selection)
    assert spec.agent_space().contains(obs) and spec.split_agent(obs).others.shape == (1, 1, 4)
    with pytest.raises(ValueError, match="not a shapeball env"):
        ObservationSpec.of(gym.make("CartPole-v1"))


def test_a_vector_env_renders_every_world_as_the_single_env_does():
    vec = gym.make_vec("ShapeBall-v2", num_envs=2, vectorization_mode="vector_entry_point", render_mode="rgb_array")
    single = gym.make("ShapeBall-v2", config={"backend": "analytic"}, render_mode="rgb_array")
    vec.reset(seed=4)
    single.reset(seed=5)
    frames = vec.render()
    assert len(frames) == 2 and frames[0].dtype == np.uint8 and frames[0].shape == single.render().shape
    assert np.array_equal(frames[1], single.render()) and not np.array_equal(frames[0], frames[1])
    with pytest.raises(ValueError, match="render_mode"):
        gym.make_vec("ShapeBall-v2", num_envs=2, vectorization_mode="vector_entry_point", render_mode="human")
