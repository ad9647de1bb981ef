"""Resolve a policy spec to an object with SB3's ``predict(obs, state, episode_start, deterministic)``.

``load_policy(spec, env)`` accepts:

- ``"random"``: uniform samples of the env's action space (seeded per episode by the harness).
- ``"zero"``: a flat surface (the action space's low bound = 0 mm).
- a name in ``plugins.POLICIES``, optionally ``"name:arg"``: ``"apf"`` (or ``"apf:table2"``), the
  paper's controller, provided by the baselines package (Table I; on a multi-ball env the centralised
  APF, Table II on formation), or whatever another installed package provides.
- a run folder of ``shapeball train`` (or a zip with ``config.yml`` beside it or one folder up), or
  an rl-zoo3 log folder (``logs/ppo/ShapeBall-v2_1``, or a model zip in it: ``zoo_run``): the
  "train" loader of ``plugins.RUN_LOADERS`` (agents), which replays the run's observation scaling,
  action map and VecNormalize.
- ``"path/to/model.zip"``: a Stable-Baselines3 / sb3-contrib model; the algorithm is read from the
  zip's ``data`` (its policy class's module, or for PPO / A2C / TRPO their saved hyperparameters) or given as
  ``"sac:path/to/model.zip"``. VecNormalize statistics are applied to observations only when named
  (``vecnormalize="stats.pkl"``); nothing found beside a model is loaded on its own.
  Actions are rescaled linearly from the model's Box to the env's Box where they differ (a model
  trained under ``RescaleAction(env, -1, 1)`` or through ``SB3VecAdapter``), and goal Dict
  observations flattened where the model expects a Box: to ``[observation, desired_goal]``
  (``shapeball_env.flat_observation``, what ``SB3VecAdapter`` trains on) or, for a model of that
  size, Gymnasium's ``spaces.flatten`` (trained under ``FlattenObservation``).
- any object with ``predict`` (returned as is), or a plain callable ``obs -> action`` (wrapped).

SB3 and sb3-contrib are imported only when a ``.zip`` is loaded.

**Model files are code.** An SB3 zip holds pickled objects, a VecNormalize file is a pickle and a
run's ``config.yml`` names classes to import: loading one runs whatever its author put in it. Load
only files you trust. For models shipped to you, ``allow_list="SHA256SUMS"`` (``sha256sum`` format,
from a source you trust) checks every model file's SHA-256 before anything in it is read: each file
is read once into memory, those bytes are hashed and loaded (``model_files``), so a file swapped on
disk after the check is not what runs. A path that is not a regular file (a FIFO, a device) is refused.
"""

from __future__ import annotations

import copy
import io
import json
import pickle
import re
import zipfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from gymnasium import spaces

from ..flat_observation import flat_goal_space, flatten_goal
from ..model_files import allow_list_of, read_checked, sha256_of  # noqa: F401 (sha256_of: kept importable here)
from ..plugins import BUILTIN_POLICIES, POLICIES, RUN_CONFIG_FILE, RUN_LOADERS

# module segment of the saved policy class -> (package, class name)
_ALGOS = {
    "ppo": ("stable_baselines3", "PPO"),
    "sac": ("stable_baselines3", "SAC"),
    "td3": ("stable_baselines3", "TD3"),
    "a2c": ("stable_baselines3", "A2C"),
    "ddpg": ("stable_baselines3", "DDPG"),
    "dqn": ("stable_baselines3", "DQN"),
    "tqc": ("sb3_contrib", "TQC"),
    "trpo": ("sb3_contrib", "TRPO"),
    "ars": ("sb3_contrib", "ARS"),
    "qrdqn": ("sb3_contrib", "QRDQN"),
    "ppo_recurrent": ("sb3_contrib", "RecurrentPPO"),
    "recurrentppo": ("sb3_contrib", "RecurrentPPO"),
    "ppo_mask": ("sb3_contrib", "MaskablePPO"),
    "crossq": ("sb3_contrib", "CrossQ"),
}
BUILTIN = BUILTIN_POLICIES


class RandomPolicy:
    """Uniform random actions from ``action_space``; ``seed(s)`` makes a run reproducible."""

    def __init__(self, action_space: spaces.Space, seed: int | None = None):
        self.action_space = copy.deepcopy(action_space)  # its own RNG: seeding it leaves the env's alone
        self.seed(seed)

    def seed(self, seed: int | None) -> None:
        self.action_space.seed(seed)

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        return self.action_space.sample(), state


