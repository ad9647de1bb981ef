"""Tasks by name. Each is a pure description of goals and rewards over ball states."""

import warnings
from collections.abc import Mapping
from typing import Any

from .base import Task
from .formation import FormationTask
from .limit_cycle import LimitCycleTask
from .obstacle import ObstacleTask
from .position import PAPER_GOAL, PAPER_START, PositionTask, goal_reward
from .velocity_field import VelocityFieldTask

TASKS: dict[str, type[Task]] = {
    cls.name: cls for cls in (PositionTask, ObstacleTask, VelocityFieldTask, LimitCycleTask, FormationTask)
}


def task_class(name: str) -> type[Task]:
    """The task class called ``name``; ValueError naming the choices."""
    if name not in TASKS:
        raise ValueError(f"unknown task {name!r}; choose one of {sorted(TASKS)}")
    return TASKS[name]


def task_class_of(params: Mapping[str, Any]) -> type[Task]:
    """The class of the task a recorded trajectory's ``meta["task"]`` (``params``) names; ``Task``
    itself (the metrics every task shares) with a warning where the name is not in ``TASKS``."""
    name = params.get("name")
    if name in TASKS:
        return TASKS[name]
    warnings.warn(
        f"task {name!r} is not in shapeball_env.tasks.TASKS ({sorted(TASKS)}): only the metrics every task "
        "shares apply; register the task class to get its own",
        stacklevel=2,
    )
    return Task


def goal_conditioned(name: str) -> bool:
    """Whether the task called ``name`` has goals (a goal-conditioned env) rather than a field."""
    return task_class(name).goal_conditioned


def make_task(name: str, rows: int = 10, cols: int = 10, n_agents: int = 1, **kwargs) -> Task:
    """Build a task by name with keyword parameters; unknown names or parameters raise ValueError."""
    cls = task_class(name)
    try:
        return cls(rows=rows, cols=cols, n_agents=n_agents, **kwargs)
    except TypeError as e:
        raise ValueError(f"bad parameters for task {name!r}: {e}") from None


__all__ = [
    "Task",
    "TASKS",
    "make_task",
    "task_class",
    "task_class_of",
    "goal_conditioned",
    "PositionTask",
    "ObstacleTask",
    "VelocityFieldTask",
    "LimitCycleTask",
    "FormationTask",
    "PAPER_START",
    "PAPER_GOAL",
    "goal_reward",
]
