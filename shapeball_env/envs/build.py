"""One way to build an env: config -> task -> balls -> display -> observation spec -> batch core.

``build_core(task, n_balls, config, ...)`` is what every env calls (single-ball, multi-ball,
PettingZoo, vector, and the same classes on a hardware display): it makes the task of ``n_balls``
controlled balls, the balls (agents, then the task's static obstacles), the display and the
``ObservationSpec``, and returns them with the ``BatchCore`` that drives them. The display is the
one given (a hardware display: ``num_worlds`` must be None), else built by ``config.backend``
(``backends.BACKENDS``): one world as a ``Display`` (``num_worlds=None``) or N worlds as a
``BatchDisplay`` (``num_worlds=N``, the vector envs).
"""

from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass
from typing import Any

from ..batch_display import as_batch
from ..display import BallSpec, Display
from ..observation import ObservationSpec
from ..tasks import make_task
from ..tasks.base import Task
from .backends import backend
from .batch_core import BatchCore
from .env_config import EnvConfig, env_config
from .episode import ball_specs


@dataclass
class Built:
    """What ``build_core`` made: the ``config`` it read, the ``task``, the ``balls`` (agents first),
    the observation ``spec``, the ``core``, and the one-world ``display`` (None for N worlds)."""

    config: EnvConfig
    task: Task
    balls: list[BallSpec]
    spec: ObservationSpec
    core: BatchCore
    display: Display | None


def task_balls(task: str, n_balls: int, config: EnvConfig | dict | None, rows: int, cols: int):
    """(the task of ``n_balls`` controlled balls on a rows x cols display, its balls)."""
    cfg = env_config(config)
    made = make_task(task, rows, cols, n_balls, **cfg.task_params)
    return made, ball_specs(n_balls, len(made.obstacles))


def new_world(config: EnvConfig, balls) -> Display:
    """A new world of ``config.backend`` with ``balls`` (an env builds one again at reset after close)."""
    return backend(config.backend).world(config, balls)


def build_core(
    task: str,
    n_balls: int,
    config: EnvConfig | dict | None = None,
    *,
    num_worlds: int | None = None,
    display: Display | None = None,
    dict_goals: bool = True,
    ball_clearance_px: float | None = None,
    ball_collision_penalty: float = 0.0,
    max_episode_steps: int | None = None,
    analytic: dict[str, Any] | None = None,
    core_class: type[BatchCore] = BatchCore,
    **backend_options: Any,
) -> Built:
    """The task, balls, display, spec and core of an env (see the module docstring).

    ``dict_goals``: goal tasks observe a Dict (one ball's goal env) rather than one vector;
    ``ball_clearance_px`` / ``ball_collision_penalty``: the multi-ball envs' collision penalty (None:
    none); ``max_episode_steps``: the core's time limit in control periods (None: none; the
    Gymnasium envs get ``gym.make``'s ``TimeLimit`` instead); ``analytic``: ``AnalyticConfig``
    fields over ``config.analytic``; ``backend_options`` go to the backend's N-world builder
    (``max_pybullet_worlds``); ``core_class``: the ``BatchCore`` subclass to build. A core of one
    world it built itself builds a new one at reset after close (``BatchCore.reopen_if_closed``)."""
    cfg = env_config(config)
    if analytic is not None:
        cfg = dataclasses.replace(cfg, analytic=dict(analytic))
    if display is not None and num_worlds is not None:
        raise ValueError("build_core takes a display (one world) or num_worlds, not both")
    dcfg = display.config if display is not None else cfg.display_config()
    task_, balls = task_balls(task, n_balls, cfg, dcfg.rows, dcfg.cols)
    owns = display is None
    if num_worlds is not None:
        batch = backend(cfg.backend).batch(cfg, balls, num_worlds, **backend_options)
    else:
        display = display if display is not None else new_world(cfg, balls)
        batch = as_batch(display)
    spec = ObservationSpec.for_task(task_, dcfg, cfg.observe_heights, dict_goals=dict_goals)
    core = core_class(
        batch, task_, spec, cfg.off_surface_penalty, ball_clearance_px, ball_collision_penalty, max_episode_steps
    )
    if display is not None:
        core.rebuilds_with(display, functools.partial(new_world, cfg, balls) if owns else None)
    return Built(cfg, task_, balls, spec, core, display)
