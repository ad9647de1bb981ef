"""The batched analytic backend: physics truths, batch independence, the batched APF,
the vector env and its SB3 adapter, and agreement with the PyBullet display."""

import math

import gymnasium as gym
import numpy as np
import pytest

import shapeball_env  # noqa: F401  (registers the ids)
from baselines.apf import APFPolicy
from baselines.apf.batched import BatchedAPF, BatchedAPFPolicy, BatchedCentralAPFPolicy
from baselines.apf.controller import APFController, Geometry
from baselines.apf.multi_policy import CentralAPFPolicy
from baselines.apf.params import TABLE_I
from shapeball_env import units
from shapeball_env.analytic import AnalyticBatch, AnalyticDisplay
from shapeball_env.analytic.camera import BatchCamera
from shapeball_env.analytic.surface import SurfaceSampler, padded_heights
from shapeball_env.config import NO_DISSIPATION, SensingConfig, display_config
from shapeball_env.display import BallSpec
from shapeball_env.envs.episode import ball_specs
from shapeball_env.envs.multi_ball import MultiBallEnv
from shapeball_env.envs.single_ball import ShapeBallEnv, ShapeBallGoalEnv
from shapeball_env.models.skin import Skin
from shapeball_env.sensing import CameraSensor

G = units.G_M_S2
CX = np.arange(10) + 0.5


def plane_mm(deg: float, offset_mm: float = 1.0) -> np.ndarray:
    """Actuator heights (mm) of a plane rising along x at ``deg``."""
    return np.repeat((offset_mm + np.tan(np.radians(deg)) * (CX - 0.5) * 60.0)[:, None], 10, axis=1)


def lossless(**kw):
    return display_config(dissipation=NO_DISSIPATION, actuator_tau_s=0.0, **kw)


@pytest.mark.parametrize("method", ["catmull-rom", "bilinear"])
def test_surface_matches_the_skin_and_its_derivatives_are_consistent(method):
    rng = np.random.default_rng(0)
    heights = rng.uniform(0, 20, (3, 10, 10))
    skin, sampler = Skin(10, 10, 4, method), SurfaceSampler(10, 10, 0.06, method)
    pts, worlds = rng.uniform(0, 10, (40, 2)), rng.integers(0, 3, 40)
    flat, off = padded_heights(heights).ravel(), sampler.world_offsets(worlds)
    out = sampler.evaluate(flat, off, (pts * 0.06).T.copy())
    ref = [skin.height_at_mm(heights[w], *q) * 1e-3 for w, q in zip(worlds, pts)]
    np.testing.assert_allclose(out[0], ref, rtol=0, atol=1e-15)
    e = 1e-7
    for axis in range(2):
        step = np.zeros((2, 1))
        step[axis] = e
        hi = sampler.evaluate(flat, off, (pts * 0.06).T + step)
        lo = sampler.evaluate(flat, off, (pts * 0.06).T - step)
        np.testing.assert_allclose((hi[0] - lo[0]) / (2 * e), out[1 + axis], atol=1e-6)
        np.testing.assert_allclose((hi[1] - lo[1]) / (2 * e), out[3 + axis], atol=1e-6 * 60)


@pytest.mark.parametrize("method", ["catmull-rom", "bilinear"])
@pytest.mark.parametrize("deg", [1.0, 2.0])  # 2 degrees: 19.9 mm at the top, within the 20 mm range
def test_static_slope_gives_exactly_cos_theta_three_fifths_g_sin_theta(method, deg):
    d = AnalyticDisplay(lossless(skin_interpolation=method), [BallSpec()])
    d.reset(np.array([[6.0, 5.0]]))
    d.set_actual_heights_mm(plane_mm(deg))
    for _ in range(13):
        s = d.advance()
    a = units.px_to_m(s.velocities[0, 0], 60.0) / s.timestamp
    th = math.radians(deg)
    assert a / (-0.6 * G * math.sin(th) * math.cos(th)) == pytest.approx(1.0, abs=1e-9)


@pytest.mark.parametrize("mm_per_step", [0.25, -0.25, 0.4])
def test_raised_or_lowered_slope_accelerates_the_ball_as_the_static_one(mm_per_step):
    d = AnalyticDisplay(display_config(dissipation=NO_DISSIPATION), [BallSpec()])  # lag on: the rise lags uniformly
    d.reset(np.array([[6.0, 5.0]]))
    d.set_actual_heights_mm(plane_mm(1.0, 5.0))
    for k in range(13):
        d.command(plane_mm(1.0, 5.0 + mm_per_step * (k + 1)))
        s = d.advance()
    a = units.px_to_m(s.velocities[0, 0], 60.0) / s.timestamp
    th = math.radians(1.0)
    assert a / (-0.6 * G * math.sin(th) * math.cos(th)) == pytest.approx(1.0, abs=1e-9)


