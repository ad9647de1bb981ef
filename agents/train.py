"""Train PPO, SAC or TQC on a shapeball env with periodic evaluation, checkpoints and resume.

A run folder holds everything about one run:
  config.yml            the exact, resolved configuration (algo, env id, seed, hyperparameters,
                        action map, HER, eval/checkpoint settings, library versions)
  model.zip             the final model; best_model.zip the best by periodic evaluation
  evaluations.npz       SB3 EvalCallback log: timesteps, episode returns, lengths, successes
  monitor/*.csv         training episodes (return r, length l, is_success)
  checkpoints/          model_<steps>_steps.zip (+ replay buffer for SAC/TQC), for ``resume``;
                        written to a temporary file and renamed, so an interrupted save leaves no
                        half-written checkpoint (and ``resume`` skips any file it cannot read)
  logs*/progress.csv    SB3's training diagnostics
Timesteps count env steps summed over the parallel envs.

``backend="analytic"`` trains on the batched analytic vector env (``agents.vec_adapter``: the YAML's
wrappers in their batched forms, ``VecMonitor``; ``n_envs`` worlds in one process; evaluation on
``n_eval_episodes`` analytic worlds); the model has the spaces of the single env with those wrappers,
so ``agents.loader`` runs it on the PyBullet env unchanged. A YAML ``normalize`` entry (rl-zoo3's:
``true`` or a kwargs string such as ``"dict(norm_obs=False, norm_reward=True)"``) wraps the training
env in ``VecNormalize``; its statistics are saved as ``vecnormalize.pkl`` (and with each checkpoint).
A ``residual`` or ``apf_bump`` action map starts from a zero-initialised output layer: the untrained
agent's deterministic action is 0, i.e. exactly the APF.
"""

from __future__ import annotations

import copy
import json
import os
import platform
import re
import warnings
import zipfile
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import yaml

import shapeball_env  # noqa: F401  (registers the env ids)
from shapeball_env.plugins import RUN_CONFIG_FILE as CONFIG_FILE

from . import hyperparams as hpmod

VECNORMALIZE_FILE = "vecnormalize.pkl"
RESIDUAL_MAPS = ("residual", "apf_bump")  # action maps whose action 0 is the APF: zero-initialised
HER_KWARGS = "dict(n_sampled_goal=4, goal_selection_strategy='future', copy_info_dict=True)"


@dataclass
class RunSpec:
    """Everything that defines a run; saved as ``config.yml`` beside the model."""

    algo: str
    env_id: str = "ShapeBall-v2"
    seed: int = 0
    n_timesteps: int | None = None  # None: the YAML's n_timesteps
    action: str | None = None  # None: the YAML's ActionMapWrapper action
    action_kwargs: dict[str, Any] = field(default_factory=dict)
    her: bool = False
    overrides: dict[str, Any] = field(default_factory=dict)
    hyperparams_file: str | None = None
    vec_env: str = "dummy"  # "dummy" | "subproc"
    backend: str = "pybullet"  # "pybullet" (vec_env of gym.make envs) | "analytic" (one batched vector env)
    n_envs: int | None = None  # None: the YAML's n_envs
    eval_freq: int = 2000  # env steps between evaluations
    n_eval_episodes: int = 4
    checkpoint_freq: int = 5000  # env steps between checkpoints
    torch_threads: int = 1
    hyperparams: dict[str, Any] = field(default_factory=dict)  # resolved entry (filled by resolve)

    def resolve(self) -> RunSpec:
        """Fill ``hyperparams`` from the YAML, the overrides, ``action`` and ``her``."""
        hp = hpmod.load(self.algo, self.env_id, self.hyperparams_file)
        hp.update(copy.deepcopy(self.overrides))
        if self.n_timesteps is not None:
            hp["n_timesteps"] = int(self.n_timesteps)
        hp["n_timesteps"] = int(float(hp["n_timesteps"]))
        if self.action is not None or self.action_kwargs:
            hp["env_wrapper"] = _set_action(hp.get("env_wrapper"), self.action, self.action_kwargs)
        if self.her:
            if self.algo == "ppo":
                raise ValueError("HER needs an off-policy algorithm (sac or tqc)")
            hp["replay_buffer_class"] = "HerReplayBuffer"
            hp.setdefault("replay_buffer_kwargs", HER_KWARGS)
        if self.n_envs is not None:
            hp["n_envs"] = int(self.n_envs)
        if self.vec_env not in ("dummy", "subproc"):
            raise ValueError(f"vec_env must be 'dummy' or 'subproc', got {self.vec_env!r}")
        if self.backend not in ("pybullet", "analytic"):
            raise ValueError(f"backend must be 'pybullet' or 'analytic', got {self.backend!r}")
        if self.her and self.backend == "analytic":
            raise ValueError("HER is not supported on the analytic backend (it relabels through a single env)")
        check_hyperparams(hp)
        self.hyperparams = hp
        return self

    def action_name(self) -> str:
        for name, kw in hpmod.wrapper_specs(self.hyperparams.get("env_wrapper")):
            if name.endswith("ActionMapWrapper"):
                return kw.get("action", "repulsor")
        return "env"

    def default_dir(self, root: str | Path = "runs") -> Path:
        tag = self.action_name() + ("_her" if self.her else "")
        return Path(root) / f"{self.algo}_{self.env_id}_{tag}_s{self.seed}"


