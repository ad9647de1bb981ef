"""The Display interface: what every backend (PyBullet simulator, physical device) offers.

Envs, the controller and the evaluation only ever talk to a ``Display``. Units: positions in pixels
(1 pixel = one actuator pitch, surface spans [0, rows] x [0, cols]), velocities in pixel/s, heights
in mm, time in seconds since the last reset.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np

from .config import DisplayConfig


def on_surface(positions: np.ndarray, rows: int, cols: int) -> np.ndarray:
    """(...) bool: ball centres (..., 2) pixel inside [0, rows] x [0, cols]."""
    x, y = positions[..., 0], positions[..., 1]
    return (x >= 0) & (x <= rows) & (y >= 0) & (y <= cols)


@dataclass(frozen=True)
class BallSpec:
    """One ball on the display: its colour name (see ``config.BALL_COLOURS``) and whether it is a
    static obstacle (held in place, not controlled)."""

    colour: str = "orange"
    static: bool = False


@dataclass(frozen=True)
class BallState:
    """Ball measurements at one instant.

    positions: (n, 2) pixel; velocities: (n, 2) pixel/s; timestamp: s since reset;
    visible: (n,) bool, False where the backend could not see the ball (positions then hold the last
    known value).
    """

    positions: np.ndarray
    velocities: np.ndarray
    timestamp: float
    visible: np.ndarray

    def on_surface(self, rows: int, cols: int) -> np.ndarray:
        """(n,) bool: ball centre inside [0, rows] x [0, cols]."""
        return on_surface(self.positions, rows, cols)


class Display(ABC):
    """A shape display with balls on it, driven one control period at a time."""

    config: DisplayConfig
    balls: tuple[BallSpec, ...]

    @abstractmethod
    def reset(self, positions_px: np.ndarray, seed: int | None = None) -> BallState:
        """Flatten the surface and bring the balls to ``positions_px`` (n, 2) at rest.

        A simulator places them; a physical display may drive them there or wait for a person.
        ``seed`` seeds everything random in the backend (actuator gain spread, sensor noise)."""

    @abstractmethod
    def command(self, heights_mm: np.ndarray) -> None:
        """Set the (rows, cols) height command in mm, already within [0, max_height_mm]."""

    @abstractmethod
    def advance(self) -> BallState:
        """Run one control period with the current command and return the new ball state."""

    @abstractmethod
    def state(self) -> BallState:
        """The latest ball state (no time passes)."""

    @abstractmethod
    def heights_mm(self) -> np.ndarray:
        """Actual (rows, cols) actuator heights in mm (measured where the device reports them)."""

    def extra_info(self) -> dict:
        """Backend-specific entries merged into every step's ``info`` (e.g. a hardware display's
        deadline misses). A non-empty ``"truncated_reason"`` string truncates the episode."""
        return {}

    def sensing_metadata(self) -> dict:
        """What senses the ball, for a recording's meta (``sysid`` reads it): ``velocities`` "true"
        (the simulator's own, at the delivered instant), "filtered" (the paper's Eqs. 26-28 filter of
        camera samples) or "estimated" (another tracker's), and what else is known: ``camera_hz``,
        ``latency_s`` (s), ``noise_px`` (pixel). Empty: nothing is known (sysid then fits each
        window's start velocity)."""
        return {}

    def flatten(self) -> None:
        """Command every actuator to 0 mm."""
        self.command(np.zeros(self.config.shape))

    @abstractmethod
    def close(self) -> None:
        """Flatten and release every resource. Safe to call twice."""

    @property
    def n_balls(self) -> int:
        return len(self.balls)
