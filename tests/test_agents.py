"""agents/: action maps (round trips against known height maps), wrappers, YAML, train/save/load/resume."""

from __future__ import annotations

import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
pytest.importorskip("sb3_contrib")

import shapeball_env  # noqa: E402,F401
from agents import hyperparams as hpmod  # noqa: E402
from agents.actions import DCT, RawHeights, Repulsor, ResidualAPF, dct_basis  # noqa: E402
from agents.loader import load_agent  # noqa: E402
from agents.train import RunSpec, latest_checkpoint, load_config, resume, train  # noqa: E402
from agents.wrappers import ActionMapWrapper, ScaleObservation  # noqa: E402
from baselines.apf import APFController, APFPolicy, Geometry, ppf  # noqa: E402
from shapeball_env.observation import ObservationSpec  # noqa: E402

G = Geometry()  # 10 x 10, 20 mm
SPEC = ObservationSpec(10, 10, 20.0, n_balls=1, goal_dict=True, observe_heights=False)  # obs_at's layout
SINGLE_BALL_IDS = ("ShapeBall-v2", "ShapeBallObstacle-v2", "ShapeBallVelocityField-v2", "ShapeBallLimitCycle-v2")
FAST = {"config": {"preset": "fast", "observe_heights": False}}


def obs_at(x, y, goal=(5.0, 5.0)):
    vec = np.zeros(4, np.float32)
    vec[:2] = (x, y)
    return {"observation": vec, "achieved_goal": vec[:2].copy(), "desired_goal": np.array(goal, np.float32)}


@pytest.fixture(scope="module")
def env():
    e = gym.make("ShapeBall-v2", config=FAST["config"])
    yield e
    e.close()


# -- action maps ----------------------------------------------------------------------------------
def test_raw_known_values_and_round_trip():
    m = RawHeights(G)
    assert m.space.shape == (100,)
    np.testing.assert_allclose(m.heights(-np.ones(100)), 0.0)
    np.testing.assert_allclose(m.heights(np.ones(100)), 20.0)
    a = np.zeros(100)
    a[3 * 10 + 7] = 1.0  # row-major: actuator [3, 7]
    h = m.heights(a)
    assert h[3, 7] == 20.0 and h[7, 3] == 10.0
    rng = np.random.default_rng(0)
    heights = rng.uniform(0, 20, (10, 10))
    np.testing.assert_allclose(m.heights(m.action(heights)), heights, atol=1e-5)


def test_repulsor_known_bump_matches_eq9():
    m = Repulsor(G, SPEC)  # radius 2 pixel, peak 15 mm, sigma2 0.5625
    obs = obs_at(3.5, 4.5)
    h = m.heights([0.5, -0.25, 1.0], obs)  # bump at (4.5, 4.0), 15 mm
    expected = ppf.gaussian_surface_mm(np.array([4.5, 4.0]), np.array([15.0]), 0.5625, 10, 10)[0]
    np.testing.assert_allclose(h, expected)
    assert np.unravel_index(np.argmax(h), h.shape) in ((4, 3), (4, 4))
    np.testing.assert_allclose(h[4, 3], 15.0 * np.exp(-0.25 / (2 * 0.5625)))
    np.testing.assert_allclose(m.heights([0, 0, -1], obs), 0.0)


@pytest.mark.parametrize("action", [[0.3, -0.6, 0.2], [-0.9, 0.1, 0.8], [0.0, 0.0, -0.5]])
def test_repulsor_round_trip_through_heights(action):
    m = Repulsor(G, SPEC)
    obs = obs_at(5.2, 4.1)
    back = m.action(m.heights(action, obs), obs)
    np.testing.assert_allclose(back, action, atol=1e-5)


def test_repulsor_represents_the_apf_surface():
    """The APF's own output (Eqs. 6-11, 9) is one repulsor action: recover it and reproduce the surface."""
    m = Repulsor(G, SPEC)
    ctrl = APFController(G)
    pos, vel, des = np.array([[4.3, 6.1]]), np.array([[1.0, -2.0]]), np.array([[-3.0, 1.5]])
    apf = ctrl.surface(pos, vel, des)
    obs = obs_at(*pos[0])
    np.testing.assert_allclose(m.heights(m.action(apf, obs), obs), apf, atol=1e-6)