# constructor arguments that must be numbers (ints where SB3 counts): checked before anything is written
_NUMBERS = {"gamma": float, "gae_lambda": float, "tau": float, "vf_coef": float, "max_grad_norm": float}
_COUNTS = {
    "n_timesteps": 1,
    "n_envs": 1,
    "n_steps": 1,
    "batch_size": 1,
    "n_epochs": 1,
    "buffer_size": 1,
    "learning_starts": 0,
    "gradient_steps": -1,
}


def check_hyperparams(hp: dict[str, Any]) -> None:
    """ValueError naming the key for a resolved entry SB3 would refuse deep inside (or take silently):
    counts that are not ints at or above their minimum (``n_timesteps``, ``n_envs`` >= 1), numbers that
    are not finite numbers, a ``learning_rate`` / ``clip_range`` that is neither a number nor ``lin_<number>``."""
    for key, low in _COUNTS.items():
        v = hp.get(key)
        if v is not None and (isinstance(v, bool) or not isinstance(v, int) or v < low):
            raise ValueError(f"hyperparameter {key} must be an integer >= {low}, got {v!r}")
    for key in _NUMBERS:
        v = hp.get(key)
        if v is not None and (isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v)):
            raise ValueError(f"hyperparameter {key} must be a finite number, got {v!r}")
    for key in ("learning_rate", "clip_range"):
        v = hp.get(key)
        if v is None or callable(v):
            continue
        text = v[4:] if isinstance(v, str) and v.startswith("lin_") else v
        try:
            ok = not isinstance(text, bool) and np.isfinite(float(text)) and float(text) > 0
        except (TypeError, ValueError):
            ok = False
        if not ok or (isinstance(v, str) and not v.startswith("lin_")):
            raise ValueError(
                f"hyperparameter {key} must be a positive number or 'lin_<number>' (linear schedule), got {v!r}"
            )


def _set_action(wrappers, action: str | None, action_kwargs: dict) -> list:
    specs = hpmod.wrapper_specs(wrappers)
    out, found = [], False
    for name, kw in specs:
        if name.endswith("ActionMapWrapper"):
            found = True
            kw = ({"action": action} if action is not None else dict(kw)) | dict(action_kwargs)
        out.append({name: kw} if kw else name)
    if not found:
        kw = {"action": action or "repulsor"} | dict(action_kwargs)
        out.insert(0, {"agents.wrappers.ActionMapWrapper": kw})
    return out


# -- envs -----------------------------------------------------------------------------------------
def make_env(
    env_id: str,
    env_kwargs: dict | None,
    wrappers,
    seed: int | None = None,
    monitor_file: str | None = None,
    append_monitor: bool = False,
    **make_kwargs,
) -> gym.Env:
    """gym.make(env_id, **env_kwargs), then the YAML's wrappers in order, then SB3's Monitor."""
    from stable_baselines3.common.monitor import Monitor

    env = gym.make(env_id, **(env_kwargs or {}), **make_kwargs)
    env = apply_wrappers(env, wrappers)
    env = Monitor(
        env,
        monitor_file,
        info_keywords=("is_success",) if _reports_success(env.unwrapped.task) else (),
        override_existing=not append_monitor,
    )
    if seed is not None:
        env.reset(seed=seed)
        env.action_space.seed(seed)
    return env


