"""The v0 env ids: the v1 envs with PyBullet's own rolling friction and damping, and rubbing balls.

v1 and v2 apply the losses of ``models.rolling_losses`` on PyBullet as on the analytic
backend (``Dissipation(model="applied")``); v0 kept PyBullet's rolling-friction constraint and
damping, whose deceleration grows with the physics step (1.05x the model at the default preset, 1.15x
at ``fast`` on a 1 degree plane: benchmarks/results/coast_losses.md), and two balls rubbed with
friction lateral_friction^2 where v1's contact is frictionless, like the analytic backend's (a head-on
collision on PyBullet left both balls at 0.42 of the first one's speed, not the closed form's 0.5). The
classes here build the v1 envs (``envs.v1``: the coarser skins of the v1 presets) with
``display.dissipation.model = "pybullet"`` and
``display.ball_ball_friction = lateral_friction ** 2`` (unless the config names them), and on the analytic
backend ``analytic.ball_contact = "discs"`` (from v1: balls touch in 3-D), so results of the v0 ids reproduce.
"""

from __future__ import annotations

import dataclasses
from typing import Any

from ..config import DISSIPATION_PRESETS, Dissipation, physics_preset
from .env_config import EnvConfig, env_config
from .v1 import MultiBallEnvV1, MultiBallVectorEnvV1, ShapeBallEnvV1, ShapeBallGoalEnvV1, ShapeBallVectorEnvV1
from .vector import vector_config


def pybullet_losses(config: EnvConfig | dict | None) -> EnvConfig:
    """``config`` with its dissipation's model set to ``"pybullet"`` (kept where its dict names one), the
    balls' friction lateral_friction^2 and the analytic backend's disc contact (each kept where the config
    names it)."""
    cfg = env_config(config)
    diss: Any = cfg.display.get("dissipation", physics_preset(cfg.physics)["display"].get("dissipation", {}))
    if isinstance(diss, str) and diss in DISSIPATION_PRESETS:
        diss = DISSIPATION_PRESETS[diss]
    if isinstance(diss, Dissipation):
        diss = dataclasses.asdict(diss) | {"model": "pybullet"}
    elif isinstance(diss, dict):
        diss = {"model": "pybullet", **diss}
    display = {**cfg.display, "dissipation": diss}
    if "ball_ball_friction" not in display:  # v0: Bullet's product of the balls' lateral friction
        display["ball_ball_friction"] = cfg.display_config().lateral_friction ** 2
    return dataclasses.replace(cfg, display=display, analytic={"ball_contact": "discs", **cfg.analytic})


class ShapeBallEnvV0(ShapeBallEnvV1):
    """``ShapeBallEnvV1`` with PyBullet's own losses (the v0 ids)."""

    def __init__(self, task: str = "position", config: EnvConfig | dict | None = None, **kwargs: Any):
        super().__init__(task, pybullet_losses(config), **kwargs)


class ShapeBallGoalEnvV0(ShapeBallGoalEnvV1):
    """``ShapeBallGoalEnvV1`` with PyBullet's own losses (the v0 ids)."""

    def __init__(self, task: str = "position", config: EnvConfig | dict | None = None, **kwargs: Any):
        super().__init__(task, pybullet_losses(config), **kwargs)


class MultiBallEnvV0(MultiBallEnvV1):
    """``MultiBallEnvV1`` with PyBullet's own losses (the v0 ids)."""

    def __init__(
        self, task: str = "position", n_balls: int | None = None, config: EnvConfig | dict | None = None, **kwargs: Any
    ):
        super().__init__(task, n_balls, pybullet_losses(config), **kwargs)


class ShapeBallVectorEnvV0(ShapeBallVectorEnvV1):
    """``ShapeBallVectorEnvV1`` with PyBullet's own losses (the v0 ids)."""

    def __init__(
        self,
        num_envs: int = 1,
        task: str = "position",
        config: EnvConfig | dict | None = None,
        backend: str | None = None,
        **kwargs,
    ):
        super().__init__(num_envs, task, pybullet_losses(vector_config(config, backend)), **kwargs)


class MultiBallVectorEnvV0(MultiBallVectorEnvV1):
    """``MultiBallVectorEnvV1`` with PyBullet's own losses (the v0 ids)."""

    def __init__(
        self,
        num_envs: int = 1,
        task: str = "position",
        n_balls: int | None = None,
        config: EnvConfig | dict | None = None,
        backend: str | None = None,
        **kwargs: Any,
    ):
        super().__init__(num_envs, task, n_balls, pybullet_losses(vector_config(config, backend)), **kwargs)
