"""``shapeball train`` runs as shapeball_env's "train" run loader (entry point in pyproject.toml,
``shapeball_env.plugins.RUN_LOADERS``): ``load_policy(run_folder, env)`` comes here."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import yaml

from shapeball_env.evaluation.policies import zoo_run
from shapeball_env.model_files import MAX_TEXT_BYTES, allow_list_of, read_checked
from shapeball_env.plugins import RUN_CONFIG_FILE

from .loader import TrainedPolicy, find_run, load_agent
from .marl import is_marl_config
from .shared_policy import SharedAgentPolicy, load_shared_run
from .zoo import load_zoo_run


def load_run(path: str | Path, env: gym.Env, allow_list: str | Path | None = None) -> TrainedPolicy | SharedAgentPolicy:
    """``load_agent(path, env, allow_list)`` (an rl-zoo3 log folder: ``zoo.load_zoo_run``; a
    parameter-shared multi-agent run of ``agents.marl``: ``shared_policy.load_shared_run``): every
    file it loads (the model, the run config and, once the checked config says observations are
    normalised, the ``vecnormalize.pkl`` pickle) is read once, its SHA-256 checked against
    ``allow_list`` (a ``sha256sum``-format file; None checks nothing), and loaded from the bytes that
    were checked; the run config's checked bytes also say which loader it takes."""
    if zoo_run(path) is not None:
        return load_zoo_run(path, env, allow_list)
    allowed = allow_list_of(allow_list)
    try:
        run_dir, _ = find_run(path)
        config = read_checked(run_dir / RUN_CONFIG_FILE, allowed, MAX_TEXT_BYTES)
    except FileNotFoundError:
        return load_agent(path, env, allowed)  # its own error says what is missing
    if _is_shared_config(config):
        return load_shared_run(path, env, allowed, config)
    return load_agent(path, env, allowed, config)


def _is_shared_config(config: bytes) -> bool:
    """Whether a run's ``config.yml`` bytes mark a shared-agent run (anything unreadable is left to
    ``load_agent``, whose error names it)."""
    try:
        return is_marl_config(yaml.safe_load(config.decode("utf-8")))
    except (yaml.YAMLError, UnicodeDecodeError):
        return False
