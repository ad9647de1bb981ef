"""``shapeball train`` runs as shapeball_env's "train" run loader (entry point in pyproject.toml,
``shapeball_env.plugins.RUN_LOADERS``): ``load_policy(run_folder, env)`` comes here."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym

from shapeball_env.evaluation.policies import check_allowed, zoo_run
from shapeball_env.plugins import RUN_CONFIG_FILE

from .loader import TrainedPolicy, find_run, load_agent, loads_vecnormalize
from .train import VECNORMALIZE_FILE, load_config
from .zoo import load_zoo_run


def load_run(path: str | Path, env: gym.Env, allow_list: str | Path | None = None) -> TrainedPolicy:
    """``load_agent(path, env)``, after checking the SHA-256 of every file it will load against
    ``allow_list`` (a ``sha256sum``-format file; None checks nothing): the model, the run config and,
    once the checked config says observations are normalised, the ``vecnormalize.pkl`` pickle.
    An rl-zoo3 log folder goes to ``zoo.load_zoo_run`` (the same checks on its files)."""
    if zoo_run(path) is not None:
        return load_zoo_run(path, env, allow_list)
    run_dir, model_path = find_run(path)
    check_allowed([model_path, run_dir / RUN_CONFIG_FILE], allow_list)
    if allow_list is not None and loads_vecnormalize(load_config(run_dir)):
        check_allowed([run_dir / VECNORMALIZE_FILE], allow_list)
    return load_agent(path, env)
