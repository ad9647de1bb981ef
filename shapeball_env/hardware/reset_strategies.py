"""How the balls get to their start positions before a hardware episode (``reset.mode``).

Each strategy gets ``period(heights_mm) -> BallState`` (one control period: send, wait, read), the
state after the last period, the targets (pixel, one row per ball), the balls, the display config,
the ``ResetConfig`` (tolerance pixel, speed pixel/s, timeout s) and the deadline (time.monotonic, s);
it returns once the balls are placed or raises ``ResetError``. ``wait_visible`` starts every reset
(flat until the tracker sees every ball); then the mode's strategy: "apf" (``drive_to``) lets a
``ResetDriver`` shape the surface until each controlled ball is at its start (the display takes the
driver from whoever builds it, else the one ``plugins.RESET_DRIVERS`` has as "apf", which baselines
provides), "wait" (``STRATEGIES``) holds the surface flat while a person places them, "none" starts
wherever they are.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Sequence

import numpy as np

from ..config import DisplayConfig
from ..display import BallSpec, BallState
from .hardware_config import ResetConfig

log = logging.getLogger(__name__)
Period = Callable[[np.ndarray], BallState]
ResetDriver = Callable[[np.ndarray, np.ndarray, np.ndarray, np.ndarray], np.ndarray]
"""``driver(positions (n, 2) pixel, velocities (n, 2) pixel/s, targets (n, 2) pixel, moving (n,) bool)
-> heights (rows, cols) mm``: one control period's surface that moves the ``moving`` balls towards
their targets (the others are static obstacles, already at theirs)."""


class ResetError(RuntimeError):
    """The balls could not be brought to their start positions in time."""


def wait_visible(
    period: Period, balls: Sequence[BallSpec], config: DisplayConfig, cfg: ResetConfig, deadline: float
) -> BallState:
    while True:
        state = period(np.zeros(config.shape))
        if state.visible.all():
            return state
        if time.monotonic() > deadline:
            lost = [f"ball {i} ({b.colour})" for i, b in enumerate(balls) if not state.visible[i]]
            raise ResetError(f"reset: {', '.join(lost)} not seen by the ball tracker within {cfg.timeout_s:.1f} s")


def _placed(state: BallState, targets: np.ndarray, idx: np.ndarray, cfg: ResetConfig) -> np.ndarray:
    d = np.linalg.norm(state.positions[idx] - targets[idx], axis=1)
    v = np.linalg.norm(state.velocities[idx], axis=1)
    return (d < cfg.tolerance_px) & (v < cfg.max_speed_px_s) & state.visible[idx]


def drive_to(
    period: Period,
    state: BallState,
    targets: np.ndarray,
    balls: Sequence[BallSpec],
    config: DisplayConfig,
    cfg: ResetConfig,
    deadline: float,
    driver: ResetDriver,
) -> BallState:
    """``driver`` shapes the surface each period until every controlled ball is at its start; static
    balls must already be at theirs. Placed for 3 periods in a row counts."""
    moving = np.array([not b.static for b in balls])
    idx, fixed = np.flatnonzero(moving), np.flatnonzero(~moving)
    settled = 0
    while True:
        if _placed(state, targets, idx, cfg).all() and _placed(state, targets, fixed, cfg).all():
            settled += 1
            if settled >= 3:
                return state
        else:
            settled = 0
        if time.monotonic() > deadline:
            d = np.linalg.norm(state.positions - targets, axis=1)
            raise ResetError(
                f"automatic reset: balls not at their starts within {cfg.timeout_s:.1f} s "
                f"(distances {np.round(d, 2).tolist()} pixel, tolerance {cfg.tolerance_px})"
            )
        state = period(driver(state.positions, state.velocities, targets, moving))


def wait_placed(
    period: Period,
    state: BallState,
    targets: np.ndarray,
    balls: Sequence[BallSpec],
    config: DisplayConfig,
    cfg: ResetConfig,
    deadline: float,
) -> BallState:
    """Flat until a person has placed every ball at its start (at rest)."""
    log.warning(
        "place the balls at %s (pixel); waiting up to %.0f s",
        np.round(targets, 2).tolist(),
        max(deadline - time.monotonic(), 0.0),
    )
    idx = np.arange(len(balls))
    while not _placed(state, targets, idx, cfg).all():
        if time.monotonic() > deadline:
            raise ResetError(f"reset: balls not placed at their starts within {cfg.timeout_s:.1f} s")
        state = period(np.zeros(config.shape))
    return state


def _none(period: Period, state: BallState, *_) -> BallState:
    return state


STRATEGIES = {"wait": wait_placed, "none": _none}
"""The modes that need no driver ("apf" is ``drive_to``, which does)."""
