"""``AnalyticDisplay``: one world of an ``AnalyticBatch`` behind the ``Display`` interface.

Any env takes it through its ``display=`` argument (like the hardware backend), e.g.
``ShapeBallGoalEnv("position", display=AnalyticDisplay(display_config(), [BallSpec()]))``.
Units: pixel, pixel/s, mm, s.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ..config import SensingConfig, SimConfig, require_sim_config
from ..display import BallSpec, BallState, Display
from ..sensing import sensing_metadata
from .batch import AnalyticBatch
from .config import AnalyticConfig


class AnalyticDisplay(Display):
    def __init__(
        self,
        config: SimConfig,
        balls: Sequence[BallSpec],
        sensing: SensingConfig | None = None,
        analytic: AnalyticConfig | dict | None = None,
    ):
        require_sim_config(config, "AnalyticDisplay")
        self.batch = AnalyticBatch(1, config, balls, sensing, analytic)
        self.config, self.balls, self.sensing = config, self.batch.balls, self.batch.sensing
        self._closed = False
        diagonal = np.linspace(1.5, min(config.rows, config.cols) - 1.5, len(self.balls))
        self.reset(np.stack([diagonal, diagonal], axis=1))

    def reset(self, positions_px: np.ndarray, seed: int | None = None) -> BallState:
        positions_px = np.asarray(positions_px, dtype=float)
        if positions_px.shape != (self.n_balls, 2):
            raise ValueError(f"positions_px must have shape ({self.n_balls}, 2), got {positions_px.shape}")
        return self._view(self.batch.reset([0], positions_px[None], [seed]))

    def command(self, heights_mm: np.ndarray) -> None:
        self.batch.command(np.asarray(heights_mm, dtype=float)[None])

    def advance(self) -> BallState:
        if self._closed:
            raise RuntimeError("AnalyticDisplay is closed")
        return self._view(self.batch.advance())

    def state(self) -> BallState:
        return self._view(self.batch.state())

    def heights_mm(self) -> np.ndarray:
        return self.batch.actuators.actual[0].copy()

    def extra_info(self) -> dict:
        """With camera-like sensing on, the true ball state beside the sensed one (as SimDisplay)."""
        if self.batch.camera is None:
            return {}
        pos, vel = self.batch.true_state()
        return {"true_ball_positions": pos[0], "true_ball_velocities": vel[0]}

    def sensing_metadata(self) -> dict:
        """``Display.sensing_metadata`` (the configured camera; a randomised latency is not reported)."""
        return sensing_metadata(self.sensing)

    def close(self) -> None:
        if not self._closed:
            self.batch.actuators.command[:] = 0.0
            self._closed = True

    # -- extras, as SimDisplay's ---------------------------------------------------------------
    @property
    def time_s(self) -> float:
        return float(self.batch.time_s[0])

    def set_actual_heights_mm(self, heights_mm: np.ndarray) -> None:
        self.batch.set_actual_heights_mm([0], np.asarray(heights_mm, dtype=float)[None])

    def set_ball_velocities_px_s(self, velocities_px_s: np.ndarray) -> None:
        """Give the dynamic balls velocities (n, 2) pixel/s (static balls' rows ignored), as SimDisplay's."""
        velocities_px_s = np.asarray(velocities_px_s, dtype=float)
        if velocities_px_s.shape != (self.n_balls, 2):
            raise ValueError(f"velocities_px_s must have shape ({self.n_balls}, 2), got {velocities_px_s.shape}")
        self.batch.set_velocities_px_s([0], velocities_px_s[None])

    def ball_heights_mm(self) -> np.ndarray:
        return self.batch.ball_heights_mm()[0]

    @staticmethod
    def _view(s) -> BallState:
        return BallState(s.positions[0], s.velocities[0], float(s.timestamps[0]), s.visible[0])
