"""rl-zoo3 runs as policies on the unwrapped shapeball env: ``shapeball evaluate --policy logs/ppo/ShapeBall-v2_1``.

rl-zoo3 trains on the project's YAML as it is::

    python -m rl_zoo3.train --algo ppo --env ShapeBall-v2 --gym-packages shapeball_env \\
        -conf agents/hyperparams/ppo.yml -f logs

and writes a log folder ``logs/ppo/ShapeBall-v2_1/`` with the model (``ShapeBall-v2.zip``;
``best_model.zip`` with evaluation, ``rl_model_<n>_steps.zip`` checkpoints) and a params folder
``ShapeBall-v2/``: ``config.yml`` (the hyperparameters, an OrderedDict dumped by PyYAML),
``args.yml`` (its command line) and, with ``normalize``, ``vecnormalize.pkl``. The model acts through
the YAML's ``env_wrapper`` list (the action map: 3 numbers for ``repulsor``) on scaled observations.

``load_zoo_run(path, env)`` reads both YAML files with ``read_yaml`` (safe: the OrderedDict tag
becomes a dict, any other Python tag is refused, nothing is imported or run), accepts only the
wrappers of ``agents.wrappers`` (``ZOO_WRAPPERS``), and returns a ``loader.TrainedPolicy``: it
replays the observation scaling and the action map around ``env`` and applies the VecNormalize
statistics to observations where the run normalised them. The model zip and the ``vecnormalize.pkl``
are still code (pickles): ``allow_list`` checks their SHA-256, and the YAML files', first.
"""

from __future__ import annotations

import pickle
from pathlib import Path
from typing import Any

import gymnasium as gym
import yaml

from shapeball_env.evaluation.policies import load_model, zoo_run
from shapeball_env.model_files import MAX_TEXT_BYTES, AllowList, allow_list_of, read_checked

from . import hyperparams as hpmod
from .loader import TrainedPolicy, loads_vecnormalize
from .train import VECNORMALIZE_FILE, RunSpec

ZOO_WRAPPERS = ("agents.wrappers.ActionMapWrapper", "agents.wrappers.ScaleObservation")
_UNSUPPORTED = ("vec_env_wrapper", "frame_stack")  # keys whose effect the loader cannot replay


class ZooYAMLLoader(yaml.SafeLoader):
    """PyYAML's safe loader plus the one tag rl-zoo3's files carry: ``collections.OrderedDict``, built as
    a plain dict from its list of (key, value) pairs."""


def _ordered_dict(loader: ZooYAMLLoader, node: yaml.Node) -> dict[str, Any]:
    (pairs,) = loader.construct_sequence(node, deep=True)
    return {key: value for key, value in pairs}


ZooYAMLLoader.add_constructor("tag:yaml.org,2002:python/object/apply:collections.OrderedDict", _ordered_dict)


def read_yaml(path: str | Path, allow_list: AllowList | None = None) -> dict[str, Any]:
    """An rl-zoo3 ``config.yml`` / ``args.yml`` as a dict, parsed from the bytes read (and, with an
    ``allow_list``, checked) once; ValueError for any other content."""
    try:
        text = read_checked(path, allow_list, MAX_TEXT_BYTES).decode("utf-8")
        data = yaml.load(text, Loader=ZooYAMLLoader)  # a SafeLoader subclass: builds no objects
    except (yaml.YAMLError, ValueError, TypeError, UnicodeDecodeError) as e:
        raise ValueError(f"{path}: not an rl-zoo3 config ({type(e).__name__}: {e})") from None
    if not isinstance(data, dict):
        raise ValueError(f"{path}: not an rl-zoo3 config (a {type(data).__name__}, not a mapping)")
    return data


def zoo_spec(params: str | Path, allow_list: AllowList | None = None) -> RunSpec:
    """The run's algorithm, env id and hyperparameters (with the env kwargs it trained with) from its
    params folder (``config.yml``, ``args.yml``; checked against ``allow_list`` where given)."""
    params = Path(params)
    config, args = read_yaml(params / "config.yml", allow_list), read_yaml(params / "args.yml", allow_list)
    for key in ("algo", "env"):
        if not isinstance(args.get(key), str):
            raise ValueError(f"{params / 'args.yml'}: no {key!r} (not an rl-zoo3 run)")
    bad = [k for k in _UNSUPPORTED if config.get(k)]
    if bad:
        raise ValueError(f"{params / 'config.yml'}: the harness cannot replay {', '.join(bad)}")
    for name, _ in hpmod.wrapper_specs(config.get("env_wrapper")):
        if name not in ZOO_WRAPPERS:
            raise ValueError(
                f"{params / 'config.yml'}: env_wrapper {name} is not one the harness replays "
                f"({', '.join(ZOO_WRAPPERS)})"
            )
    hp = dict(config)
    # the zoo's env kwargs: the YAML's entry (the command line's replaces it), else the command line's
    hp["env_kwargs"] = dict(config.get("env_kwargs") or args.get("env_kwargs") or {})
    return RunSpec(args["algo"].lower(), args["env"], seed=int(args.get("seed") or 0), hyperparams=hp)


def load_zoo_run(path: str | Path, env: gym.Env, allow_list: str | Path | None = None) -> TrainedPolicy:
    """An rl-zoo3 log folder (or a model zip in it, or its params folder) as a policy for ``env``.

    ``allow_list`` (a ``sha256sum``-format file): the model, ``config.yml``, ``args.yml`` and, where
    the run normalised observations, ``vecnormalize.pkl`` must be listed before any is read."""
    found = zoo_run(path)
    if found is None:
        raise FileNotFoundError(f"{path} is not an rl-zoo3 log folder (no <env id>/config.yml and args.yml)")
    params, model_path = found
    allowed = allow_list_of(allow_list)
    spec = zoo_spec(params, allowed)
    model = read_checked(model_path, allowed)  # each file read once; loaded from the bytes checked
    norm = None
    if loads_vecnormalize(spec):
        stats = params / VECNORMALIZE_FILE
        if not stats.is_file():
            raise FileNotFoundError(f"{params / 'config.yml'} normalises observations but {stats} is missing")
        norm = pickle.loads(read_checked(stats, allowed))  # noqa: S301 - the run's own statistics, documented as code
        norm.training = False
    return TrainedPolicy(load_model(model, spec.algo, model_path), spec, env, norm)
