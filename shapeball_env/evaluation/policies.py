"""Resolve a policy spec to an object with SB3's ``predict(obs, state, episode_start, deterministic)``.

``load_policy(spec, env)`` accepts:

- ``"random"``: uniform samples of the env's action space (seeded per episode by the harness).
- ``"zero"``: a flat surface (the action space's low bound = 0 mm).
- a name in ``plugins.POLICIES``, optionally ``"name:arg"``: ``"apf"`` (or ``"apf:table2"``), the
  paper's controller, provided by the baselines package (Table I; on a multi-ball env the centralised
  APF, Table II on formation), or whatever another installed package provides.
- a run folder of ``shapeball train`` (or a zip with ``config.yml`` beside it or one folder up): the
  "train" loader of ``plugins.RUN_LOADERS`` (agents), which replays the run's observation scaling
  and action map.
- ``"path/to/model.zip"``: a Stable-Baselines3 / sb3-contrib model; the algorithm is read from the
  zip's ``data`` (its policy class's module, or for PPO / A2C / TRPO their saved hyperparameters) or given as
  ``"sac:path/to/model.zip"``. VecNormalize statistics are applied to observations only when named
  (``vecnormalize="stats.pkl"``); nothing found beside a model is loaded on its own.
  Actions are rescaled linearly from the model's Box to the env's Box where they differ (a model
  trained under ``RescaleAction(env, -1, 1)``), and Dict observations flattened where the model
  expects a Box (trained under ``FlattenObservation``).
- any object with ``predict`` (returned as is), or a plain callable ``obs -> action`` (wrapped).

SB3 and sb3-contrib are imported only when a ``.zip`` is loaded.

**Model files are code.** An SB3 zip holds pickled objects, a VecNormalize file is a pickle and a
run's ``config.yml`` names classes to import: loading one runs whatever its author put in it. Load
only files you trust. For models shipped to you, ``allow_list="SHA256SUMS"`` (``sha256sum`` format,
from a source you trust) checks every model file's SHA-256 before anything in it is read.
"""

from __future__ import annotations

import copy
import hashlib
import json
import pickle
import zipfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from gymnasium import spaces

from ..plugins import POLICIES, RUN_CONFIG_FILE, RUN_LOADERS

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
BUILTIN = ("random", "zero")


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
        self.flatten = isinstance(env_observation_space, spaces.Dict) and not isinstance(
            model.observation_space, spaces.Dict
        )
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
        obs = spaces.flatten(self.env_obs_space, observation) if self.flatten else observation
        if self.obs_normalizer is not None:
            obs = self.obs_normalizer.normalize_obs(obs)
        action, state = self.model.predict(obs, state=state, episode_start=episode_start, deterministic=deterministic)
        if self.rescale:
            ma, ea = self.model.action_space, self.env_action_space
            a = np.clip(np.asarray(action, dtype=np.float64), ma.low, ma.high)
            action = (ea.low + (a - ma.low) * (ea.high - ea.low) / (ma.high - ma.low)).astype(ea.dtype)
        return np.asarray(action).reshape(self.env_action_space.shape), state


