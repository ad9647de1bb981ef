"""The simulators behind the envs, by name: ``config.backend`` picks one, in every env kind.

A ``Backend`` builds one world (``world(config, balls) -> Display``: what the single-ball, multi-ball
and PettingZoo envs drive) or N (``batch(config, balls, num_worlds, **options) -> BatchDisplay``: what
the vector envs drive). ``BACKENDS`` holds ``"pybullet"`` (``SimDisplay``, the reference physics; N
worlds are a ``DisplayList``, checked against the memory available) and ``"analytic"`` (the batched
rolling model: ``AnalyticDisplay`` / ``AnalyticBatch``). A new simulator is its package plus one
``register_backend(name, Backend(world, batch))``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

from ..analytic import AnalyticBatch, AnalyticDisplay
from ..batch_display import BatchDisplay, DisplayList
from ..display import BallSpec, Display
from ..sim.sim_display import SimDisplay
from .world_memory import check_pybullet_worlds

if TYPE_CHECKING:
    from .env_config import EnvConfig


@dataclass(frozen=True)
class Backend:
    """How a simulator builds one world and N worlds from an ``EnvConfig`` and the balls."""

    world: Callable[[EnvConfig, Sequence[BallSpec]], Display]
    batch: Callable[..., BatchDisplay]


def _pybullet_world(config: EnvConfig, balls: Sequence[BallSpec]) -> Display:
    return SimDisplay(config.display_config(), balls, config.sensing_config())


def _pybullet_batch(
    config: EnvConfig, balls: Sequence[BallSpec], num_worlds: int, max_pybullet_worlds: int | None = None
) -> BatchDisplay:
    check_pybullet_worlds(num_worlds, config.preset, max_pybullet_worlds)
    return DisplayList([_pybullet_world(config, balls) for _ in range(num_worlds)])


def _analytic_world(config: EnvConfig, balls: Sequence[BallSpec]) -> Display:
    return AnalyticDisplay(config.display_config(), balls, config.sensing_config(), config.analytic_config())


def _analytic_batch(config: EnvConfig, balls: Sequence[BallSpec], num_worlds: int, **_) -> BatchDisplay:
    return AnalyticBatch(num_worlds, config.display_config(), balls, config.sensing_config(), config.analytic_config())


BACKENDS: dict[str, Backend] = {
    "pybullet": Backend(_pybullet_world, _pybullet_batch),
    "analytic": Backend(_analytic_world, _analytic_batch),
}


def register_backend(name: str, backend: Backend, replace: bool = False) -> None:
    """Make ``config={"backend": name}`` build worlds with ``backend`` (every env kind)."""
    if not isinstance(backend, Backend):
        raise TypeError(f"register_backend({name!r}, ...) takes a Backend(world, batch), got {type(backend).__name__}")
    if name in BACKENDS and not replace:
        raise ValueError(f"backend {name!r} exists; pass replace=True to replace it")
    BACKENDS[name] = backend


def backend(name: str) -> Backend:
    """The backend called ``name``; ValueError naming the choices."""
    try:
        return BACKENDS[name]
    except KeyError:
        raise ValueError(f"backend must be one of {sorted(BACKENDS)}, got {name!r}") from None
