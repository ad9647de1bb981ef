"""The v1 env ids: the same envs on the coarser PyBullet skins of their fidelity presets.

v2 (the default) resolves PyBullet's skin with at least 10 vertices per pixel, where every preset is within
0.1 pixel of the converged reference on the validation runs; v1's presets (``config.V1_PRESETS``: 3, 4 and
16 vertices per pixel) let the skin's facets move a position run by up to 0.3-0.5 pixel
(benchmarks/results/preset_sweep.md). The classes here build the v2 envs with the v1 preset's skin and
physics rate (unless the config or its physical model names them) and, on the analytic backend, without
the ball's flight off a falling skin (``analytic.flight``, on from v2), so results of the v1 ids reproduce.
"""

from __future__ import annotations

import dataclasses
from typing import Any

from ..config import V1_PRESETS, physics_preset
from .env_config import EnvConfig, env_config
from .multi_ball import MultiBallEnv
from .single_ball import ShapeBallEnv, ShapeBallGoalEnv
from .vector import MultiBallVectorEnv, ShapeBallVectorEnv, vector_config


def v1_presets(config: EnvConfig | dict | None) -> EnvConfig:
    """``config`` with the v1 fidelity preset's settings in place of the v2 preset's and the analytic backend's
    flight off, each kept where the config or its physical model names it."""
    cfg = env_config(config)
    named = {**physics_preset(cfg.physics)["display"], **cfg.display}
    old = {k: v for k, v in V1_PRESETS[cfg.preset].items() if k not in named}
    return dataclasses.replace(cfg, display={**old, **cfg.display}, analytic={"flight": False, **cfg.analytic})


class ShapeBallEnvV1(ShapeBallEnv):
    """``ShapeBallEnv`` on the v1 presets' skins (the v1 ids)."""

    def __init__(self, task: str = "position", config: EnvConfig | dict | None = None, **kwargs: Any):
        super().__init__(task, v1_presets(config), **kwargs)


class ShapeBallGoalEnvV1(ShapeBallGoalEnv):
    """``ShapeBallGoalEnv`` on the v1 presets' skins (the v1 ids)."""

    def __init__(self, task: str = "position", config: EnvConfig | dict | None = None, **kwargs: Any):
        super().__init__(task, v1_presets(config), **kwargs)


class MultiBallEnvV1(MultiBallEnv):
    """``MultiBallEnv`` on the v1 presets' skins (the v1 ids)."""

    def __init__(
        self, task: str = "position", n_balls: int | None = None, config: EnvConfig | dict | None = None, **kwargs: Any
    ):
        super().__init__(task, n_balls, v1_presets(config), **kwargs)


def v1_vector_config(config: EnvConfig | dict | None, backend: str | None) -> EnvConfig:
    """``v1_presets`` of the vector env's config with its backend resolved first (``vector_config``: the
    vector envs' default is the analytic backend, which an ``EnvConfig`` would otherwise turn into PyBullet)."""
    return v1_presets(vector_config(config, backend))


class ShapeBallVectorEnvV1(ShapeBallVectorEnv):
    """``ShapeBallVectorEnv`` without the ball's flight (the v1 ids)."""

    def __init__(
        self,
        num_envs: int = 1,
        task: str = "position",
        config: EnvConfig | dict | None = None,
        backend: str | None = None,
        **kwargs,
    ):
        super().__init__(num_envs, task, v1_vector_config(config, backend), **kwargs)


class MultiBallVectorEnvV1(MultiBallVectorEnv):
    """``MultiBallVectorEnv`` without the ball's flight (the v1 ids)."""

    def __init__(
        self,
        num_envs: int = 1,
        task: str = "position",
        n_balls: int | None = None,
        config: EnvConfig | dict | None = None,
        backend: str | None = None,
        **kwargs: Any,
    ):
        super().__init__(num_envs, task, n_balls, v1_vector_config(config, backend), **kwargs)