def test_energy_is_conserved_rolling_over_a_static_bump():
    bump = 12.0 * np.exp(-((CX[:, None] - 5.0) ** 2 + (CX[None, :] - 5.0) ** 2) / (2 * 1.2**2))
    b = AnalyticBatch(1, lossless(), [BallSpec()])
    b.reset([0], np.array([[[4.2, 4.6]]]))
    b.set_actual_heights_mm([0], bump[None])
    m = 2.7e-3

    def energy():
        return (5.0 / 6.0) * m * b.speed_along_surface()[0, 0] ** 2 + m * G * units.mm_to_m(b.ball_heights_mm()[0, 0])

    e0 = energy()
    for _ in range(52):
        b.advance()
        assert abs(energy() - e0) < 2e-3 * e0
    assert b.speed_along_surface()[0, 0] > 0.2  # it did roll off the bump


BALLS = [BallSpec("orange"), BallSpec("blue"), BallSpec("white", static=True)]
SENSING = SensingConfig(noise_px=0.01, latency_s=1 / 130, velocity_filter=True)


def _backends():
    try:
        import numba  # noqa: F401
    except ImportError:
        return ["numpy"]
    return ["numpy", "numba"]


def _run_worlds(worlds: list[int], commands: np.ndarray, backend: str) -> list[tuple]:
    """Worlds ``worlds`` (seed 100 + i, starts shifted by 0.1 i) in one batch; their states per step."""
    b = AnalyticBatch(len(worlds), display_config(gain_spread=0.05), BALLS, SENSING, {"backend": backend})
    starts = np.array([[2.0, 2.0], [2.5, 2.1], [5.0, 5.0]])[None] + 0.1 * np.array(worlds)[:, None, None]
    b.reset(np.arange(len(worlds)), starts, [100 + i for i in worlds])
    out = []
    for c in commands[:, worlds]:
        s = b.step(c)
        out.append((s.positions.copy(), s.velocities.copy(), s.timestamps.copy()))
    return out


@pytest.mark.parametrize("backend", _backends())
def test_world_i_of_a_batch_is_bit_identical_to_the_same_world_alone(backend):
    n = 37  # not a SIMD width: remainders too
    commands = np.random.default_rng(0).uniform(0, 12, (20, n, 10, 10))
    together = _run_worlds(list(range(n)), commands, backend)
    for i in (0, 5, 36):
        for (p, v, t), (pa, va, ta) in zip(together, _run_worlds([i], commands, backend)):
            assert np.array_equal(p[i], pa[0]) and np.array_equal(v[i], va[0]) and t[i] == ta[0]


def test_batched_camera_equals_camera_sensor():
    cfg = SensingConfig(latency_s=2 / 260, velocity_filter=True)
    cam, ref = BatchCamera(1, 2, cfg), CameraSensor(cfg)
    rng = np.random.default_rng(1)
    p0, v0 = rng.normal(size=(2, 2)), rng.normal(size=(2, 2))
    cam.reset(np.array([0]), np.array([0], np.uint64), np.zeros(1), p0[None], v0[None])
    ref.reset(rng, 0.0, p0, v0)
    for k in range(1, 30):
        p, v = rng.normal(size=(2, 2)), rng.normal(size=(2, 2))
        cam.sample(np.array([k / 260]), p[None], v[None])
        ref.sample(k / 260, p, v)
        rp, rv, rt = ref.read()
        np.testing.assert_allclose(cam.positions[0], rp, atol=0)
        np.testing.assert_allclose(cam.velocities[0], rv, atol=1e-12)
        assert cam.timestamps[0] == rt


def test_balls_leave_the_surface_frozen_and_the_rim_stops_them():
    d = AnalyticDisplay(lossless(), [BallSpec()])
    d.reset(np.array([[1.0, 5.0]]))
    d.set_actual_heights_mm(plane_mm(2.0))
    for _ in range(60):
        s = d.advance()
    assert s.positions[0, 0] < 0 and not s.on_surface(10, 10)[0]
    frozen = s.positions.copy()
    assert np.array_equal(d.advance().positions, frozen)
    r = AnalyticDisplay(lossless(rim=True), [BallSpec()])
    r.reset(np.array([[1.0, 5.0]]))
    r.set_actual_heights_mm(plane_mm(2.0))
    for _ in range(60):
        s = r.advance()
    assert s.positions[0, 0] == pytest.approx(20.0 / 60.0) and s.velocities[0, 0] == 0.0


