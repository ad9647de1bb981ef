"""rl-zoo3-format hyperparameter files (``<algo>.yml``, one entry per env id) and their parser.

Keys read as rl-zoo3 reads them: ``n_timesteps``, ``policy``, ``n_envs``, ``env_wrapper`` (a list of
``module.Class`` or ``{module.Class: kwargs}``, applied in order, first innermost), ``env_kwargs``,
``policy_kwargs`` (a Python expression string such as ``"dict(net_arch=[64, 64])"``, or a mapping),
``replay_buffer_class`` / ``replay_buffer_kwargs``, ``lin_<x>`` linear schedules for
``learning_rate`` / ``clip_range``; every other key is passed to the algorithm's constructor.
"""

from __future__ import annotations

import copy
import importlib
from collections.abc import Callable
from pathlib import Path
from typing import Any

import yaml

from shapeball_env import V0_ENV_IDS, V1_ENV_IDS

HERE = Path(__file__).parent
ALGOS = ("ppo", "sac", "tqc")
NON_ALGO_KEYS = (
    "n_timesteps",
    "policy",
    "n_envs",
    "env_wrapper",
    "env_kwargs",
    "normalize",
    "frame_stack",
    "callback",
    "vec_env_wrapper",
)


def load(algo: str, env_id: str, path: str | Path | None = None) -> dict[str, Any]:
    """The raw YAML entry for ``env_id`` from ``path`` (default: this folder's ``<algo>.yml``); a ``-v1``
    or ``-v0`` id (an earlier skin or PyBullet's own losses, same spaces and rewards) takes its ``-v2`` entry."""
    if algo not in ALGOS:
        raise ValueError(f"unknown algo {algo!r}; choose one of {list(ALGOS)}")
    path = Path(path) if path is not None else HERE / f"{algo}.yml"
    with open(path) as f:
        table = yaml.safe_load(f) or {}
    key = env_id
    if key not in table and (env_id in V1_ENV_IDS or env_id in V0_ENV_IDS):  # trains with its v2 successor's entry
        key = env_id.rsplit("-", 1)[0] + "-v2"
    if key not in table:
        raise ValueError(f"{path} has no entry for {env_id!r}; it has {sorted(table)}")
    return copy.deepcopy(table[key])


def parse_override(text: str) -> tuple[str, Any]:
    """``key=value`` with a YAML value (``learning_rate=1e-3``, ``n_envs=1``, ``policy_kwargs="dict(...)"``)."""
    if "=" not in text:
        raise ValueError(f"hyperparameter override must be key=value, got {text!r}")
    key, value = text.split("=", 1)
    return key.strip(), yaml.safe_load(value)


def policy_kwargs(value: Any) -> dict[str, Any]:
    """rl-zoo3's string form evaluated with only ``dict`` and torch's activation classes in scope."""
    if value is None:
        return {}
    if isinstance(value, dict):
        return dict(value)
    import torch.nn as nn

    scope = {"dict": dict, "nn": nn, "__builtins__": {}}
    out = eval(value, scope)  # noqa: S307 - rl-zoo3's documented format, restricted namespace
    if not isinstance(out, dict):
        raise ValueError(f"policy_kwargs must evaluate to a dict, got {value!r}")
    return out


def schedule(value: Any) -> Any:
    """``lin_3e-4`` -> a linear schedule from 3e-4 to 0 over training (rl-zoo3's notation)."""
    if isinstance(value, str) and value.startswith("lin_"):
        start = float(value[4:])

        def linear(progress_remaining: float) -> float:
            return progress_remaining * start

        return linear
    return value


def wrapper_specs(value: Any) -> list[tuple[str, dict[str, Any]]]:
    """``env_wrapper`` entry -> [(dotted class name, kwargs)], in application order."""
    if value is None:
        return []
    items = value if isinstance(value, list) else [value]
    specs = []
    for item in items:
        if isinstance(item, str):
            specs.append((item, {}))
        elif isinstance(item, dict) and len(item) == 1:
            ((name, kwargs),) = item.items()
            specs.append((name, dict(kwargs or {})))
        else:
            raise ValueError(f"bad env_wrapper entry {item!r}")
    return specs


def resolve(dotted: str) -> Callable:
    module, _, name = dotted.rpartition(".")
    return getattr(importlib.import_module(module), name)


def algo_kwargs(hp: dict[str, Any]) -> dict[str, Any]:
    """Constructor keyword arguments for the SB3 algorithm from a (resolved) entry."""
    from stable_baselines3 import HerReplayBuffer

    kw = {k: v for k, v in hp.items() if k not in NON_ALGO_KEYS}
    if hp.get("frame_stack"):
        raise ValueError("frame_stack is not supported")
    kw["policy_kwargs"] = policy_kwargs(kw.get("policy_kwargs"))
    for key in ("learning_rate", "clip_range"):
        if key in kw:
            kw[key] = schedule(kw[key])
    rb = kw.get("replay_buffer_class")
    if isinstance(rb, str):
        kw["replay_buffer_class"] = (
            HerReplayBuffer if rb in ("HerReplayBuffer", "stable_baselines3.HerReplayBuffer") else resolve(rb)
        )
    if "replay_buffer_kwargs" in kw:
        kw["replay_buffer_kwargs"] = policy_kwargs(kw["replay_buffer_kwargs"])
    return kw