def test_dct_known_images_and_round_trip():
    m = DCT(G, k=3)
    assert m.space.shape == (9,)
    a = np.zeros(9)
    a[0] = 1.0
    np.testing.assert_allclose(m.heights(a), 20.0)
    a[0] = -1.0
    np.testing.assert_allclose(m.heights(a), 0.0)
    a = np.zeros(9)
    a[3] = 1.0  # (u=1, v=0): a half cosine along x, constant along y
    h = m.heights(a)
    np.testing.assert_allclose(h, h[:, :1] * np.ones((1, 10)))
    assert np.all(np.diff(h[:, 0]) < 0) and h[0, 0] == pytest.approx(20.0) and h[-1, 0] == pytest.approx(0.0)
    rng = np.random.default_rng(1)
    small = rng.uniform(-0.12, 0.12, 9)
    np.testing.assert_allclose(m.action(m.heights(small)), small, atol=1e-6)
    basis = dct_basis(10, 10, 3).reshape(9, -1)
    gram = basis @ basis.T
    np.testing.assert_allclose(gram - np.diag(np.diag(gram)), 0.0, atol=1e-9)  # orthogonal images


@pytest.mark.parametrize("basis", ["raw", "dct"])
def test_residual_zero_is_the_apf_and_round_trips(env, basis):
    m = ResidualAPF.from_env(env, basis=basis, scale_mm=3.0)
    apf = APFPolicy.from_env(env.unwrapped)
    obs, _ = env.reset(seed=3)
    obs, *_ = env.step(apf.predict(obs)[0])  # a moving ball: a non-flat APF surface
    np.testing.assert_allclose(m.heights(np.zeros(m.space.shape), obs), apf.predict(obs)[0], atol=1e-5)
    a = np.random.default_rng(2).uniform(-0.05, 0.05, m.space.shape)
    h = m.heights(a, obs)
    if np.all((h > 0) & (h < 20)):  # unclipped: exact inverse
        np.testing.assert_allclose(m.action(h, obs), a, atol=1e-5)
    assert not np.allclose(h, apf.predict(obs)[0])


# -- wrappers -------------------------------------------------------------------------------------
class RecordAction(gym.Wrapper):
    """Keeps the last action the env was given."""

    def step(self, action):
        self.last_action = np.asarray(action)
        return self.env.step(action)


def test_action_wrapper_commands_the_mapped_heights(env):
    recorder = RecordAction(env)
    w = ActionMapWrapper(recorder, "repulsor")
    obs, _ = w.reset(seed=0)
    action = np.array([0.2, 0.1, 0.5], np.float32)
    expected = w.map.heights(action, obs)
    w.step(action)
    np.testing.assert_allclose(recorder.last_action, expected, atol=1e-5)


def test_scale_observation_bounds_and_her_reward(env):
    w = ScaleObservation(ActionMapWrapper(env, "dct"))
    obs, reset_info = w.reset(seed=1)
    for key, value in obs.items():
        assert np.all(np.abs(value) <= 1.0), key
    assert w.observation_space["observation"].high[2] == pytest.approx(10.0)  # 50 pixel/s / 5
    raw = w.unscale(obs)
    np.testing.assert_allclose(
        w.observation({**raw, "observation": raw["observation"] + np.array([0, 0, 2.5, -1.0], np.float32)})[
            "observation"
        ][2:4]
        - obs["observation"][2:4],
        [0.5, -0.2],
        atol=1e-5,
    )
    np.testing.assert_allclose(raw["achieved_goal"], reset_info["ball_positions"][0], atol=1e-4)
    info = {"ball_lost_now": False}
    goals = np.stack([obs["desired_goal"], obs["achieved_goal"]])
    r = w.compute_reward(goals, np.stack([obs["desired_goal"]] * 2), [info, info])
    np.testing.assert_allclose(r, [0.0, -np.linalg.norm(raw["achieved_goal"] - raw["desired_goal"])], atol=1e-4)


# -- YAML -----------------------------------------------------------------------------------------
@pytest.mark.parametrize("algo", ["ppo", "sac", "tqc"])
def test_every_yaml_entry_resolves(algo):
    for env_id in SINGLE_BALL_IDS:
        assert env_id in shapeball_env.ENV_IDS
        spec = RunSpec(algo, env_id).resolve()
        kw = hpmod.algo_kwargs(spec.hyperparams)
        assert isinstance(kw["policy_kwargs"]["net_arch"], (list, dict))
        assert spec.action_name() == "repulsor"
    assert hpmod.schedule("lin_0.001")(0.5) == pytest.approx(0.0005)
    assert hpmod.parse_override("policy_kwargs=dict(net_arch=[8])") == ("policy_kwargs", "dict(net_arch=[8])")
    with pytest.raises(ValueError):
        RunSpec("ppo", her=True).resolve()


