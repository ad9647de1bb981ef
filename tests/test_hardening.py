"""What a careless or hostile user could break: configs, options, resets, AEC actions,
untrusted model files, interrupted training and evaluation output."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
from model_payloads import Payload, plant

import shapeball_env  # noqa: F401  (registers the ids)
from shapeball_env.config import MAX_SKIN_VERTICES, SensingConfig, SimConfig
from shapeball_env.envs import env as aec_env
from shapeball_env.envs import parallel_env
from shapeball_env.tasks import make_task

ZERO = np.zeros((10, 10))


# -- item 3: resolutions and rates bounded to what PyBullet was measured to handle ------------------
@pytest.mark.parametrize(
    "display,match",
    [
        ({"skin_vertices_per_pixel": 150}, r"skin_vertices_per_pixel .*must be in \[1, 72\]"),
        ({"rows": 40, "cols": 40, "skin_vertices_per_pixel": 20}, r"skin_vertices_per_pixel .*must be in \[1, 18\]"),
        ({"solver_iterations": 100000}, r"solver_iterations must be in \[1, 1000\]"),
        ({"physics_hz": 26 * 5000}, "physics_hz must be at most 1000 substeps"),
        ({"rows": 1000}, r"display.rows must be in \[3, 256\]"),
    ],
)
def test_resolutions_and_rates_beyond_what_pybullet_handles_are_refused(display, match):
    with pytest.raises(ValueError, match=match):
        gym.make("ShapeBall-v2", config={"display": display})


def test_the_finest_allowed_skin_stays_within_the_vertex_budget():
    cfg = SimConfig(skin_vertices_per_pixel=72)
    assert (cfg.rows * 72 + 1) * (cfg.cols * 72 + 1) <= MAX_SKIN_VERTICES < (cfg.rows * 73 + 1) * (cfg.cols * 73 + 1)


# -- item 8 and 11: every config field type- and range-checked, naming it ---------------------------
@pytest.mark.parametrize(
    "config,error,match",
    [
        ({"off_surface_penalty": math.nan}, ValueError, "off_surface_penalty must be a finite number"),
        ({"off_surface_penalty": math.inf}, ValueError, "off_surface_penalty must be a finite number"),
        ({"display": {"pitch_mm": math.inf}}, ValueError, "display.pitch_mm must be a finite number"),
        ({"display": {"actuator_tau_s": math.nan}}, ValueError, "display.actuator_tau_s"),
        ({"display": {"dissipation": {"damping_per_s": math.nan}}}, ValueError, "dissipation.damping_per_s"),
        ({"sensing": {"noise_px": math.inf}}, ValueError, "sensing.noise_px"),
        ({"observe_heights": "no"}, TypeError, "observe_heights must be true or false, got 'no'"),
        ({"display": {"rim": "no"}}, TypeError, "display.rim must be true or false"),
        ({"sensing": {"velocity_filter": 1}}, TypeError, "sensing.velocity_filter must be true or false"),
        ({"display": {"pitch_mm": "60"}}, TypeError, "display.pitch_mm must be a number, got '60'"),
        (
            {"display": {"skin_vertices_per_pixel": 4.5}},
            TypeError,
            "display.skin_vertices_per_pixel must be an integer",
        ),
        ({"display": {"rows": None}}, TypeError, "display.rows must be an integer"),
        ({"render_scale": 10**6}, ValueError, r"render_scale must be in \[4, 256\]"),
        ({"display": [1, 2]}, TypeError, "display must be a dict"),
        ({"task_params": {"min_start_goal_distance": math.nan}}, ValueError, "min_start_goal_distance"),
        ({"task_params": {"margin": "1"}}, ValueError, "task_params.margin must be a number"),
        ({"task_params": {"success_radius": math.inf}}, ValueError, "task_params.success_radius"),
    ],
)
def test_wrong_types_and_non_finite_values_fail_at_construction_naming_the_field(config, error, match):
    with pytest.raises(error, match=match):
        gym.make("ShapeBall-v2", config=config)


def test_numpy_scalars_and_ints_for_floats_are_accepted():
    cfg = SimConfig(pitch_mm=np.float32(60), rows=np.int64(10), rim=np.bool_(True))
    assert (cfg.pitch_mm, cfg.rows, cfg.rim) == (60.0, 10, True) and type(cfg.rows) is int
    assert SensingConfig(camera_hz=260).camera_hz == 260.0


@pytest.mark.parametrize(
    "task,params,match",
    [
        ("velocity_field", {"speed": math.nan}, "task_params.speed"),
        ("velocity_field", {"speed_range": (2, math.inf)}, r"speed_range\[1\]"),
        ("limit_cycle", {"gamma": math.nan}, "task_params.gamma"),
        ("limit_cycle", {"centre": (math.nan, 5)}, "task_params.centre"),
        ("obstacle", {"collision_penalty": math.inf}, "task_params.collision_penalty"),
        ("obstacle", {"obstacles": ((50, 5),)}, "task_params.obstacles must lie on the surface"),
    ],
)
def test_task_parameters_are_checked_for_finiteness_and_range(task, params, match):
    with pytest.raises(ValueError, match=match):
        make_task(task, **params)


@pytest.mark.parametrize(
    "options,match",
    [
        ({"speed": math.nan}, r"options\['speed'\] must be a finite number"),
        ({"angle": math.nan}, r"options\['angle'\] must be a finite number"),
        ({"n_theta": math.inf}, r"options\['n_theta'\]"),
        ({"speed": 20}, r"options\['speed'\] must be in \(0, 8\]"),
        ({"speed": -1}, r"options\['speed'\]"),
    ],
)
def test_velocity_field_options_are_checked_before_the_episode(options, match):
    env = gym.make("ShapeBallVelocityField-v2", config={"preset": "fast"})
    with pytest.raises(ValueError, match=match):
        env.reset(seed=0, options=options)
    obs, _ = env.reset(seed=0, options={"speed": 8})
    assert np.all(np.isfinite(obs))
    env.close()


def test_unknown_reset_options_are_named_in_a_warning():
    env = gym.make("ShapeBallVelocityField-v2", config={"preset": "fast"})
    with pytest.warns(UserWarning, match=r"ignoring unknown reset option\(s\) \['spede'\]"):
        env.reset(seed=0, options={"spede": 4})
    env.close()


# -- item 4: sampling loops are bounded, impossible parameters fail at construction -----------------
@pytest.mark.parametrize(
    "params,match",
    [
        ({"min_start_goal_distance": 100}, "min_start_goal_distance must be below 11.3 pixel"),
        ({"margin": 6}, r"task_params.margin must be in \[0, 5\]"),
        ({"obstacle_gap": 20}, "do not fit"),
    ],
)
def test_impossible_position_parameters_fail_at_construction(params, match):
    with pytest.raises(ValueError, match=match):
        gym.make("ShapeBall-v2", config={"task_params": params})


def test_barely_possible_distances_reset_or_fail_fast_and_never_hang():
    task = make_task("position", min_start_goal_distance=11.0)
    rng = np.random.default_rng(0)
    start, episode = task.draw(rng)
    assert np.linalg.norm(start[0] - episode["goals"][0]) >= 11.0
    with pytest.raises(ValueError, match=r"no goal can be drawn .* from start \[5.0, 5.0\]"):
        task.draw(rng, {"start": (5, 5)})


def test_default_draws_are_unchanged_by_the_bounds():
    task = make_task("position")
    start, episode = task.draw(np.random.default_rng(3))
    assert np.linalg.norm(start - episode["goals"]) >= 3.0
    old = make_task("velocity_field")
    _, episode = old.draw(np.random.default_rng(5), {"speed": 4})
    assert episode["speed"] == 4.0


# -- item 9: a failed reset leaves a well-defined env -----------------------------------------------
@pytest.mark.parametrize(
    "env_id,bad",
    [
        ("ShapeBall-v2", {"start": (20, 8)}),
        ("ShapeBall-v2", [("start", (2, 8))]),
        ("ShapeBallVelocityField-v2", {"speed": 0}),
        ("ShapeBallMulti-v2", {"start": (2, 8)}),
    ],
)
def test_a_failed_first_reset_then_a_good_one_gives_a_working_env(env_id, bad):
    env = gym.make(env_id, config={"preset": "fast"})
    with pytest.raises(ValueError):
        env.reset(seed=0, options=bad)
    with pytest.raises(RuntimeError, match="reset"):
        env.step(ZERO)
    assert env.unwrapped.display.time_s == 0.0  # the failed step did not advance the physics
    env.reset(seed=0)
    for _ in range(2):
        obs, reward, *_ = env.step(ZERO)
    assert np.isfinite(reward)
    env.close()


def test_a_failed_reset_after_an_episode_needs_a_good_reset_before_step():
    env = gym.make("ShapeBall-v2", config={"preset": "fast"})
    env.reset(seed=0)
    env.step(ZERO)
    with pytest.raises(ValueError, match="options"):
        env.reset(options=["start"])
    with pytest.raises(RuntimeError, match="last reset failed"):
        env.step(ZERO)
    env.close()


@pytest.mark.parametrize(
    "make",
    [
        lambda: gym.make("ShapeBall-v2", config={"preset": "fast"}),
        lambda: gym.make("ShapeBallMulti-v2", config={"preset": "fast"}),
        lambda: parallel_env(task="position", n_balls=2, config={"preset": "fast"}),
    ],
)
def test_step_after_close_raises_a_clear_error_and_reset_reopens(make):
    env = make()
    env.reset(seed=0)
    env.close()
    env.close()  # twice is fine
    with pytest.raises(RuntimeError, match=r"the env is closed; reset\(\) opens it again"):
        env.step({} if hasattr(env, "possible_agents") else ZERO)
    env.reset(seed=0)  # a new display, as Gymnasium envs conventionally allow (SB3's check_env does this)
    env.close()


# -- item 10: the AEC form rejects a NaN action where it is given ------------------------------------
def test_aec_rejects_a_nan_action_at_the_agent_that_gives_it_and_recovers():
    env = aec_env(task="position", n_balls=2, config={"preset": "fast"})
    env.reset(seed=0)
    bad = ZERO.copy()
    bad[0, 0] = np.nan
    assert env.agent_selection == "ball_0"
    with pytest.raises(ValueError, match="action of ball_0 contains NaN"):
        env.step(bad)
    assert env.agent_selection == "ball_0"  # nothing was stored: ball_0 gives a good action now
    env.step(ZERO)
    env.step(ZERO)
    env.step(ZERO)
    assert env.agent_selection == "ball_1"
    env.close()


# -- item 2: untrusted pickles do not run on their own ---------------------------------------------
def _tiny_ppo_zip(path):
    from stable_baselines3 import PPO

    train_env = gym.wrappers.RescaleAction(gym.make("ShapeBallVelocityField-v2"), -1.0, 1.0)
    PPO("MlpPolicy", train_env, n_steps=16, batch_size=16, seed=0, device="cpu", policy_kwargs={"net_arch": [8]}).save(
        path
    )
    train_env.close()
    return path.with_suffix(".zip")


def test_a_planted_vecnormalize_pickle_beside_a_model_is_not_loaded(tmp_path):
    import pickle

    from shapeball_env.evaluation import load_policy

    zip_path = _tiny_ppo_zip(tmp_path / "model")
    marker = tmp_path / "pwned"
    for name in ("vecnormalize.pkl", "model_vecnormalize.pkl"):
        (tmp_path / name).write_bytes(pickle.dumps(Payload(marker)))
    env = gym.make("ShapeBallVelocityField-v2")
    policy = load_policy(str(zip_path), env)
    env.close()
    assert policy.obs_normalizer is None and not marker.exists()


def test_the_allow_list_refuses_a_tampered_model_before_reading_it(tmp_path):
    from shapeball_env.evaluation import load_policy
    from shapeball_env.evaluation.policies import sha256_of

    honest = _tiny_ppo_zip(tmp_path / "model")
    allow = tmp_path / "SHA256SUMS"
    allow.write_text(f"{sha256_of(honest)}  model.zip\n")
    marker = tmp_path / "pwned"
    tampered = plant(honest, tmp_path / "tampered.zip", marker)
    env = gym.make("ShapeBallVelocityField-v2")
    try:
        assert load_policy(str(honest), env, allow_list=allow) is not None
        with pytest.raises(ValueError, match="not in the allow-list"):
            load_policy(str(tampered), env, allow_list=allow)
        assert not marker.exists()
        load_policy(str(tampered), env)  # the payload is live: without the check it runs (hence the docs)
        assert marker.exists()
    finally:
        env.close()


def test_a_corrupt_model_zip_gives_one_clear_line(tmp_path, capsys):
    from shapeball_env.cli import main

    (tmp_path / "broken.zip").write_bytes(b"")
    assert (
        main(["evaluate", "--policy", str(tmp_path / "broken.zip"), "--episodes", "1", "--out", str(tmp_path / "o")])
        == 2
    )
    err = capsys.readouterr().err
    assert "not a Stable-Baselines3 model zip" in err.strip().splitlines()[-1] and "Traceback" not in err
    assert not (tmp_path / "o").exists()


# -- item 7: evaluation output checked first, episodes kept, result sets never mixed ---------------
def _evaluate(out, *extra):
    from shapeball_env.cli import main

    return main(
        [
            "evaluate",
            "--policy",
            "zero",
            "--task",
            "ShapeBallVelocityField-v2",
            "--max-steps",
            "2",
            "--config",
            '{"preset": "fast"}',
            "--no-plots",
            "--out",
            str(out),
            *extra,
        ]
    )


@pytest.fixture
def counted_episodes(monkeypatch):
    """Counts recorded episodes; ``stop_at`` = k raises KeyboardInterrupt (Ctrl-C) in the k-th."""
    from shapeball_env.evaluation import harness

    real, state = harness.record_episode, {"n": 0, "stop_at": None}

    def record(*args, **kwargs):
        state["n"] += 1
        if state["n"] == state["stop_at"]:
            raise KeyboardInterrupt
        return real(*args, **kwargs)

    monkeypatch.setattr(harness, "record_episode", record)
    return state


def test_an_unwritable_out_is_found_before_any_episode(tmp_path, counted_episodes, capsys):
    (tmp_path / "file").write_text("x")
    assert _evaluate(tmp_path / "file" / "out", "--episodes", "50") == 2
    assert "cannot write results" in capsys.readouterr().err and counted_episodes["n"] == 0


def test_ctrl_c_keeps_the_completed_episodes(tmp_path, counted_episodes):
    import json

    counted_episodes["stop_at"] = 3
    assert _evaluate(tmp_path / "out", "--episodes", "5") == 130
    out = tmp_path / "out"
    assert json.loads((out / "results.json").read_text())["complete"] is False
    assert len((out / "results.csv").read_text().splitlines()) == 1 + 2
    assert len(list((out / "trajectories").glob("*.npz"))) == 2
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no staging left


def test_a_second_run_needs_overwrite_and_replaces_the_whole_set(tmp_path, capsys):
    out = tmp_path / "out"
    assert _evaluate(out, "--episodes", "3") == 0
    assert _evaluate(out, "--episodes", "1") == 2
    assert "--overwrite" in capsys.readouterr().err
    assert _evaluate(out, "--episodes", "1", "--overwrite") == 0
    assert sorted(p.name for p in (out / "trajectories").iterdir()) == ["zero_000.npz"]  # old episodes gone
    (out / "notes.txt").write_text("mine")
    assert _evaluate(out, "--episodes", "1", "--overwrite") == 2  # never deletes files that are not results
    assert (out / "notes.txt").exists()


def test_ctrl_c_while_saving_leaves_the_previous_set_whole(tmp_path, monkeypatch):
    from shapeball_env.evaluation.harness import EvaluationResult

    out = tmp_path / "out"
    assert _evaluate(out, "--episodes", "2") == 0
    before = {p.name: p.read_bytes() for p in out.rglob("*") if p.is_file()}

    def interrupted(self, folder, plots=True):
        (folder / "results.csv").write_text("half")
        raise KeyboardInterrupt

    monkeypatch.setattr(EvaluationResult, "write_files", interrupted)
    with pytest.raises(KeyboardInterrupt):
        _evaluate(out, "--episodes", "1", "--overwrite")
    assert {p.name: p.read_bytes() for p in out.rglob("*") if p.is_file()} == before
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


# -- item 6: interrupted training resumes from the newest readable checkpoint ----------------------
def _fake_checkpoint(path, steps):
    import json
    import zipfile

    with zipfile.ZipFile(path, "w") as z:
        z.writestr("data", json.dumps({"num_timesteps": steps}))


def test_resume_skips_a_half_written_checkpoint(tmp_path):
    pytest.importorskip("stable_baselines3")
    from agents.train import latest_checkpoint

    ck = tmp_path / "checkpoints"
    ck.mkdir()
    _fake_checkpoint(ck / "model_300_steps.zip", 300)
    (ck / "model_400_steps.zip").write_bytes(b"")  # Ctrl-C during the save, before this fix
    with pytest.warns(UserWarning, match="skipping unreadable checkpoint"):
        assert latest_checkpoint(tmp_path) == (ck / "model_300_steps.zip", 300)


def test_resume_checks_before_rewriting_the_config(tmp_path, capsys):
    pytest.importorskip("stable_baselines3")
    from agents.train import RunSpec, save_config
    from shapeball_env.cli import main

    save_config(RunSpec("sac").resolve(), tmp_path)
    before = (tmp_path / "config.yml").read_text()
    (tmp_path / "checkpoints").mkdir()
    (tmp_path / "checkpoints" / "model_400_steps.zip").write_bytes(b"")
    assert main(["train", "--resume", str(tmp_path), "--timesteps", "900", "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "no readable checkpoint or model" in err and "Traceback" not in err
    assert (tmp_path / "config.yml").read_text() == before


def test_an_interrupted_checkpoint_save_leaves_no_file(tmp_path):
    pytest.importorskip("stable_baselines3")
    from agents.train import _atomic_checkpoints

    class Model:
        num_timesteps = 400

        def get_vec_normalize_env(self):
            return None

        def save(self, path):
            with open(path, "wb") as f:
                f.write(b"PK")
            raise KeyboardInterrupt

    cb = _atomic_checkpoints()(save_freq=1, save_path=str(tmp_path), name_prefix="model")
    cb.model, cb.n_calls, cb.num_timesteps = Model(), 1, 400
    with pytest.raises(KeyboardInterrupt):
        cb._on_step()
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    "argv,match",
    [
        (["train", "--resume", "/no/such/run"], "no config.yml"),
        (["train", "--algo", "sac", "--task", "NoSuchEnv-v9", "--timesteps", "10"], "NoSuchEnv"),
        (["train", "--algo", "sac", "--hyperparams", "oops"], "key=value"),
    ],
)
def test_train_failures_are_one_clear_line(argv, match, capsys, tmp_path):
    pytest.importorskip("stable_baselines3")
    from shapeball_env.cli import main

    assert main(argv + ["--log-folder", str(tmp_path), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert match in err and "Traceback" not in err


# -- item 11: CLI failures are one clear line ------------------------------------------------------
@pytest.mark.parametrize(
    "argv,match",
    [
        (["demo", "--policy", "/no/such/model.zip", "--no-video"], "no such file"),
        (["demo", "--preset", "ultra", "--no-video"], "unknown preset"),
        (["demo", "--env", "NoSuchEnv-v9", "--no-video"], "NoSuchEnv"),
        (["evaluate", "--policy", "zero", "--options", "[1, 2]"], "--options must be a JSON object"),
        (
            ["evaluate", "--policy", "zero", "--config", '{"observe_heights": "no"}'],
            "observe_heights must be true or false",
        ),
        (
            ["evaluate", "--policy", "zero", "--task", "ShapeBallVelocityField-v2", "--options", '{"speed": NaN}'],
            "speed",
        ),
    ],
)
def test_cli_failures_are_one_clear_line(argv, match, capsys, tmp_path):
    from shapeball_env.cli import main

    assert main(argv + ["--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert match in err and "Traceback" not in err