class ZeroPolicy:
    """Always the action space's low bound: a flat surface (0 mm) on shapeball envs."""

    def __init__(self, action_space: spaces.Box):
        self.action = np.asarray(action_space.low, dtype=action_space.dtype).copy()

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        return self.action.copy(), state


class CallablePolicy:
    """Wrap ``fn(obs) -> action`` as an SB3-style policy."""

    def __init__(self, fn: Callable[[Any], Any]):
        self.fn = fn

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        return np.asarray(self.fn(observation)), state


class SB3Policy:
    """An SB3 model adapted to a shapeball env's spaces (observation flattening / normalisation,
    linear action rescaling from the model's Box to the env's Box)."""

    def __init__(self, model, env_observation_space: spaces.Space, env_action_space: spaces.Box, obs_normalizer=None):
        self.model, self.obs_normalizer = model, obs_normalizer
        self.env_obs_space, self.env_action_space = env_observation_space, env_action_space
        self.flatten = _flattener(env_observation_space, model.observation_space)
        if obs_normalizer is not None:
            _check_normalizer(obs_normalizer, model.observation_space)
        ma = model.action_space
        if ma.shape != env_action_space.shape and int(np.prod(ma.shape)) != int(np.prod(env_action_space.shape)):
            raise ValueError(
                f"the model acts in a {ma.shape} space, the env in {env_action_space.shape}: it was trained "
                "through an action map (agents/); load its run folder, with its config.yml"
            )
        self.rescale = (
            isinstance(ma, spaces.Box)
            and isinstance(env_action_space, spaces.Box)
            and not (np.allclose(ma.low, env_action_space.low) and np.allclose(ma.high, env_action_space.high))
        )

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        obs = self.flatten(observation) if self.flatten is not None else observation
        if self.obs_normalizer is not None:
            obs = self.obs_normalizer.normalize_obs(obs)
        action, state = self.model.predict(obs, state=state, episode_start=episode_start, deterministic=deterministic)
        if self.rescale:
            ma, ea = self.model.action_space, self.env_action_space
            a = np.clip(np.asarray(action, dtype=np.float64), ma.low, ma.high)
            action = (ea.low + (a - ma.low) * (ea.high - ea.low) / (ma.high - ma.low)).astype(ea.dtype)
        return np.asarray(action).reshape(self.env_action_space.shape), state


def _flattener(env_space: spaces.Space, model_space: spaces.Space) -> Callable[[Any], np.ndarray] | None:
    """How to give a Box model the env's Dict observation: ``flat_observation.flatten_goal`` (the
    form ``SB3VecAdapter`` trains on), or Gymnasium's ``spaces.flatten`` for a model trained under
    ``FlattenObservation``, told apart by the model's size; None where no flattening is needed."""
    if not isinstance(env_space, spaces.Dict) or isinstance(model_space, spaces.Dict):
        return None
    shape = tuple(model_space.shape or ())
    if shape == flat_goal_space(env_space).shape:
        return flatten_goal
    if shape == (spaces.flatdim(env_space),):
        return lambda observation: np.asarray(spaces.flatten(env_space, observation))
    raise ValueError(
        f"the model takes observations of shape {shape}, the env's flatten to "
        f"{flat_goal_space(env_space).shape} ([observation, desired_goal]) or ({spaces.flatdim(env_space)},) "
        "(FlattenObservation): the env observes differently from the model's (e.g. heights: pass the training "
        "env's config, such as --config '{\"observe_heights\": false}')"
    )


def _check_normalizer(normalizer, model_space: spaces.Space) -> None:
    """ValueError unless the VecNormalize statistics are for the model's observations."""
    rms = getattr(normalizer, "obs_rms", None)
    if rms is None or isinstance(model_space, spaces.Dict) or not getattr(normalizer, "norm_obs", True):
        return
    if tuple(rms.mean.shape) != tuple(model_space.shape or ()):
        raise ValueError(
            f"the VecNormalize statistics are for observations of shape {tuple(rms.mean.shape)}, the model takes "
            f"{tuple(model_space.shape or ())}: pass the statistics saved with this model"
        )