def apply_wrappers(env: gym.Env, wrappers) -> gym.Env:
    for name, kw in hpmod.wrapper_specs(wrappers):
        env = hpmod.resolve(name)(env, **kw)
    return env


def _reports_success(task) -> bool:
    """Whether an env of ``task`` puts ``is_success`` in its info (``Task.reports_success``)."""
    return bool(task.reports_success)


def make_vec_env(
    spec: RunSpec,
    n_envs: int,
    seed: int,
    monitor_dir: Path | None,
    append_monitor: bool = False,
    vec_env: str | None = None,
):
    """DummyVecEnv or SubprocVecEnv of ``n_envs`` seeded copies (seed + rank)."""
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    hp = spec.hyperparams
    if monitor_dir is not None:
        Path(monitor_dir).mkdir(parents=True, exist_ok=True)
    fns = []
    for rank in range(n_envs):
        mon = str(monitor_dir / f"{rank}") if monitor_dir is not None else None
        fns.append(
            _EnvFactory(spec.env_id, hp.get("env_kwargs"), hp.get("env_wrapper"), seed + rank, mon, append_monitor)
        )
    kind = vec_env or spec.vec_env
    return SubprocVecEnv(fns, start_method="forkserver") if kind == "subproc" and n_envs > 1 else DummyVecEnv(fns)


def make_analytic_env(spec: RunSpec, n_envs: int, seed: int, monitor_file: Path | None):
    """The analytic vector env with the YAML's wrappers (batched) and a ``VecMonitor``."""
    from stable_baselines3.common.vec_env import VecMonitor

    from .vec_adapter import make_analytic_vec_env

    hp = spec.hyperparams
    env = make_analytic_vec_env(spec.env_id, n_envs, hp.get("env_kwargs"), hp.get("env_wrapper"), seed)
    has_success = _reports_success(env.unwrapped.venv.task)  # the vector env under the SB3VecAdapter
    if monitor_file is not None:
        Path(monitor_file).parent.mkdir(parents=True, exist_ok=True)
    return VecMonitor(
        env, str(monitor_file) if monitor_file else None, info_keywords=("is_success",) if has_success else ()
    )


def normalize_kwargs(hp: dict) -> dict | None:
    """VecNormalize kwargs from the YAML's ``normalize`` (None: no normalisation)."""
    value = hp.get("normalize")
    if not value:
        return None
    if value is True:
        return {}
    return hpmod.policy_kwargs(value)


def build_model(spec: RunSpec, env, verbose: int = 0):
    """A fresh model of the resolved spec on ``env``; a residual map's output layer is zeroed (the APF)."""
    hp = spec.hyperparams
    model = algo_class(spec.algo)(
        hp["policy"], env, seed=spec.seed, verbose=verbose, device="cpu", **hpmod.algo_kwargs(hp)
    )
    if spec.action_name() in RESIDUAL_MAPS:
        zero_output_layer(model)
    return model


def zero_output_layer(model) -> None:
    """Zero the weights and bias of the policy's action-mean layer: the deterministic action is 0."""
    import torch

    layer = model.policy.action_net if hasattr(model.policy, "action_net") else model.actor.mu
    with torch.no_grad():
        layer.weight.zero_()
        layer.bias.zero_()


@dataclass
class _EnvFactory:
    """Picklable env constructor for SubprocVecEnv."""

    env_id: str
    env_kwargs: dict | None
    wrappers: Any
    seed: int
    monitor_file: str | None
    append_monitor: bool

    def __call__(self):
        import agents.wrappers  # noqa: F401  (a fresh worker process)

        return make_env(self.env_id, self.env_kwargs, self.wrappers, self.seed, self.monitor_file, self.append_monitor)