def policy_name(spec: Any) -> str:
    """A short display name for a spec: ``"apf"``, the zip's stem, or the object's class name."""
    if isinstance(spec, str):
        if spec.lower().split(":")[0] in _names():
            return spec.lower()
        path = Path(spec.split(":", 1)[1] if _has_algo_prefix(spec) else spec)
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
    name = spec.lower()
    if name == "random":
        return RandomPolicy(env.action_space)
    if name == "zero":
        return ZeroPolicy(env.action_space)
    head, _, arg = name.partition(":")
    if head in POLICIES.names():
        return POLICIES.factory(head)(env, arg or None, **kwargs)
    algo, file = spec.split(":", 1) if _has_algo_prefix(spec) else (None, spec)
    path = Path(file)
    if not path.exists() and path.with_suffix(".zip").exists():
        path = path.with_suffix(".zip")
    if not path.exists():
        raise FileNotFoundError(f"policy {spec!r}: no such file (and not one of {', '.join(_names())})")
    if _is_run(path):
        return RUN_LOADERS.factory("train")(path, env, allow_list=allow_list)
    check_allowed([path] + ([Path(vecnormalize)] if vecnormalize else []), allow_list)
    algo = (algo or algorithm_of(path)).lower()
    if algo not in _ALGOS:
        raise ValueError(f"unknown algorithm {algo!r} for {path}; give it as one of {sorted(_ALGOS)}:path.zip")
    package, cls_name = _ALGOS[algo]
    import importlib

    cls = getattr(importlib.import_module(package), cls_name)
    if algo in ("sac", "td3", "ddpg", "dqn", "tqc", "qrdqn", "crossq") and "custom_objects" not in kwargs:
        # inference only: skip the replay buffer (HER's would need the training env)
        from stable_baselines3.common.buffers import DictReplayBuffer, ReplayBuffer

        dict_obs = isinstance(env.observation_space, spaces.Dict)
        kwargs["custom_objects"] = {
            "buffer_size": 1,
            "replay_buffer_kwargs": {},
            "replay_buffer_class": DictReplayBuffer if dict_obs else ReplayBuffer,
        }
    try:
        model = cls.load(str(path), device="cpu", **kwargs)
    except (zipfile.BadZipFile, KeyError, EOFError, RuntimeError, pickle.UnpicklingError) as e:
        raise ValueError(f"{path}: cannot load the {cls_name} model ({type(e).__name__}: {e})") from None
    return SB3Policy(model, env.observation_space, env.action_space, _vecnormalize(vecnormalize))


def algorithm_of(path: str | Path) -> str:
    """The algorithm of an SB3 zip, from the module of its saved ``policy_class`` (e.g. ``sac``)."""
    try:
        with zipfile.ZipFile(path) as z:
            data = json.loads(z.read("data").decode())
    except (zipfile.BadZipFile, KeyError, UnicodeDecodeError, json.JSONDecodeError, IsADirectoryError) as e:
        raise ValueError(f"{path}: not a Stable-Baselines3 model zip ({type(e).__name__}: {e})") from None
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
    raise ValueError(f"{path}: cannot tell the algorithm from policy class module {module!r}; pass 'algo:{path}'")


def _is_run(path: Path) -> bool:
    """A folder or zip written by ``shapeball train``: it has ``RUN_CONFIG_FILE`` beside it."""
    folders = [path] if path.is_dir() else [path.parent, path.parent.parent]
    return any((f / RUN_CONFIG_FILE).exists() for f in folders)


def _names() -> list[str]:
    """Every policy name ``load_policy`` takes: the built-in ones and the plugins'."""
    return [*BUILTIN, *POLICIES.names()]


def _has_algo_prefix(spec: str) -> bool:
    head = spec.split(":", 1)[0].lower()
    return ":" in spec and head in _ALGOS


def _vecnormalize(path: str | Path | None):
    """The VecNormalize the user named (a pickle: it runs code), or None."""
    if path is None:
        return None
    with open(path, "rb") as f:
        vn = pickle.load(f)  # noqa: S301 - named by the user, documented as code
    vn.training = False
    return vn


def sha256_of(path: str | Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def check_allowed(paths, allow_list: str | Path | None) -> None:
    """ValueError unless every file's SHA-256 is listed in ``allow_list`` (``sha256sum`` format:
    ``<hex digest>  <name>`` per line); nothing is checked when ``allow_list`` is None."""
    if allow_list is None:
        return
    allowed = {line.split()[0].lower() for line in Path(allow_list).read_text().splitlines() if line.strip()}
    for p in paths:
        digest = sha256_of(p)
        if digest not in allowed:
            raise ValueError(
                f"{p}: SHA-256 {digest} is not in the allow-list {allow_list}; model files are code, "
                "add it only if you trust where it came from"
            )
