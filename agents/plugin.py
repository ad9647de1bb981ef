"""``shapeball train`` runs as shapeball_env's "train" run loader (entry point in pyproject.toml,
``shapeball_env.plugins.RUN_LOADERS``): ``load_policy(run_folder, env)`` comes here."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym

from shapeball_env.evaluation.policies import check_allowed
from shapeball_env.plugins import RUN_CONFIG_FILE

from .loader import TrainedPolicy, find_run, load_agent


def load_run(path: str | Path, env: gym.Env, allow_list: str | Path | None = None) -> TrainedPolicy:
    """``load_agent(path, env)``, after checking the model's and the run config's SHA-256 against
    ``allow_list`` (a ``sha256sum``-format file; None checks nothing)."""
    run_dir, model_path = find_run(path)
    check_allowed([model_path, run_dir / RUN_CONFIG_FILE], allow_list)
    return load_agent(path, env)
