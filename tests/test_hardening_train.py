"""``shapeball train`` refuses bad counts and hyperparameters in one line before it writes anything,
and ``--resume`` falls back past a checkpoint that is corrupt inside, before touching config.yml."""

import json
import zipfile

import pytest

pytest.importorskip("stable_baselines3")

from agents.train import RunSpec, load_config, save_config, train  # noqa: E402
from shapeball_env.cli import main  # noqa: E402

FAST = {"config": {"preset": "fast", "observe_heights": False}, "max_episode_steps": 16}


def _exit_status(argv) -> int:
    try:
        return main(argv)
    except SystemExit as e:  # argparse refused a value
        return e.code


def _one_line(capsys) -> str:
    err = [line for line in capsys.readouterr().err.strip().splitlines() if not line.startswith("usage")]
    assert not any("Traceback" in line for line in err), err
    return err[-1]


@pytest.mark.parametrize(
    "args, why",
    [
        (["--n-envs", "0"], "argument --n-envs: must be in [1, inf], got 0"),
        (["--timesteps", "0"], "argument --timesteps: must be in [1, inf], got 0"),
        (["--timesteps", "-5"], "argument --timesteps: must be in [1, inf], got -5"),
        (["--eval-episodes", "0"], "argument --eval-episodes: must be in [1, inf], got 0"),
        (["--hyperparams", "learning_rate=abc"], "learning_rate must be a positive number or 'lin_<number>'"),
        (["--hyperparams", "learning_rate=lin_abc"], "learning_rate must be a positive number or 'lin_<number>'"),
        (["--hyperparams", "clip_range=-0.2"], "clip_range must be a positive number"),
        (["--hyperparams", "n_envs=0"], "n_envs must be an integer >= 1, got 0"),
        (["--hyperparams", "n_timesteps=0"], "n_timesteps must be an integer >= 1, got 0"),
        (["--hyperparams", "batch_size=1.5"], "batch_size must be an integer >= 1, got 1.5"),
        (["--hyperparams", "gamma=.nan"], "gamma must be a finite number"),
    ],
)
@pytest.mark.parametrize("backend", ["pybullet", "analytic"])
def test_bad_counts_and_hyperparameters_are_one_line_and_write_nothing(args, why, backend, tmp_path, capsys):
    run = tmp_path / "run"
    argv = ["train", "--algo", "ppo", "--backend", backend, "--run-dir", str(run), "--no-progress", *args]
    assert _exit_status(argv) == 2
    line = _one_line(capsys)
    assert line.startswith("shapeball train:") and why in line, line
    assert not run.exists()


def test_the_api_refuses_an_untrained_run_too():
    with pytest.raises(ValueError, match="n_timesteps must be an integer >= 1, got 0"):
        RunSpec("ppo", n_timesteps=0).resolve()
    RunSpec("ppo", overrides={"learning_rate": "lin_3e-4", "clip_range": 0.2}).resolve()  # the YAML's notation


def _corrupt_inside(path):
    """Keep the zip and its ``data`` valid (it lists, its steps read) but garble the policy's tensors."""
    with zipfile.ZipFile(path) as z:
        members = {name: z.read(name) for name in z.namelist()}
    members["policy.pth"] = b"\x80\x02garbage" * 64
    with zipfile.ZipFile(path, "w") as z:
        for name, data in members.items():
            z.writestr(name, data)


def test_resume_falls_back_past_a_checkpoint_corrupt_inside(tmp_path, capsys):
    over = {"env_kwargs": FAST, "n_envs": 1, "n_steps": 32, "batch_size": 32, "n_epochs": 1}
    spec = RunSpec("ppo", n_timesteps=64, overrides=over, eval_freq=64, n_eval_episodes=1, checkpoint_freq=32)
    train(spec, tmp_path)
    ck = tmp_path / "checkpoints"
    assert sorted(p.name for p in ck.glob("model_*_steps.zip")) == ["model_32_steps.zip", "model_64_steps.zip"]
    _corrupt_inside(ck / "model_64_steps.zip")
    (tmp_path / "model.zip").unlink()  # as if stopped before the final save
    with pytest.warns(UserWarning, match="skipping unloadable checkpoint .*model_64_steps.zip"):
        assert main(["train", "--resume", str(tmp_path), "--timesteps", "96", "--no-progress"]) == 0
    with zipfile.ZipFile(tmp_path / "model.zip") as z:
        assert json.loads(z.read("data"))["num_timesteps"] == 96  # 32 from the older checkpoint + 64
    assert load_config(tmp_path).n_timesteps == 96


def test_resume_with_only_corrupt_checkpoints_leaves_the_config_alone(tmp_path, capsys):
    save_config(RunSpec("ppo").resolve(), tmp_path)
    before = (tmp_path / "config.yml").read_text()
    (tmp_path / "checkpoints").mkdir()
    with zipfile.ZipFile(tmp_path / "checkpoints" / "model_400_steps.zip", "w") as z:
        z.writestr("data", json.dumps({"num_timesteps": 400}))  # readable steps, no loadable policy
        z.writestr("policy.pth", b"\x80\x02garbage")
    with pytest.warns(UserWarning, match="skipping unloadable checkpoint"):
        assert main(["train", "--resume", str(tmp_path), "--timesteps", "900", "--no-progress"]) == 2
    assert "no readable checkpoint or model" in _one_line(capsys)
    assert (tmp_path / "config.yml").read_text() == before


def test_resume_refuses_a_total_the_run_already_reached(tmp_path, capsys):
    over = {"env_kwargs": FAST, "n_envs": 1, "n_steps": 32, "batch_size": 32, "n_epochs": 1}
    train(RunSpec("ppo", n_timesteps=32, overrides=over, eval_freq=32, n_eval_episodes=1), tmp_path)
    before = (tmp_path / "config.yml").read_text()
    assert main(["train", "--resume", str(tmp_path), "--timesteps", "16", "--no-progress"]) == 2
    assert "--timesteps must exceed the 32 steps" in _one_line(capsys)
    assert (tmp_path / "config.yml").read_text() == before


def test_more_pybullet_envs_than_memory_holds_are_refused_before_the_run_folder(tmp_path, capsys, monkeypatch):
    import agents.train
    from shapeball_env.envs import world_memory

    def no_worlds(*args, **kwargs):  # a missing check must not cost the machine 3,000 worlds
        raise RuntimeError("the envs were about to be built")

    monkeypatch.setattr(world_memory, "available_memory_bytes", lambda: 3 * 2**30)  # 3 GB
    monkeypatch.setattr(agents.train, "make_vec_env", no_worlds)
    run = tmp_path / "run"
    argv = ["train", "--algo", "ppo", "--n-envs", "3000", "--run-dir", str(run), "--no-progress"]
    assert main(argv) == 2
    line = _one_line(capsys)
    assert "num_envs=3001 PyBullet worlds need about" in line and "backend='analytic'" in line, line
    assert not run.exists()