def policy_name(spec: Any) -> str:
    """A short display name for a spec: ``"apf"``, the zip's stem, or the object's class name."""
    if isinstance(spec, str):
        if spec.split(":")[0] in _names():
            return spec
        path = Path(spec.split(":", 1)[1] if _has_algo_prefix(spec) else spec)
        zoo = zoo_run(path) if path.suffix == ".zip" and path.is_file() else None
        if zoo is not None:  # an rl-zoo3 log folder's
            final = zoo[0].name == path.stem
            return path.parent.name if final else f"{path.parent.name}.{path.stem}"
        if path.stem in ("model", "best_model") or path.parent.name == "checkpoints":  # a file of a training run
            run = path.parent.parent if path.parent.name == "checkpoints" else path.parent
            return f"{run.name}.{path.stem}"
        return path.stem
    return getattr(spec, "name", type(spec).__name__)


def load_policy(
    spec: Any, env, *, vecnormalize: str | Path | None = None, allow_list: str | Path | None = None, **kwargs
):
    """An object with ``predict`` for ``env`` (see the module docstring for what ``spec`` may be).

    vecnormalize: a VecNormalize pickle to apply to a zip's observations (code: only if trusted).
    allow_list: a ``sha256sum``-format file; every model file read must be listed in it.
    ``kwargs`` go to the plugin's factory for a name (``APFPolicy.from_env`` for ``"apf"``) and to the
    algorithm's ``load`` for zips."""
    if hasattr(spec, "predict"):
        return spec
    if callable(spec) and not isinstance(spec, str):
        return CallablePolicy(spec)
    if not isinstance(spec, str):
        raise TypeError(
            f"a policy must be a name, a .zip path, an object with predict, or a callable; got {type(spec).__name__}"
        )
    if spec == "random":
        return RandomPolicy(env.action_space)
    if spec == "zero":
        return ZeroPolicy(env.action_space)
    head, _, arg = spec.partition(":")  # names are case-sensitive; the argument is passed as written
    if head in POLICIES.names():
        return POLICIES.factory(head)(env, arg or None, **kwargs)
    algo, file = spec.split(":", 1) if _has_algo_prefix(spec) else (None, spec)
    path = Path(file)
    if not path.exists() and path.with_suffix(".zip").exists():
        path = path.with_suffix(".zip")
    if not path.exists():
        raise FileNotFoundError(f"policy {spec!r}: no such file (and not one of {', '.join(_names())})")
    if _is_run(path):
        if vecnormalize:
            raise ValueError(
                f"policy {spec!r} is a training run, which loads its own vecnormalize.pkl where it normalised "
                "observations; vecnormalize (--vecnormalize) is for a plain model zip"
            )
        return RUN_LOADERS.factory("train")(path, env, allow_list=allow_list)
    allowed = allow_list_of(allow_list)
    data = read_checked(path, allowed)  # loaded from these bytes: the file is not opened again
    stats = read_checked(vecnormalize, allowed) if vecnormalize else None
    model = load_model(data, algo or algorithm_of(data, path), path, **kwargs)
    return SB3Policy(model, env.observation_space, env.action_space, _vecnormalize(stats))


def load_model(model: bytes, algo: str, name: str | Path = "model", **kwargs):
    """The SB3 / sb3-contrib model of algorithm ``algo`` (a key of ``_ALGOS``) in the zip's bytes
    ``model`` (read and checked by ``model_files.read_checked``; ``name`` for messages), on the CPU;
    off-policy models without their replay buffer (inference only: HER's would need the training
    env). ``kwargs`` go to the algorithm's ``load``. A zip is code: load only trusted ones."""
    algo = algo.lower()
    if algo not in _ALGOS:
        raise ValueError(f"unknown algorithm {algo!r} for {name}; give it as one of {sorted(_ALGOS)}:path.zip")
    package, cls_name = _ALGOS[algo]
    import importlib

    cls = getattr(importlib.import_module(package), cls_name)
    if algo in ("sac", "td3", "ddpg", "dqn", "tqc", "qrdqn", "crossq") and "custom_objects" not in kwargs:
        kwargs["custom_objects"] = {"buffer_size": 1, "replay_buffer_kwargs": {}, "replay_buffer_class": None}
    try:
        return cls.load(io.BytesIO(model), device="cpu", **kwargs)
    except (zipfile.BadZipFile, KeyError, EOFError, RuntimeError, pickle.UnpicklingError) as e:
        raise ValueError(f"{name}: cannot load the {cls_name} model ({type(e).__name__}: {e})") from None


