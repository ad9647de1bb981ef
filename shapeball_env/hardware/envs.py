"""The hardware envs: the simulator's env classes on a ``HardwareDisplay``.

``make_hardware_env(hardware=CONFIG, task=..., n_balls=None, config=...)`` builds the same env class
as in simulation (``ShapeBallGoalEnv`` / ``ShapeBallEnv`` for one ball, ``MultiBallEnv`` when
``n_balls`` is given) with ``display=HardwareDisplay(...)``, so spaces, validation and rewards are
identical. The display's diagnostics reach ``info["hardware"]`` and its ``"truncated_reason"``
(a ball lost from view) truncates the episode through the ``Display.extra_info`` hook, which the
batch core merges into every step's info, in every env kind. ``ParallelHardwareInfo`` copies the
diagnostics to the top of each PettingZoo agent's info.
"""

from __future__ import annotations

from typing import Any

from pettingzoo.utils.wrappers import BaseParallelWrapper

from ..envs.build import task_balls
from ..envs.env_config import env_config
from ..tasks import goal_conditioned
from .hardware_config import load_hardware_config
from .hardware_display import HardwareDisplay
from .reset_strategies import ResetDriver


class ParallelHardwareInfo(BaseParallelWrapper):
    """PettingZoo: the display's diagnostics at the top of every agent's info (the env keeps them
    under ``info[agent]["episode_summary"]``)."""

    def reset(self, seed=None, options=None):
        obs, infos = self.env.reset(seed=seed, options=options)
        extra = self.env.unwrapped.display.extra_info()
        return obs, {a: {**i, **extra} for a, i in infos.items()}

    def step(self, actions):
        obs, rewards, terms, truncs, infos = self.env.step(actions)
        extra = self.env.unwrapped.display.extra_info()
        return obs, rewards, terms, truncs, {a: {**i, **extra} for a, i in infos.items()}

    def state(self):
        return self.env.state()


def _display(hw, task: str, n_balls: int, cfg, reset_driver: ResetDriver | None) -> HardwareDisplay:
    """The hardware display with the balls ``task`` puts on it (``n_balls`` agents, then its obstacles)."""
    dcfg = hw.display_config()
    _, balls = task_balls(task, n_balls, cfg, dcfg.rows, dcfg.cols)
    return HardwareDisplay(hw, balls, reset_driver=reset_driver)


def make_hardware_env(
    hardware: Any = None,
    task: str = "position",
    config: Any = None,
    render_mode: str | None = None,
    n_balls: int | None = None,
    reset_driver: ResetDriver | None = None,
    **multi_kwargs,
):
    """A hardware Gymnasium env. ``hardware``: config file path, dict or HardwareConfig;
    ``n_balls``: None for the single-ball env, else the multi-ball env with that many balls;
    ``reset_driver``: what drives the balls to their starts in ``reset.mode: apf`` (None: the
    ``"apf"`` reset driver of ``plugins.RESET_DRIVERS``)."""
    from ..envs.single_ball import ShapeBallEnv, ShapeBallGoalEnv

    if hardware is None:
        raise ValueError("a hardware env needs hardware=<config file> (see shapeball_env.hardware.hardware_config)")
    hw, cfg = load_hardware_config(hardware), env_config(config)
    display = _display(hw, task, n_balls or 1, cfg, reset_driver)
    try:
        if n_balls is None:
            cls = ShapeBallGoalEnv if goal_conditioned(task) else ShapeBallEnv
            return cls(task, cfg, render_mode=render_mode, display=display)
        from ..envs.multi_ball import MultiBallEnv

        return MultiBallEnv(task, n_balls, cfg, render_mode=render_mode, display=display, **multi_kwargs)
    except BaseException:
        display.close()
        raise


def hardware_parallel_env(
    hardware: Any = None,
    task: str = "position",
    n_balls: int = 2,
    config: Any = None,
    reset_driver: ResetDriver | None = None,
    **kwargs,
):
    """The PettingZoo ParallelEnv (``envs.parallel.ShapeBallParallelEnv``) on the hardware
    (``reset_driver`` as in ``make_hardware_env``)."""
    from ..envs.parallel import ShapeBallParallelEnv

    if hardware is None:
        raise ValueError("a hardware env needs hardware=<config file>")
    hw, cfg = load_hardware_config(hardware), env_config(config)
    display = _display(hw, task, n_balls, cfg, reset_driver)
    try:
        return ParallelHardwareInfo(ShapeBallParallelEnv(task, n_balls, cfg, display=display, **kwargs))
    except BaseException:
        display.close()
        raise
