"""The actuators of N displays, one model for both backends (``SimDisplay`` uses N = 1).

Per control period T and world: target = clip(gain * command, 0, max_height_mm) is latched and
takes effect ``d = round(actuator_delay_s / T)`` periods later (command-to-motion delay; flat before
the first command arrives). At each of the ``skin_updates_per_step`` updates (dt = T / updates) the
heights move by a first-order lag toward the delayed target, at most ``actuator_max_rate_mm_s`` dt:
  h += clip((1 - exp(-dt / tau)) (target - h), -rate dt, rate dt)   (h = target when tau = 0; no clip at rate 0)
and stay constant until the next update. Gains: clip(1 + gain_spread * N(0, 1), 0) per actuator, drawn
first from each world's ``np.random.default_rng(seed)``. The lag, rate and delay may differ per world
(domain randomisation: ``set_world``). Heights in mm.
"""

from __future__ import annotations

import math

import numpy as np

from ..config import SimConfig, require_sim_config


class Actuators:
    def __init__(self, num_worlds: int, config: SimConfig):
        self.config = require_sim_config(config, "Actuators")
        shape = (num_worlds, *config.shape)
        self.command = np.zeros(shape)
        self.actual = np.zeros(shape)
        self.gains = np.ones(shape)
        self._dt = config.control_period_s / config.skin_updates_per_step
        self.lag = np.ones((num_worlds, 1, 1))
        self.rate_step = np.zeros((num_worlds, 1, 1))  # mm per update, 0: no limit
        self.delay = np.zeros(num_worlds, dtype=np.intp)
        depth = int(
            round(config.randomization.upper("actuator_delay_s", config.actuator_delay_s) / config.control_period_s)
        )
        self._history = np.zeros((depth + 1, *shape))  # latched targets, ring buffer over control periods
        self._count = np.zeros(num_worlds, dtype=np.intp)
        self._target = np.zeros(shape)
        self._ar = np.arange(num_worlds)
        for w in range(num_worlds):
            self.set_world(w, config)

    def set_world(self, w: int, config: SimConfig) -> None:
        """World ``w``'s lag, rate and delay from ``config`` (e.g. a randomised copy); ValueError if its
        delay exceeds the history this batch keeps."""
        tau = config.actuator_tau_s
        self.lag[w] = 1.0 if tau == 0 else 1.0 - math.exp(-self._dt / tau)
        self.rate_step[w] = config.actuator_max_rate_mm_s * self._dt
        d = config.actuator_delay_steps
        if d >= len(self._history):
            raise ValueError(
                f"display.actuator_delay_s {config.actuator_delay_s:g} s is {d} control periods, more than the "
                f"{len(self._history) - 1} this display keeps (raise its actuator_delay_s or randomisation range)"
            )
        self.delay[w] = d
        self._limited = bool(np.any(self.rate_step > 0))

    def reset(self, worlds: np.ndarray | list[int], rngs: list[np.random.Generator] | None, gain_spreads=None) -> None:
        """Flatten ``worlds`` and draw their gains, one generator per world (consumed first);
        ``gain_spreads`` per world (default: the config's); ``rngs`` None: no spread, every gain 1."""
        c = self.config
        self.command[worlds] = 0.0
        self.actual[worlds] = 0.0
        self._history[:, worlds] = 0.0
        self._count[worlds] = 0
        spreads = [c.gain_spread] * len(worlds) if gain_spreads is None else gain_spreads
        if rngs is None:
            if any(spreads):
                raise ValueError("a gain spread needs one generator per world")
            self.gains[worlds] = 1.0
            return
        for w, rng, spread in zip(worlds, rngs, spreads):
            self.gains[w] = np.clip(1.0 + spread * rng.standard_normal(c.shape), 0.0, None) if spread else 1.0

    def hold(self, worlds, heights_mm: np.ndarray) -> None:
        """Set ``worlds`` at ``heights_mm`` at once (command, actual and the delayed targets)."""
        self.actual[worlds] = heights_mm
        self.command[worlds] = heights_mm
        self._history[:, worlds] = heights_mm

    def begin_period(self) -> None:
        """Latch this period's target from the command; the target in force is ``delay`` periods old."""
        q = len(self._history)
        if q == 1:
            np.clip(self.gains * self.command, 0.0, self.config.max_height_mm, out=self._target)
            return
        slot = self._count % q
        self._history[slot, self._ar] = np.clip(self.gains * self.command, 0.0, self.config.max_height_mm)
        self._target[:] = self._history[(self._count - self.delay) % q, self._ar]
        self._count += 1

    def update(self) -> None:
        """One skin update of the lag (and rate limit)."""
        if not self._limited:
            self.actual += self.lag * (self._target - self.actual)
            return
        step = self.lag * (self._target - self.actual)
        limit = np.where(self.rate_step > 0, self.rate_step, np.inf)
        self.actual += np.clip(step, -limit, limit)