# -- training: each algorithm a few hundred steps, saved, loaded, evaluated -----------------------
def small(algo, **kw):
    # HER samples only from finished episodes: end them before learning_starts (the APF-held ball stays on)
    over = {"env_kwargs": {**FAST, "max_episode_steps": 50} if kw.get("her") else FAST, "n_envs": 1}
    if algo == "ppo":
        over |= {"n_steps": 128, "batch_size": 64, "n_epochs": 2}
    else:
        over |= {"learning_starts": 64, "batch_size": 32, "policy_kwargs": "dict(net_arch=[32, 32])"}
    return RunSpec(algo, n_timesteps=256, overrides=over, eval_freq=128, n_eval_episodes=1, checkpoint_freq=128, **kw)


def run_one_episode(policy, env, steps=30):
    from stable_baselines3.common.evaluation import evaluate_policy

    short = gym.wrappers.TimeLimit(env.unwrapped, steps)
    rewards, lengths = evaluate_policy(policy, short, n_eval_episodes=1, return_episode_rewards=True, warn=False)
    return rewards[0], lengths[0]


@pytest.mark.parametrize(
    "algo,action,her", [("ppo", "repulsor", False), ("sac", "dct", False), ("tqc", "residual", True)]
)
def test_train_save_load_evaluate(tmp_path, env, algo, action, her):
    spec = small(algo, action=action, her=her)
    train(spec, tmp_path)
    for name in ("model.zip", "config.yml", "evaluations.npz", "monitor/0.monitor.csv"):
        assert (tmp_path / name).exists(), name
    saved = load_config(tmp_path)
    assert saved.hyperparams["n_timesteps"] == 256 and saved.action_name() == action and saved.her == her
    with np.load(tmp_path / "evaluations.npz") as z:
        assert list(z["timesteps"]) == [128, 256] and z["successes"].shape == (2, 1)
    policy = load_agent(tmp_path, env)
    obs, _ = env.reset(seed=0)
    heights, _ = policy.predict(obs)
    assert heights.shape == (10, 10) and np.all((heights >= 0) & (heights <= 20))
    batch = {k: np.stack([v, v]) for k, v in obs.items()}
    np.testing.assert_allclose(policy.predict(batch)[0][1], heights, atol=1e-5)
    reward, length = run_one_episode(policy, env)
    assert length >= 1 and np.isfinite(reward)


@pytest.mark.slow
def test_resume_continues_from_checkpoint(tmp_path):
    spec = small("sac")
    train(spec, tmp_path)
    assert latest_checkpoint(tmp_path)[1] == 256
    model = resume(tmp_path, n_timesteps=384)
    assert model.num_timesteps == 384
    assert (
        model.replay_buffer.size() > 256
    )  # the checkpoint's 255 transitions (SB3 saves before storing the 256th) + 128 new
    with np.load(tmp_path / "evaluations.npz") as z:
        assert list(z["timesteps"]) == [128, 256, 384]  # earlier evaluations kept
    with pytest.raises(FileExistsError):
        train(small("sac"), tmp_path)


def test_cli_trains_and_loader_accepts_observed_heights(tmp_path):
    from shapeball_env.cli import main

    run = tmp_path / "cli_run"
    code = main(
        [
            "train",
            "--algo",
            "ppo",
            "--task",
            "position",
            "--timesteps",
            "128",
            "--seed",
            "3",
            "--run-dir",
            str(run),
            "--hyperparams",
            "n_envs=1",
            "--hyperparams",
            "n_steps=64",
            "--hyperparams",
            "batch_size=32",
            "--hyperparams",
            "env_kwargs={config: {preset: fast, observe_heights: false}}",
            "--eval-freq",
            "64",
            "--eval-episodes",
            "1",
            "--no-progress",
        ]
    )
    assert code == 0 and (run / "model.zip").exists()
    assert load_config(run).seed == 3
    full = gym.make("ShapeBall-v2", config={"preset": "fast"})  # observes heights: 104-dim vector
    policy = load_agent(run / "model.zip", full)
    obs, _ = full.reset(seed=0)
    assert obs["observation"].shape == (104,)
    assert policy.predict(obs)[0].shape == (10, 10)
    full.close()


def test_core_env_imports_without_rl_extra():
    code = (
        "import sys\n"
        "for m in ('torch', 'stable_baselines3', 'sb3_contrib'): sys.modules[m] = None\n"
        "import gymnasium as gym, shapeball_env, baselines.apf\n"
        "env = gym.make('ShapeBall-v2', config={'preset': 'fast'}); env.reset(seed=0)\n"
        "env.step(env.action_space.sample()); print('ok')\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0 and "ok" in out.stdout, out.stderr
