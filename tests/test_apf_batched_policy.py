"""The APF policies on batches: a batch of B observations is one ``BatchedAPF`` call and
equals B single predictions (each ``APFController.surface``), velocity filters run per world, and
the policies read every env through its ``ObservationSpec``."""

import gymnasium as gym
import numpy as np
import pytest

import shapeball_env  # noqa: F401
from baselines.apf import APFController, APFPolicy, Geometry, kpf
from baselines.apf.batched import BatchedAPF, BatchedAPFPolicy
from baselines.apf.multi_policy import CentralAPFPolicy
from baselines.apf.params import TABLE_I
from shapeball_env.observation import ObservationSpec

SINGLE = ["ShapeBall-v2", "ShapeBallObstacle-v2", "ShapeBallVelocityField-v2", "ShapeBallLimitCycle-v2"]
MULTI = ["ShapeBallMulti-v2", "ShapeBallMultiObstacle-v2", "ShapeBallFormation-v2"]
B = 5


def _worlds(obs, n):
    return [{k: v[i] for k, v in obs.items()} if isinstance(obs, dict) else obs[i] for i in range(n)]


def _moving_batch(env_id, steps=8):
    """A vector env of B worlds and a batch of its observations with the balls moving."""
    vec = gym.make_vec(env_id, num_envs=B, vectorization_mode="vector_entry_point")
    obs, _ = vec.reset(seed=2)
    policy = (CentralAPFPolicy if "Multi" in env_id or "Formation" in env_id else APFPolicy).from_env(vec)
    for _ in range(steps):
        obs, *_ = vec.step(policy.predict(obs)[0])
    return vec, obs


class _Count:
    """Counts the calls of a method (patched in with monkeypatch) and passes them on."""

    def __init__(self, monkeypatch, cls, name):
        self.calls, original = 0, getattr(cls, name)

        def counted(obj, *args, **kwargs):
            self.calls += 1
            return original(obj, *args, **kwargs)

        monkeypatch.setattr(cls, name, counted)


@pytest.mark.parametrize("env_id", SINGLE)
def test_a_batch_is_one_batched_apf_call_equal_to_single_predictions(env_id, monkeypatch):
    vec, obs = _moving_batch(env_id)
    policy = APFPolicy.from_env(vec)
    singles = np.stack([policy.predict(o)[0] for o in _worlds(obs, B)])
    batched_calls = _Count(monkeypatch, BatchedAPF, "surface")
    controller_calls = _Count(monkeypatch, APFController, "surface")
    batch, _ = policy.predict(obs)
    assert batched_calls.calls == 1 and controller_calls.calls == 0
    assert batch.shape == (B, 10, 10) and batch.dtype == np.float32 and batch.max() > 0.5
    np.testing.assert_allclose(batch, singles, rtol=0, atol=1e-9)
    policy.predict(_worlds(obs, B)[0])
    assert batched_calls.calls == 1 and controller_calls.calls == 1  # one observation: APFController
    vec.close()


@pytest.mark.parametrize("env_id", MULTI)
def test_central_apf_batch_is_one_call_equal_to_single_predictions(env_id, monkeypatch):
    vec, obs = _moving_batch(env_id)
    policy = CentralAPFPolicy.from_env(vec)
    singles = np.stack([policy.predict(o)[0] for o in obs])
    calls = _Count(monkeypatch, BatchedAPF, "surface")
    batch, _ = policy.predict(obs)
    assert calls.calls == 1 and batch.shape == (B, 10, 10)
    np.testing.assert_allclose(batch, singles, rtol=0, atol=1e-9)
    vec.close()


def test_single_observation_is_the_controller_on_the_observed_goal_and_obstacle():
    """Eqs. (19)-(21) from the parts ``spec.split`` reads, through ``APFController.surface``."""
    env = gym.make("ShapeBallObstacle-v2", config={"preset": "fast"})
    obs, _ = env.reset(seed=4)
    obs, *_ = env.step(np.zeros((10, 10), np.float32))
    parts = ObservationSpec.of(env).split(obs)
    pos, vel, p = parts.positions[0], parts.velocities[0], TABLE_I
    desired = kpf.attractor(pos, parts.goals[0], p.a_v) + kpf.repulsion(pos, parts.obstacles[0], p.r_v, p.sigma_v2)
    expected = APFController(Geometry.of(env.unwrapped.display.config), p).surface(pos, vel, desired)
    np.testing.assert_allclose(APFPolicy.from_env(env).predict(obs)[0], expected, rtol=0, atol=1e-5)
    env.close()