def centre_gap_px(positions_px: np.ndarray, heights_mm: np.ndarray) -> float:
    """3-D distance (pixel) between two balls' centres from their positions and heights (mm) above the flat skin."""
    dz = (heights_mm[0] - heights_mm[1]) / 60.0
    return float(np.sqrt(((positions_px[0] - positions_px[1]) ** 2).sum() + dz * dz))


def test_ball_contacts_are_inelastic_in_3d_and_static_balls_stop_balls():
    """A ball rolling down a 2-degree plane into a static ball (on the flat skin's height, as PyBullet holds it)
    stops with the centres 2r apart in 3-D: nearer than 2r horizontally, since it rides higher."""
    d = AnalyticDisplay(lossless(), [BallSpec(), BallSpec("white", static=True)])
    d.reset(np.array([[6.0, 5.0], [4.0, 5.0]]))
    d.set_actual_heights_mm(plane_mm(2.0))
    for _ in range(52):
        s = d.advance()
    z = np.array([d.batch.ball_heights_mm()[0, 0], 0.0])
    # 2r at the height before the last push (the push along the slope moves the height by < 1e-7 pixel)
    assert z[0] > 5.0 and centre_gap_px(s.positions, z) == pytest.approx(40.0 / 60.0, abs=1e-6)
    assert np.linalg.norm(s.positions[0] - s.positions[1]) < 40.0 / 60.0 - 0.01
    assert abs(s.velocities[0, 0]) < 1e-9 and np.array_equal(s.positions[1], [4.0, 5.0])
    valley = np.repeat((np.tan(np.radians(2.0)) * 60.0 * np.abs(CX - 5.0))[:, None], 10, axis=1)
    two = AnalyticBatch(1, lossless(), [BallSpec(), BallSpec("blue")])
    two.reset([0], np.array([[[2.5, 5.0], [7.0, 5.0]]]))  # they roll into the valley at x = 5 and meet
    two.set_actual_heights_mm([0], valley[None])
    met = False
    for _ in range(52):
        s = two.advance()
        gap = centre_gap_px(s.positions[0], two.ball_heights_mm()[0])
        met |= gap < 40.0 / 60.0 + 1e-6
        assert gap >= 40.0 / 60.0 - 1e-5  # pushed apart to 2r at the heights before the push
        if met:  # restitution 0: no bounce, the valley holds them together
            assert gap < 40.0 / 60.0 + 1e-4
    assert met


def test_optional_skin_push_acts_only_when_on():
    base = AnalyticDisplay(lossless(), [BallSpec()])
    pushed = AnalyticDisplay(lossless(), [BallSpec()], analytic={"skin_velocity_push": True})
    for d in (base, pushed):
        d.reset(np.array([[5.0, 5.0]]))
        d.set_actual_heights_mm(plane_mm(1.0))
        d.command(plane_mm(1.0, 4.0))  # the whole tilted skin jumps up 3 mm in one period
        d.advance()
    assert pushed.state().velocities[0, 0] < base.state().velocities[0, 0] - 1e-3  # pushed downhill


def test_batched_apf_equals_the_controller_per_world():
    rng = np.random.default_rng(1)
    for params in (TABLE_I, TABLE_I.replace(offset="literal")):
        pos, vel, des = rng.uniform(-1, 11, (30, 3, 2)), rng.normal(0, 2, (30, 3, 2)), rng.normal(0, 3, (30, 3, 2))
        des[0] = vel[0]  # nothing to correct: flat
        ref = np.stack([APFController(Geometry(), params).surface(pos[i], vel[i], des[i]) for i in range(30)])
        np.testing.assert_allclose(BatchedAPF(Geometry(), params).surface(pos, vel, des), ref, rtol=0, atol=1e-12)
    with pytest.raises(ValueError, match="non-finite"):
        BatchedAPF().surface(np.full((1, 1, 2), np.nan), np.zeros((1, 1, 2)), np.zeros((1, 1, 2)))


