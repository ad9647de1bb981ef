"""``shapeball train`` runs as shapeball_env's "train" run loader (entry point in pyproject.toml,
``shapeball_env.plugins.RUN_LOADERS``): ``load_policy(run_folder, env)`` comes here."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym

from shapeball_env.evaluation.policies import zoo_run

from .loader import TrainedPolicy, load_agent
from .zoo import load_zoo_run


def load_run(path: str | Path, env: gym.Env, allow_list: str | Path | None = None) -> TrainedPolicy:
    """``load_agent(path, env, allow_list)`` (an rl-zoo3 log folder: ``zoo.load_zoo_run``): every file
    it loads (the model, the run config and, once the checked config says observations are
    normalised, the ``vecnormalize.pkl`` pickle) is read once, its SHA-256 checked against
    ``allow_list`` (a ``sha256sum``-format file; None checks nothing), and loaded from the bytes that
    were checked."""
    if zoo_run(path) is not None:
        return load_zoo_run(path, env, allow_list)
    return load_agent(path, env, allow_list)
