"""The APF as a policy with Stable-Baselines3's ``predict`` interface, on shapeball observations.

It reads only observations, through the env's ``ObservationSpec`` (so it runs unchanged on the
simulated and the hardware envs, and under ``stable_baselines3.common.evaluation.evaluate_policy``
with single or batched observations): goal tasks: attractor to the goal (Eq. 19) plus repulsion from
the obstacles in the observation (Eqs. 20-21); field tasks: the desired velocity carried in the
observation (the task's Eq. 18 or 29 field), unless a ``field`` callable overrides it. One
observation goes through ``APFController.surface``, a batch of B through one ``BatchedAPF`` call
(equal per world to rounding).

Velocity: the observation's velocity by default; ``estimate_velocity=True`` instead applies the
paper's filter (Eqs. 26-28) to the observed positions at the control rate, one filter per world of
a batch (``episode_start`` or ``reset`` clears them).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces

from shapeball_env.envs.batch_core import core_of
from shapeball_env.observation import ObservationSpec
from shapeball_env.sensing import WeightedVelocityFilter

from . import kpf
from .batched import BatchedAPFPolicy
from .controller import Geometry
from .params import TABLE_I, APFParams


class APFPolicy(BatchedAPFPolicy):
    """The single-ball APF with actions in ``action_space`` (None: heights in mm, the env's own Box)."""

    def __init__(
        self,
        spec: ObservationSpec,
        geometry: Geometry,
        params: APFParams | str = TABLE_I,
        action_space: spaces.Box | None = None,
        field: kpf.Field | None = None,
        estimate_velocity: bool = False,
        control_hz: float = 26.0,
    ):
        super().__init__(spec, geometry, params, field)
        self.observation_space = spec.space()
        self.action_space = action_space or spaces.Box(0.0, geometry.max_height_mm, (spec.rows, spec.cols), np.float32)
        self.estimate_velocity, self.control_hz = estimate_velocity, control_hz
        self._filters: list[WeightedVelocityFilter] = []
        lo, hi = self.action_space.low, self.action_space.high
        self._action_is_mm = bool(np.all(lo == 0) and np.allclose(hi, geometry.max_height_mm))

    @classmethod
    def from_env(cls, env, params: APFParams | str = TABLE_I, **kwargs) -> APFPolicy:
        """Build for a shapeball env (simulated or hardware, wrapped or not; a vector env's worlds)."""
        config = core_of(env).cfg
        action_space = getattr(env, "single_action_space", env.action_space)
        kwargs.setdefault("control_hz", config.control_hz)
        return cls(ObservationSpec.of(env), Geometry.of(config), params, action_space, **kwargs)

    # -- SB3 interface ---------------------------------------------------------------------------
    def predict(
        self, observation: Any, state: Any = None, episode_start: np.ndarray | None = None, deterministic: bool = True
    ) -> tuple[np.ndarray, Any]:
        """Actions (one, or (B, ...) for a batch) and ``state`` unchanged."""
        velocities = None
        if self.estimate_velocity:
            positions = self.spec.split(observation).positions
            self._sync_filters(len(positions), episode_start)
            velocities = np.stack([f.update(p) for f, p in zip(self._filters, positions)])
        return self._heights_to_action(self.surface(observation, velocities)), state

    def __call__(self, observation):
        return self.predict(observation)[0]

    def reset(self) -> None:
        """Forget velocity-filter history (call at episode start when not using ``episode_start``)."""
        for f in self._filters:
            f.reset()

    # -- internals -------------------------------------------------------------------------------
    def _heights_to_action(self, heights_mm: np.ndarray) -> np.ndarray:
        if self._action_is_mm:
            return heights_mm.astype(self.action_space.dtype)
        lo, hi = self.action_space.low, self.action_space.high
        scaled = lo + (hi - lo) * (heights_mm / self.geometry.max_height_mm)
        return scaled.astype(self.action_space.dtype)

    def _sync_filters(self, n: int, episode_start) -> None:
        if len(self._filters) != n:
            self._filters = [WeightedVelocityFilter(self.control_hz) for _ in range(n)]
        if episode_start is not None:
            for f, start in zip(self._filters, np.atleast_1d(episode_start)):
                if start:
                    f.reset()