def algorithm_of(model: str | Path | bytes, name: str | Path | None = None) -> str:
    """The algorithm of an SB3 zip (its path, or its bytes with ``name`` for messages), from the
    module of its saved ``policy_class`` (e.g. ``sac``)."""
    if not isinstance(model, bytes):
        name, model = model, read_checked(model)
    try:
        with zipfile.ZipFile(io.BytesIO(model)) as z:
            data = json.loads(z.read("data").decode())
    except (zipfile.BadZipFile, KeyError, UnicodeDecodeError, json.JSONDecodeError, IsADirectoryError) as e:
        raise ValueError(f"{name}: not a Stable-Baselines3 model zip ({type(e).__name__}: {e})") from None
    module = str(data.get("policy_class", {}).get("__module__", ""))
    parts = module.split(".")  # e.g. stable_baselines3.sac.policies, sb3_contrib.ppo_recurrent.policies
    for part in parts[1:]:
        if part in _ALGOS:
            return part
    # on-policy algorithms share stable_baselines3.common.policies: tell them by their saved hyperparameters
    if "recurrent" in module:
        return "ppo_recurrent"
    for algo, key in (("trpo", "cg_max_steps"), ("ppo", "clip_range"), ("a2c", "gae_lambda")):
        if key in data:
            return algo
    raise ValueError(f"{name}: cannot tell the algorithm from policy class module {module!r}; pass 'algo:{name}'")


def _is_run(path: Path) -> bool:
    """A folder or zip written by ``shapeball train`` (it has ``RUN_CONFIG_FILE`` beside it) or by
    rl-zoo3 (``zoo_run``)."""
    folders = [path] if path.is_dir() else [path.parent, path.parent.parent]
    return any((f / RUN_CONFIG_FILE).exists() for f in folders) or zoo_run(path) is not None


ZOO_FILES = (RUN_CONFIG_FILE, "args.yml")  # what rl-zoo3 writes into <log folder>/<env id>/


def zoo_run(path: str | Path) -> tuple[Path, Path] | None:
    """(params folder, model zip) of an rl-zoo3 log folder (``logs/ppo/ShapeBall-v2_1``), of a model
    zip in it (``ShapeBall-v2.zip``, ``best_model.zip``, ``rl_model_<n>_steps.zip``) or of its params
    folder (``ShapeBall-v2/``, holding ``config.yml`` and ``args.yml``); None for anything else. A
    folder without a model gives a ``FileNotFoundError``. The folder's final model is preferred."""
    p = Path(path)

    def params(folder: Path) -> bool:
        return folder.is_dir() and all((folder / f).is_file() for f in ZOO_FILES)

    if params(p):
        p = p.parent / f"{p.name}.zip" if (p.parent / f"{p.name}.zip").exists() else p.parent
    if p.suffix == ".zip":
        found = [p.parent / p.stem] if params(p.parent / p.stem) else []
        if not found and (p.stem == "best_model" or re.fullmatch(r"rl_model_\d+_steps", p.stem)):
            found = [f for f in p.parent.iterdir() if params(f)]
        return (found[0], p) if len(found) == 1 and p.is_file() else None
    if not p.is_dir():
        return None
    found = [f for f in p.iterdir() if params(f)]
    if len(found) != 1:
        return None
    for model in (p / f"{found[0].name}.zip", p / "best_model.zip"):
        if model.is_file():
            return found[0], model
    raise FileNotFoundError(f"{p} is an rl-zoo3 log folder without {found[0].name}.zip or best_model.zip")


def _names() -> list[str]:
    """Every policy name ``load_policy`` takes: the built-in ones and the plugins'."""
    return [*BUILTIN, *POLICIES.names()]


def _has_algo_prefix(spec: str) -> bool:
    head = spec.split(":", 1)[0].lower()
    return ":" in spec and head in _ALGOS


def _vecnormalize(data: bytes | None):
    """The VecNormalize pickled in ``data``, the file the user named (a pickle: it runs code), or None."""
    if data is None:
        return None
    vn = pickle.loads(data)  # noqa: S301 - named by the user, documented as code
    vn.training = False
    return vn