@pytest.mark.parametrize(
    "env_id", ["ShapeBall-v2", "ShapeBallObstacle-v2", "ShapeBallVelocityField-v2", "ShapeBallLimitCycle-v2"]
)
def test_vector_env_world_equals_the_single_env_on_an_analytic_display(env_id):
    cfg = {"display": {"gain_spread": 0.05}}
    vec = gym.make_vec(env_id, num_envs=3, vectorization_mode="vector_entry_point", config=cfg)
    obs, info = vec.reset(seed=7)
    assert vec.observation_space.contains(obs) and info["time_s"].shape == (3,)
    task, n_obstacles = gym.spec(env_id).kwargs["task"], len(vec.unwrapped.task.obstacles)
    single = (ShapeBallGoalEnv if vec.unwrapped.task.goal_conditioned else ShapeBallEnv)(
        task, cfg, display=AnalyticDisplay(display_config(gain_spread=0.05), ball_specs(1, n_obstacles))
    )
    s_obs, _ = single.reset(seed=8)
    policy, s_policy = BatchedAPFPolicy.from_vector_env(vec), APFPolicy.from_env(single)
    for _ in range(30):
        obs, reward, term, trunc, info = vec.step(policy.predict(obs)[0])
        s_obs, s_reward, *_ = single.step(s_policy.predict(s_obs)[0])
        world = {k: v[1] for k, v in obs.items()} if isinstance(obs, dict) else obs[1]
        for a, b in zip(
            gym.spaces.utils.flatten(vec.single_observation_space, world),
            gym.spaces.utils.flatten(single.observation_space, s_obs),
        ):
            assert a == b
        assert reward[1] == s_reward
    assert (
        reward.dtype == np.float64
        and term.shape == trunc.shape == (3,)
        and info["ball_positions"].shape == (3, 1 + len(vec.unwrapped.task.obstacles), 2)
    )


@pytest.mark.parametrize("env_id", ["ShapeBallMulti-v2", "ShapeBallMultiObstacle-v2", "ShapeBallFormation-v2"])
def test_multi_ball_vector_env_world_equals_the_multi_ball_env_on_an_analytic_display(env_id):
    vec = gym.make_vec(env_id, num_envs=3, vectorization_mode="vector_entry_point")
    obs, _ = vec.reset(seed=3)
    spec = gym.spec(env_id).kwargs
    core = vec.unwrapped.core
    display = AnalyticDisplay(display_config(), ball_specs(core.n, len(core.task.obstacles)))
    single = MultiBallEnv(spec["task"], spec["n_balls"], display=display)
    s_obs, _ = single.reset(seed=4)
    policy, batched = CentralAPFPolicy.from_env(single), BatchedCentralAPFPolicy.from_vector_env(vec)
    actions = np.zeros((3, 10, 10), np.float32)
    for _ in range(40):
        actions[1] = policy.predict(s_obs)[0]
        np.testing.assert_allclose(batched.surface(obs)[1], policy.surface(s_obs), rtol=0, atol=1e-12)
        obs, reward, term, _, info = vec.step(actions)
        s_obs, s_reward, s_term, _, s_info = single.step(actions[1])
        assert np.array_equal(obs[1], s_obs) and reward[1] == s_reward and term[1] == s_term
        assert np.array_equal(info["reward_per_ball"][1], s_info["reward_per_ball"])
        assert np.array_equal(info["ball_clearance"][1], s_info["ball_clearance"])
        if s_term:
            break


def test_vector_env_autoreset_modes_and_bad_actions():
    vec = gym.make_vec(
        "ShapeBallVelocityField-v2", num_envs=2, vectorization_mode="vector_entry_point", max_episode_steps=3
    )
    obs, _ = vec.reset(seed=0)
    zeros = np.zeros((2, 10, 10), np.float32)
    for _ in range(3):
        obs, r, term, trunc, _ = vec.step(zeros)
    assert trunc.all()
    obs, r, term, trunc, info = vec.step(zeros)  # next step: the worlds restart, action ignored
    assert not (term | trunc).any() and np.all(r == 0) and np.all(info["time_s"] == 0)
    bad = zeros.copy()
    bad[1, 3, 4] = np.nan
    with pytest.raises(ValueError, match=r"world\(s\) \[1\]"):
        vec.step(bad)
    with pytest.raises(ValueError, match="shape"):
        vec.step(np.zeros((3, 10, 10)))
    same = gym.make_vec(
        "ShapeBall-v2",
        num_envs=2,
        vectorization_mode="vector_entry_point",
        max_episode_steps=2,
        autoreset_mode="same_step",
    )
    same.reset(seed=0)
    same.step(zeros)
    _, _, _, trunc, info = same.step(zeros)
    assert trunc.all() and info["_final_obs"].all() and "observation" in info["final_obs"][0]
    assert np.all(info["time_s"] == 0)


