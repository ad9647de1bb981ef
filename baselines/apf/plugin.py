"""The APF as shapeball_env's "apf" plugins (entry points in pyproject.toml, ``shapeball_env.plugins``).

- ``policy``: ``load_policy("apf[:preset]", env)``, on a multi-ball env the centralised APF;
- ``coast_policy``: ``load_policy("apf-coast[:seconds]", env)``, the APF for the first seconds of each
  episode (default 1 s), then a flat skin: recordings for ``shapeball sysid`` (``sysid.excitation``);
- ``batched_policy``: the same on a batched analytic vector env (``evaluation.paper``);
- ``reset_driver``: drives the balls to their starts on the hardware (reset mode "apf").
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from shapeball_env.envs.multi_ball import MultiBallCore
from shapeball_env.envs.vector import MultiBallVectorEnv
from shapeball_env.sysid.excitation import DEFAULT_LAUNCH_S, LaunchThenCoast

from . import kpf
from .batched import BatchedAPFPolicy, BatchedCentralAPFPolicy
from .controller import APFController, Geometry
from .multi_policy import CentralAPFPolicy
from .params import TABLE_I
from .policy import APFPolicy

if TYPE_CHECKING:
    from shapeball_env.config import DisplayConfig
    from shapeball_env.hardware.reset_strategies import ResetDriver


def policy(env, preset: str | None = None, **kwargs):
    """``APFPolicy.from_env`` (Table I unless ``preset``), or on a multi-ball env (Gymnasium or
    PettingZoo: a ``MultiBallCore`` under it) ``CentralAPFPolicy.from_env`` (Table II by default on
    formation); ``kwargs`` go to ``from_env``."""
    if isinstance(getattr(env.unwrapped, "core", None), MultiBallCore):
        return CentralAPFPolicy.from_env(env, params=preset, **kwargs)
    return APFPolicy.from_env(env, params=preset or "table1", **kwargs)


def coast_policy(env, arg: str | None = None, **kwargs):
    """``policy(env)`` for ``arg`` seconds (default ``DEFAULT_LAUNCH_S``) of each episode, then the
    action space's low bound (a flat skin): ``sysid.excitation.LaunchThenCoast``."""
    try:
        launch_s = DEFAULT_LAUNCH_S if arg is None else float(arg)
    except ValueError:
        raise ValueError(f"apf-coast takes the launch time in seconds (apf-coast:1.0), got {arg!r}") from None
    period = env.unwrapped.display.config.control_period_s
    return LaunchThenCoast(policy(env, **kwargs), launch_s, period, env.action_space.low)


def batched_policy(vector_env):
    """``BatchedAPFPolicy`` (Table I) or on a multi-ball vector env ``BatchedCentralAPFPolicy``."""
    cls = BatchedCentralAPFPolicy if isinstance(vector_env.unwrapped, MultiBallVectorEnv) else BatchedAPFPolicy
    return cls.from_vector_env(vector_env)


def reset_driver(config: DisplayConfig) -> ResetDriver:
    """Each moving ball to its target with Table I: the KPF (Eqs. 5, 19-21: attraction to the target,
    repulsion from every other ball) through the PPF."""
    ctrl, p = APFController(Geometry.of(config), TABLE_I), TABLE_I

    def drive(positions: np.ndarray, velocities: np.ndarray, targets: np.ndarray, moving: np.ndarray) -> np.ndarray:
        pos = positions[moving]
        desired = kpf.multi_agent(pos, targets[moving], positions, p.a_v, p.r_v, p.sigma_v2)
        return ctrl.surface(pos, velocities[moving], desired)

    return drive
