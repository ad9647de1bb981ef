"""The APF for several balls (Sec. II-F, II-G): per-agent decisions for the PettingZoo env and a
centralised ``predict`` for the multi-ball Gymnasium env.

Desired velocity of ball n (KPF layer, ``batched.kpf_desired``):
  goal tasks: Eq. (19)-(21), attractor to its goal plus repulsion from the other balls and the
  static obstacles; formation: Eq. (24)-(25), attractor to the centroid of the balls on the surface
  plus the same repulsion; field tasks: the desired velocity in the observation (Eq. 18 or 29) plus
  the same repulsion (the attractor "arbitrarily replaced", end of Sec. II-F).
PPF layer: Eqs. (6-11), (9). ``APFAgents`` computes each ball's own surface from that agent's
observation alone (``ObservationSpec.split_agent``) and leaves the composition by maximum (Eq. 23)
to the env; ``CentralAPFPolicy`` computes all balls' surfaces from the global observation
(``ObservationSpec.split``) and composes them itself. Both read only observations, so they run
unchanged on a hardware display. Balls outside the surface neither repel nor count in the centroid.
Params: Table II for formation, Table I otherwise, unless given.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from gymnasium import spaces

from shapeball_env.envs.batch_core import core_of
from shapeball_env.observation import ObservationSpec

from .batched import (
    BatchedCentralAPFPolicy,
    SpecAPF,
    is_formation,
    kpf_desired,
    kpf_mode,
    resolve_params,
)
from .controller import Geometry
from .params import APFParams


class APFAgents(SpecAPF):
    """One APF decision per agent from its own observation (for ``ShapeBallParallelEnv``);
    ``formation``: the formation task's KPF (Eqs. 24-25)."""

    def __init__(
        self, spec: ObservationSpec, geometry: Geometry, params: APFParams | str | None = None, formation: bool = False
    ):
        super().__init__(spec, geometry, resolve_params(params, formation))
        self.formation, self.mode = formation, kpf_mode(spec, formation)

    @classmethod
    def from_env(cls, env, params: APFParams | str | None = None) -> APFAgents:
        """Build for a ``ShapeBallParallelEnv`` or its AEC form (wrapped or not, any display)."""
        return cls(ObservationSpec.of(env), Geometry.of(core_of(env).cfg), params, is_formation(env))

    def surface(self, observation: np.ndarray) -> np.ndarray:
        """This agent's own ball's surface in mm, Eq. (9): (rows, cols) for one agent vector,
        (B, rows, cols) for a batch of them (one ``BatchedAPF`` call)."""
        pos, vel, desired = self.kinematics(observation)
        return self.apf.heights(pos, vel, desired, np.ndim(observation) == 2)

    def kinematics(self, observation: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(position, velocity, KPF desired velocity), each (B, 1, 2) pixel or pixel/s, of the own
        ball of one agent vector or a batch of them (Eqs. 19-21, or 24-25 for formation)."""
        parts = self.spec.split_agent(observation)
        pos, vel, others = parts.position[:, None], parts.velocity[:, None], parts.others[:, None, :, :2]
        weight = self._on_surface(others)  # (B, 1, n - 1)
        desired = kpf_desired(self.params, self.mode, pos, parts.block[:, None], others, weight, parts.obstacles)
        return pos, vel, desired

    def act(self, observation: np.ndarray) -> np.ndarray:
        """(rows, cols) float32 heights in mm for one agent's observation."""
        return self.surface(observation).astype(np.float32)

    def __call__(self, observations: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        """Actions for every agent in ``observations`` (the env composes them by Eq. 23), all in one
        ``BatchedAPF`` call. Pass the live agents' observations only: the env rejects actions for
        finished agents."""
        agents = list(observations)
        if not agents:
            return {}
        heights = self.surface(np.stack([np.asarray(observations[a]) for a in agents])).astype(np.float32)
        return dict(zip(agents, heights))


class CentralAPFPolicy(BatchedCentralAPFPolicy):
    """All balls from the global observation (for ``MultiBallEnv``), SB3's ``predict`` interface,
    actions in ``action_space`` (None: heights in mm)."""

    def __init__(
        self,
        spec: ObservationSpec,
        geometry: Geometry,
        params: APFParams | str | None = None,
        formation: bool = False,
        action_space: spaces.Box | None = None,
    ):
        super().__init__(spec, geometry, params, formation)
        self.action_space = action_space or spaces.Box(
            0.0, geometry.max_height_mm, (geometry.rows, geometry.cols), np.float32
        )

    @classmethod
    def from_env(cls, env, params: APFParams | str | None = None) -> CentralAPFPolicy:
        """Build for a ``MultiBallEnv`` (wrapped or not, any display; a vector env's worlds)."""
        action_space = getattr(env, "single_action_space", env.action_space)
        spec, geometry = ObservationSpec.of(env), Geometry.of(core_of(env).cfg)
        return cls(spec, geometry, params, is_formation(env), action_space)

    def predict(
        self, observation: Any, state: Any = None, episode_start: np.ndarray | None = None, deterministic: bool = True
    ) -> tuple[np.ndarray, Any]:
        """Actions (one, or (B, ...) for a batch) and ``state`` unchanged."""
        lo, hi = self.action_space.low, self.action_space.high
        heights = self.surface(observation)
        return (lo + (hi - lo) * heights / self.geometry.max_height_mm).astype(self.action_space.dtype), state

    def __call__(self, observation):
        return self.predict(observation)[0]