def test_vector_env_partial_reset_and_per_world_seeds():
    vec = gym.make_vec("ShapeBall-v2", num_envs=3, vectorization_mode="vector_entry_point")
    obs, _ = vec.reset(seed=[5, 6, 7])
    again, _ = vec.reset(seed=[5, 9, 7], options={"reset_mask": np.array([False, True, False])})
    single, _ = ShapeBallGoalEnv("position", display=AnalyticDisplay(display_config(), [BallSpec()])).reset(seed=9)
    assert np.array_equal(again["desired_goal"][1], single["desired_goal"])
    assert np.array_equal(again["observation"][[0, 2]], obs["observation"][[0, 2]])


def test_ppo_trains_on_the_sb3_adapter():
    pytest.importorskip("stable_baselines3")
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecMonitor

    from agents.vec_adapter import SB3VecAdapter

    vec = VecMonitor(
        SB3VecAdapter(
            gym.make_vec("ShapeBall-v2", num_envs=16, vectorization_mode="vector_entry_point", max_episode_steps=8)
        )
    )
    model = PPO("MlpPolicy", vec, n_steps=8, batch_size=64, n_epochs=1, device="cpu")
    model.learn(16 * 8 * 2)
    assert model.num_timesteps == 16 * 8 * 2


def _apf_path(env) -> np.ndarray:
    obs, info = env.reset(seed=0, options={"start": (2.0, 8.0), "goal": (8.0, 2.0)})
    policy, path = APFPolicy.from_env(env), [info["ball_positions"][0]]
    for _ in range(260):
        obs, _, term, _, info = env.step(policy.predict(obs)[0])
        path.append(info["ball_positions"][0])
        assert not term
    return np.array(path)


def test_agrees_with_pybullet_on_an_apf_position_run():
    """10 s APF run (2, 8) -> (8, 2) against SimDisplay (stale contacts dropped) at the precise preset (the
    converged skin, 16 vertices per pixel): max path distance <= 0.1 pixel (0.074), time to goal within 3 %.
    (With PyBullet's own losses, at the default preset, the runs were 0.16 pixel apart, 0.04 with damping
    only: the gap was in the rolling resistance; benchmarks/results/batched.md.)"""
    cfg = {"preset": "precise"}
    bullet = _apf_path(ShapeBallGoalEnv("position", cfg))
    analytic = _apf_path(
        ShapeBallGoalEnv("position", cfg, display=AnalyticDisplay(display_config("precise"), [BallSpec()]))
    )
    assert np.linalg.norm(bullet - analytic, axis=1).max() <= 0.1

    def time_to_goal(path):
        return np.flatnonzero(np.linalg.norm(path - [8.0, 2.0], axis=1) < 0.5)[0] / 26.0

    assert time_to_goal(analytic) == pytest.approx(time_to_goal(bullet), rel=0.03)


@pytest.mark.parametrize("rim", [False, True])
def test_numba_kernel_agrees_with_numpy(rim):
    pytest.importorskip("numba")
    balls = [BallSpec(), BallSpec("blue"), BallSpec("white", static=True)]
    paths = []
    for backend in ("numpy", "numba"):
        b = AnalyticBatch(6, display_config(gain_spread=0.05, rim=rim), balls, SENSING, {"backend": backend})
        b.reset(
            np.arange(6),
            np.array([[2.0, 2.0], [2.7, 2.1], [5.0, 5.0]])[None] + 0.3 * np.arange(6)[:, None, None],
            np.arange(6),
        )
        rng = np.random.default_rng(0)
        paths.append(np.array([b.step(rng.uniform(0, 15, (6, 10, 10))).positions for _ in range(52)]))
    np.testing.assert_allclose(paths[0], paths[1], rtol=0, atol=1e-9)


def test_batched_apf_is_finite_for_balls_far_off_the_surface_or_very_fast():
    from baselines.apf.batched import BatchedAPF
    from baselines.apf.controller import APFController, Geometry

    pos = np.array([[[60.0, 5.0], [5.0, 5.0]], [[5.0, 5.0], [3.0, 4.0]]])
    vel = np.array([[[0.0, 0.0], [0.0, 0.0]], [[400.0, -300.0], [0.0, 0.0]]])
    des = np.array([[[1.0, 0.0], [0.0, 4.0]], [[0.0, 0.0], [2.0, 0.0]]])
    out = BatchedAPF().surface(pos, vel, des)
    assert np.isfinite(out).all()
    for w in range(2):
        np.testing.assert_allclose(out[w], APFController(Geometry()).surface(pos[w], vel[w], des[w]), atol=1e-12)