def test_rescaled_actions_and_the_mm_policy_agree_on_a_batch():
    vec, obs = _moving_batch("ShapeBallObstacle-v2")
    spec, geometry = ObservationSpec.of(vec), Geometry()
    box = gym.spaces.Box(-1.0, 1.0, (10, 10), np.float32)
    mm = BatchedAPFPolicy.from_vector_env(vec).predict(obs)[0]
    scaled = APFPolicy(spec, geometry, action_space=box).predict(obs)[0]
    np.testing.assert_allclose(scaled, 2.0 * mm / 20.0 - 1.0, atol=1e-6)
    vec.close()


def test_velocity_filter_runs_per_world():
    """``estimate_velocity``: the batch's world i filters exactly as a policy fed world i alone,
    ``episode_start`` clearing only the worlds it marks."""
    vec = gym.make_vec("ShapeBall-v2", num_envs=3, vectorization_mode="vector_entry_point")
    obs, _ = vec.reset(seed=0)
    batch = APFPolicy.from_env(vec, estimate_velocity=True)
    alone = [APFPolicy.from_env(vec, estimate_velocity=True) for _ in range(3)]
    start = np.array([True, True, True])
    for step in range(12):
        if step == 6:
            start = np.array([False, True, False])
        actions, _ = batch.predict(obs, episode_start=start)
        for i, (p, o) in enumerate(zip(alone, _worlds(obs, 3))):
            np.testing.assert_allclose(actions[i], p.predict(o, episode_start=start[i : i + 1])[0], atol=1e-9)
        obs, *_ = vec.step(actions)
        start = np.zeros(3, bool)
    assert actions.max() > 0.5
    vec.close()


def test_spec_mismatch_and_several_balls_are_refused():
    spec = ObservationSpec(10, 10, 20.0, n_balls=2, task_block="goals")
    with pytest.raises(ValueError, match="one ball"):
        APFPolicy(spec, Geometry())
    with pytest.raises(ValueError, match="different displays"):
        CentralAPFPolicy(spec, Geometry(rows=8))
    with pytest.raises(ValueError, match="desired velocity"):
        APFPolicy(ObservationSpec(10, 10, 20.0, n_balls=1), Geometry())


def test_field_task_with_obstacles_reads_the_desired_velocity_before_the_obstacles():
    """The spec's order (balls, desired, obstacles): the APF drives the ball with the observed field
    (obstacles repel only in goal tasks), single and batched alike."""
    config = {"preset": "fast", "observe_heights": False, "task_params": {"obstacles": [[7.0, 7.0]]}}
    env = gym.make("ShapeBallVelocityField-v2", config=config)
    obs, _ = env.reset(seed=0)
    parts = ObservationSpec.of(env).split(obs)
    np.testing.assert_allclose(parts.obstacles[0], [[7.0, 7.0]])
    geometry = Geometry.of(env.unwrapped.display.config)
    expected = APFController(geometry).surface(parts.positions[0], parts.velocities[0], parts.desired[0])
    policy = APFPolicy.from_env(env)
    np.testing.assert_allclose(policy.predict(obs)[0], expected, rtol=0, atol=1e-5)
    np.testing.assert_allclose(policy.predict(np.stack([obs, obs]))[0], [expected] * 2, rtol=0, atol=1e-5)
    env.close()


def test_a_non_finite_input_is_refused_naming_the_world_and_ball_and_huge_finite_ones_are_not():
    """The batch's finite check sums every input first: a NaN or inf names its (world, ball); finite
    values whose sum overflows are not mistaken for one and give the same surfaces as one by one."""
    apf = BatchedAPF()
    pos, vel, des = np.full((3, 1, 2), 5.0), np.zeros((3, 1, 2)), np.ones((3, 1, 2))
    for bad in (np.nan, np.inf, -np.inf):
        p = pos.copy()
        p[2, 0, 1] = bad
        with pytest.raises(ValueError, match=r"non-finite.*\[\[2, 0\]\]"):
            apf.surface(p, vel, des)
    v = vel.copy()
    v[0, 0, 0], v[1, 0, 1] = 1e308, 1e308  # the sum overflows; each entry is finite
    with np.errstate(over="ignore"):
        batch = apf.surface(pos, v, des)
        for w in range(3):
            np.testing.assert_allclose(batch[w], apf.controller.surface(pos[w], v[w], des[w]), atol=1e-9)