# -- algorithms -----------------------------------------------------------------------------------
def algo_class(algo: str):
    if algo == "ppo":
        from stable_baselines3 import PPO

        return PPO
    if algo == "sac":
        from stable_baselines3 import SAC

        return SAC
    if algo == "tqc":
        from sb3_contrib import TQC

        return TQC
    raise ValueError(f"unknown algo {algo!r}; choose one of {list(hpmod.ALGOS)}")


class _Progress:
    """tqdm progress bar as an SB3 callback (SB3's own needs ``rich``)."""

    def __new__(cls, total: int, initial: int):
        from stable_baselines3.common.callbacks import BaseCallback
        from tqdm.auto import tqdm

        class Progress(BaseCallback):
            def _on_training_start(self):
                self.bar = tqdm(total=total, initial=initial, unit="step", dynamic_ncols=True, mininterval=5.0)

            def _on_step(self):
                self.bar.update(self.training_env.num_envs)
                return True

            def _on_training_end(self):
                self.bar.close()

        return Progress()


def _callbacks(spec: RunSpec, run_dir: Path, n_envs: int, done_steps: int, progress: bool, eval_env):
    from stable_baselines3.common.callbacks import EvalCallback

    ev = EvalCallback(
        eval_env,
        n_eval_episodes=spec.n_eval_episodes,
        eval_freq=max(spec.eval_freq // n_envs, 1),
        log_path=str(run_dir),
        best_model_save_path=str(run_dir),
        deterministic=True,
        verbose=0,
    )
    old = run_dir / "evaluations.npz"
    if done_steps and old.exists():  # resume: keep the earlier evaluations in the log
        with np.load(old) as z:
            ev.evaluations_timesteps = list(z["timesteps"])
            ev.evaluations_results = [list(r) for r in z["results"]]
            ev.evaluations_length = [list(r) for r in z["ep_lengths"]]
            if "successes" in z:
                ev.evaluations_successes = [list(r) for r in z["successes"]]
            ev.best_mean_reward = float(np.max(np.mean(z["results"], axis=1))) if len(z["results"]) else -np.inf
    ck = _atomic_checkpoints()(
        save_freq=max(spec.checkpoint_freq // n_envs, 1),
        save_path=str(run_dir / "checkpoints"),
        name_prefix="model",
        save_replay_buffer=spec.algo != "ppo",
    )
    cbs = [ev, ck]
    if progress:
        cbs.append(_Progress(spec.hyperparams["n_timesteps"], done_steps))
    return cbs


def atomic_save(save, path: str | Path) -> Path:
    """``save(tmp)`` into a temporary file beside ``path``, then rename it into place."""
    path = Path(path)
    tmp = path.with_name(f".{path.stem}.partial{path.suffix}")
    try:
        save(tmp)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return path


def _atomic_checkpoints():
    """SB3's CheckpointCallback writing each file atomically (replay buffer first, then the model)."""
    from stable_baselines3.common.callbacks import CheckpointCallback

    class AtomicCheckpointCallback(CheckpointCallback):
        def _on_step(self) -> bool:
            if self.n_calls % self.save_freq == 0:
                if self.save_replay_buffer and getattr(self.model, "replay_buffer", None) is not None:
                    atomic_save(self.model.save_replay_buffer, self._checkpoint_path("replay_buffer_", extension="pkl"))
                norm = self.model.get_vec_normalize_env()
                if norm is not None:
                    atomic_save(norm.save, self._checkpoint_path("vecnormalize_", extension="pkl"))
                atomic_save(self.model.save, self._checkpoint_path(extension="zip"))
            return True

    return AtomicCheckpointCallback


def save_config(spec: RunSpec, run_dir: Path) -> Path:
    import stable_baselines3
    import torch

    data = asdict(spec)
    data["versions"] = {
        "python": platform.python_version(),
        "stable_baselines3": stable_baselines3.__version__,
        "torch": str(torch.__version__),
        "gymnasium": gym.__version__,
        "shapeball": shapeball_env.__version__,
    }
    return atomic_save(lambda tmp: tmp.write_text(yaml.safe_dump(data, sort_keys=False)), run_dir / CONFIG_FILE)


def load_config(run_dir: str | Path) -> RunSpec:
    path = Path(run_dir) / CONFIG_FILE
    if not path.is_file():
        raise FileNotFoundError(f"{run_dir} is not a run folder: it has no {CONFIG_FILE}")
    try:
        data = yaml.safe_load(path.read_text())
        data.pop("versions", None)
        return RunSpec(**data)
    except (yaml.YAMLError, AttributeError, TypeError) as e:
        raise ValueError(f"{path} is not a valid run config: {e}") from None


def train(spec: RunSpec, run_dir: str | Path | None = None, progress: bool = False, verbose: int = 0):
    """Train from scratch into ``run_dir`` (default ``runs/<algo>_<env>_<action>_s<seed>``, git-ignored).

    Returns the model."""
    spec.resolve()
    run_dir = Path(run_dir) if run_dir is not None else spec.default_dir()
    if (run_dir / "model.zip").exists() or (run_dir / "checkpoints").exists():
        raise FileExistsError(f"{run_dir} already holds a run; use resume() / --resume, or another folder")
    check_memory(spec)
    run_dir.mkdir(parents=True, exist_ok=True)
    save_config(spec, run_dir)
    return _learn(spec, run_dir, None, progress, verbose)


def check_memory(spec: RunSpec) -> None:
    """ValueError if the PyBullet backend's ``n_envs`` training worlds and its evaluation world would not
    fit in the available memory (``shapeball_env.envs.world_memory``; the analytic backend is not limited)."""
    if spec.backend != "pybullet":
        return
    from shapeball_env.envs.env_config import env_config
    from shapeball_env.envs.world_memory import check_pybullet_worlds

    preset = env_config((spec.hyperparams.get("env_kwargs") or {}).get("config")).preset
    check_pybullet_worlds(int(spec.hyperparams.get("n_envs", 1)) + 1, preset)


def latest_checkpoint(run_dir: str | Path) -> tuple[Path, int] | None:
    """(path, steps) of the newest readable checkpoint; unreadable ones (an interrupted save) are
    skipped with a warning."""
    found = []
    for p in (Path(run_dir) / "checkpoints").glob("model_*_steps.zip"):
        m = re.fullmatch(r"model_(\d+)_steps\.zip", p.name)
        if m:
            found.append((p, int(m.group(1))))
    for p, steps in sorted(found, key=lambda c: -c[1]):
        if _readable(p):
            return p, steps
        warnings.warn(f"skipping unreadable checkpoint {p}", stacklevel=2)
    return None


def resume(run_dir: str | Path, n_timesteps: int | None = None, progress: bool = False, verbose: int = 0):
    """Continue a run from its newest loadable checkpoint (or its final model, if it trained further)
    up to ``n_timesteps`` in total (default: the configured total); the replay buffer is restored for
    SAC/TQC. A checkpoint that cannot be loaded (truncated, or corrupt inside) is skipped with a
    warning for the next newest. Everything is checked before ``config.yml`` is rewritten."""
    run_dir = Path(run_dir)
    spec = load_config(run_dir)
    check_memory(spec)
    path = _resumable(run_dir)
    done = zip_timesteps(path)
    if n_timesteps is not None:
        if int(n_timesteps) <= done:
            raise ValueError(f"--timesteps must exceed the {done} steps {path} was trained for, got {n_timesteps}")
        spec.n_timesteps = int(n_timesteps)
        spec.hyperparams["n_timesteps"] = int(n_timesteps)
        save_config(spec, run_dir)
    return _learn(spec, run_dir, path, progress, verbose)


def _resumable(run_dir: Path) -> Path:
    """The newest model of the run that loads: its checkpoints and its final ``model.zip`` (preferred
    over a checkpoint only when it trained further), newest first; FileNotFoundError if none does."""
    candidates = []
    for p in (run_dir / "checkpoints").glob("model_*_steps.zip"):
        m = re.fullmatch(r"model_(\d+)_steps\.zip", p.name)
        if m:
            candidates.append((int(m.group(1)), 0, p))
    final = run_dir / "model.zip"
    if final.exists() and _readable(final):
        candidates.append((zip_timesteps(final), -1, final))  # a tie goes to the checkpoint
    for _, _, p in sorted(candidates, key=lambda c: (-c[0], c[1])):
        if _loadable(p):
            return p
        warnings.warn(f"skipping unloadable checkpoint {p}", stacklevel=3)
    raise FileNotFoundError(f"{run_dir} has no readable checkpoint or model to resume from")


def _loadable(path: Path) -> bool:
    """Whether SB3 can read every part of the zip (CRCs, its data, parameters and tensors)."""
    import pickle

    from stable_baselines3.common.save_util import load_from_zip_file

    try:
        with zipfile.ZipFile(path) as z:
            if z.testzip() is not None:
                return False
        data, params, _ = load_from_zip_file(path, device="cpu")
        return data is not None and bool(params)
    except (OSError, zipfile.BadZipFile, KeyError, ValueError, RuntimeError, EOFError, pickle.UnpicklingError):
        return False


def _readable(path: Path) -> bool:
    try:
        zip_timesteps(path)
        return True
    except (OSError, zipfile.BadZipFile, KeyError, ValueError):
        return False


def zip_timesteps(path: Path) -> int:
    """num_timesteps saved in an SB3 zip (without building the model)."""
    with zipfile.ZipFile(path) as z:
        return int(json.loads(z.read("data").decode()).get("num_timesteps", 0))


def _learn(spec: RunSpec, run_dir: Path, from_path: Path | None, progress: bool, verbose: int):
    import torch
    from stable_baselines3.common.logger import configure

    torch.set_num_threads(max(1, spec.torch_threads))
    hp = spec.hyperparams
    n_envs = int(hp.get("n_envs", 1))
    total = int(hp["n_timesteps"])
    cls = algo_class(spec.algo)
    done = zip_timesteps(from_path) if from_path is not None else 0
    seed = spec.seed + done  # fresh episodes after a resume
    if spec.backend == "analytic":
        tag = "" if not done else f"_resume_{done}"
        env = make_analytic_env(spec, n_envs, seed * 1_000_003, run_dir / "monitor" / f"train{tag}")
        eval_env = make_analytic_env(
            spec, spec.n_eval_episodes, (spec.seed + 10_000 + done) * 1_000_003, run_dir / "monitor_eval" / f"eval{tag}"
        )
    else:
        env = make_vec_env(spec, n_envs, seed, run_dir / "monitor", append_monitor=done > 0)
        eval_env = make_vec_env(
            spec, 1, spec.seed + 10_000 + done, run_dir / "monitor_eval", append_monitor=done > 0, vec_env="dummy"
        )
    env, eval_env = _normalize(spec, run_dir, env, eval_env, from_path, done)
    if from_path is None:
        model = build_model(spec, env, verbose)
    else:
        model = cls.load(from_path, env=env, device="cpu")
        buf = run_dir / "checkpoints" / f"model_replay_buffer_{done}_steps.pkl"
        if spec.algo != "ppo" and buf.exists():
            model.load_replay_buffer(buf)
    model.set_logger(
        configure(
            str(run_dir / ("logs" if not done else f"logs_resume_{done}")), ["csv"] + (["stdout"] if verbose else [])
        )
    )
    remaining = total - done
    if remaining > 0:
        model.learn(
            remaining,
            callback=_callbacks(spec, run_dir, n_envs, done, progress, eval_env),
            reset_num_timesteps=from_path is None,
        )
    atomic_save(model.save, run_dir / "model.zip")
    if model.get_vec_normalize_env() is not None:
        atomic_save(model.get_vec_normalize_env().save, run_dir / VECNORMALIZE_FILE)
    env.close()
    eval_env.close()
    return model


def _normalize(spec: RunSpec, run_dir: Path, env, eval_env, from_path: Path | None, done: int):
    """VecNormalize the training env (statistics restored on resume) and, frozen, the eval env."""
    kw = normalize_kwargs(spec.hyperparams)
    if kw is None:
        return env, eval_env
    from stable_baselines3.common.vec_env import VecNormalize

    saved = run_dir / "checkpoints" / f"model_vecnormalize_{done}_steps.pkl"
    if from_path is not None and from_path.name == "model.zip":
        saved = run_dir / VECNORMALIZE_FILE
    env = VecNormalize.load(str(saved), env) if from_path is not None and saved.exists() else VecNormalize(env, **kw)
    eval_env = VecNormalize(eval_env, training=False, **{**kw, "norm_reward": False})
    return env, eval_env
