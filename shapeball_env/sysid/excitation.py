"""Recordings that identify the ball's losses: launch the ball with a policy, then let it coast on a flat skin.

On a flat skin nothing pushes the ball, so its deceleration is the losses alone: the rolling resistance's
constant (3/5) g b / r and the damping's c u (``models.rolling_losses``). A fit then reads them without
leaning on how well the model reproduces the skin's push, which under a driving policy is twenty times
the smallest losses (``benchmarks/results/sysid_grid.md`` against ``sysid_grid_three_speeds.md``).
``shapeball run --policy apf-coast`` and ``shapeball evaluate --policy apf-coast`` give the APF launched
this way (``baselines.apf.plugin``).
"""

from __future__ import annotations

from typing import Any

import numpy as np

DEFAULT_LAUNCH_S = 1.0  # s: the APF's launch before the skin goes flat


class LaunchThenCoast:
    """``inner``'s actions for the first ``launch_s`` seconds of each episode (``control_period_s`` a
    step), then a flat skin (``flat``: the action space's low bound, mm) to the episode's end.

    Follows SB3's ``predict(obs, state, episode_start, deterministic)``; the step count restarts where
    ``episode_start`` is true or ``reset()`` is called (the evaluation harness does both)."""

    def __init__(self, inner: Any, launch_s: float, control_period_s: float, flat: np.ndarray):
        if not np.isfinite(launch_s) or launch_s < 0:
            raise ValueError(f"launch_s must be a finite duration >= 0 s, got {launch_s!r}")
        if not control_period_s > 0:
            raise ValueError(f"control_period_s must be > 0 s, got {control_period_s!r}")
        self.inner = inner
        self.launch_steps = round(launch_s / control_period_s)
        self.flat = np.asarray(flat, dtype=np.float32)
        self._step = 0

    def reset(self) -> None:
        self._step = 0
        if callable(getattr(self.inner, "reset", None)):
            self.inner.reset()

    def predict(self, observation: Any, state: Any = None, episode_start: Any = None, deterministic: bool = True):
        if episode_start is not None and bool(np.any(episode_start)):
            self._step = 0
        action, state = self.inner.predict(
            observation, state=state, episode_start=episode_start, deterministic=deterministic
        )
        self._step += 1
        if self._step > self.launch_steps:
            action = np.broadcast_to(self.flat, np.shape(action)).copy()
        return action, state
