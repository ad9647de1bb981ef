"""The batched display interface: B displays stepped together, what the batch core drives.

Every backend takes part as a batch of its own kind: the analytic simulator natively
(``analytic.AnalyticBatch``, N worlds as arrays), any ``Display`` (a PyBullet world, one physical
display) through ``DisplayList``, a list of them stepped one after another. Units: positions in
pixels, velocities in pixel/s, heights in mm, time in seconds since each world's reset.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .config import DisplayConfig
from .display import BallSpec, BallState, Display


@dataclass(frozen=True)
class BatchState:
    """Ball measurements of B worlds: positions (B, n, 2) pixel, velocities (B, n, 2) pixel/s,
    timestamps (B,) s since each world's reset, visible (B, n) bool (False where the backend could
    not see a ball; its position is then the last known one), on_surface (B, n) bool."""

    positions: np.ndarray
    velocities: np.ndarray
    timestamps: np.ndarray
    visible: np.ndarray
    on_surface: np.ndarray


class BatchDisplay(ABC):
    """B displays of one ``config`` with the same ``balls``, one control period per ``step``."""

    num_worlds: int
    config: DisplayConfig
    balls: tuple[BallSpec, ...]

    @abstractmethod
    def reset(self, worlds, positions_px: np.ndarray, seeds=None) -> BatchState:
        """Flatten ``worlds`` (k,) and bring their balls to ``positions_px`` (k, n, 2) at rest;
        ``seeds`` (k,) seed everything random in those worlds (None: fresh entropy)."""

    @abstractmethod
    def step(self, heights_mm: np.ndarray) -> BatchState:
        """Command (B, rows, cols) heights in mm (validated, within [0, max_height_mm]) and run one
        control period of every world."""

    @abstractmethod
    def state(self) -> BatchState:
        """The latest ball state of every world (no time passes)."""

    @abstractmethod
    def heights_mm(self) -> np.ndarray:
        """Actual (B, rows, cols) actuator heights in mm (a copy)."""

    def extra_info(self) -> dict[str, np.ndarray]:
        """Backend entries for every step's ``info``, each with a leading B (a non-empty
        ``"truncated_reason"`` string truncates that world's episode)."""
        return {}

    @abstractmethod
    def close(self) -> None:
        """Flatten and release every resource. Safe to call twice."""

    def compiled_transition(
        self, task, spec, off_surface_penalty: float, clearance_px: float | None, collision_penalty: float
    ):
        """The whole env step compiled for a ``BatchCore`` of ``task`` observed by ``spec``, where the
        backend has one (the analytic batch on numba: ``analytic.fused``); None: the core's own path."""
        return None


def as_batch(display: Display) -> BatchDisplay:
    """``display`` as the ``BatchDisplay`` of one world that the envs' batch core drives: the batch
    behind it where it has one (an ``AnalyticDisplay``'s ``batch``), else a ``DisplayList`` of it."""
    own = getattr(display, "batch", None)
    return own if isinstance(own, BatchDisplay) else DisplayList([display])


class DisplayList(BatchDisplay):
    """B ``Display`` objects (PyBullet worlds, a hardware display) as one batch, stepped in turn."""

    def __init__(self, displays: Sequence[Display]):
        if not displays:
            raise ValueError("DisplayList needs at least one display")
        self.displays = list(displays)
        first = self.displays[0]
        for d in self.displays[1:]:
            if d.config != first.config or tuple(d.balls) != tuple(first.balls):
                raise ValueError("every display of a DisplayList must have the same config and balls")
        self.num_worlds, self.config, self.balls = len(self.displays), first.config, tuple(first.balls)
        self._states: list[BallState | None] = [None] * self.num_worlds

    def reset(self, worlds, positions_px: np.ndarray, seeds=None) -> BatchState:
        worlds = np.atleast_1d(np.asarray(worlds, dtype=np.intp))
        seeds = [None] * len(worlds) if seeds is None else list(seeds)
        for w, pos, seed in zip(worlds, np.asarray(positions_px, float), seeds):
            self._states[w] = self.displays[w].reset(pos, seed=seed)
        return self.state()

    def step(self, heights_mm: np.ndarray) -> BatchState:
        for w, (d, h) in enumerate(zip(self.displays, heights_mm)):
            d.command(h)
            self._states[w] = d.advance()
        return self.state()

    def state(self) -> BatchState:
        """Every world's latest state; a world not reset yet reads as balls at 0 not visible."""
        n = len(self.balls)
        blank = BallState(np.zeros((n, 2)), np.zeros((n, 2)), 0.0, np.zeros(n, dtype=bool))
        s = [blank if x is None else x for x in self._states]
        stack = _one if self.num_worlds == 1 else np.stack
        return BatchState(
            positions=stack([x.positions for x in s]),
            velocities=stack([x.velocities for x in s]),
            timestamps=np.array([x.timestamp for x in s], dtype=float),
            visible=stack([x.visible for x in s]),
            on_surface=stack([x.on_surface(self.config.rows, self.config.cols) for x in s]),
        )

    def heights_mm(self) -> np.ndarray:
        return (_one if self.num_worlds == 1 else np.stack)([d.heights_mm() for d in self.displays])

    def extra_info(self) -> dict[str, np.ndarray]:
        per_world = [d.extra_info() for d in self.displays]
        keys = {k for info in per_world for k in info}
        out = {}
        for k in sorted(keys):
            values = [info.get(k) for info in per_world]
            out[k] = _stack(values)
        return out

    def close(self) -> None:
        errors = []
        for d in self.displays:
            try:
                d.close()
            except Exception as e:  # close every display, then report the first failure
                errors.append(e)
        if errors:
            raise errors[0]


def _one(arrays: list[np.ndarray]) -> np.ndarray:
    """``np.stack`` of a single array, without its overhead."""
    return np.asarray(arrays[0])[None]


def _stack(values: list) -> np.ndarray:
    """Per-world values as one array with a leading B (an object array where they do not stack)."""
    try:
        if all(v is not None for v in values):
            arr = np.stack([np.asarray(v) for v in values])
            if arr.dtype != object:
                return arr
    except ValueError:
        pass
    out = np.empty(len(values), dtype=object)
    out[:] = values
    return out
