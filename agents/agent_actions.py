"""What one agent (one ball) of a parameter-shared multi-agent policy proposes, from its own
PettingZoo observation (``ObservationSpec.agent_vectors``): a surface in mm, which the env composes
with the other agents' by the maximum (Eq. 23).

- ``bump``: one Gaussian bump (Eq. 9, Table I's variance) at the own ball + ``radius_px`` * (dx, dy)
  pixel with peak (dh + 1) / 2 * ``peak_max_mm`` (default 15 mm, the APF's largest): a in [-1, 1]^3.
- ``apf_residual``: the APF agent's own bump (``baselines.apf.APFAgents``: Eqs. 19-21, or 24-25 on
  formation, then 6-11) with a residual in its parameters (``baselines.apf.residual``): centre +
  ``radius_px`` * (dx, dy), peak + ``scale_mm`` * dh. a = 0 is the APF agent exactly (the same
  batched computation).

``proposals(actions, agent_obs)``: (B, rows, cols) mm for B agents' actions (B, 3) and raw agent
vectors (B, agent size), clipped to [0, max_height_mm]. Units: pixel, mm.
"""

from __future__ import annotations

import numpy as np
from gymnasium import spaces

from baselines.apf import TABLE_I, Geometry, ppf
from baselines.apf.multi_policy import APFAgents
from baselines.apf.params import APFParams
from baselines.apf.residual import BumpResidual
from shapeball_env.observation import ObservationSpec


class AgentActionMap:
    """Base: ``space`` (Box [-1, 1]^3) and ``proposals(actions, agent_obs)``."""

    name = "agent_map"

    def __init__(self, spec: ObservationSpec, geometry: Geometry):
        self.spec, self.geometry = spec, geometry
        self.space = spaces.Box(-1.0, 1.0, (3,), np.float32)

    def proposals(self, actions: np.ndarray, agent_obs: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def _clip(self, h: np.ndarray) -> np.ndarray:
        return np.clip(h, 0.0, self.geometry.max_height_mm)


class AgentBump(AgentActionMap):
    """One free bump near the agent's own ball (see the module docstring)."""

    name = "bump"

    def __init__(
        self,
        spec: ObservationSpec,
        geometry: Geometry,
        radius_px: float = 2.0,
        peak_max_mm: float | None = None,
        formation: bool = False,
    ):
        super().__init__(spec, geometry)
        if not radius_px > 0:
            raise ValueError(f"radius_px must be > 0 pixel, got {radius_px!r}")
        self.radius_px = float(radius_px)
        self.peak_max_mm = float(peak_max_mm if peak_max_mm is not None else TABLE_I.h_rep_ratio * TABLE_I.h_req_max_mm)

    def proposals(self, actions, agent_obs):
        a = np.clip(np.asarray(actions, float).reshape(-1, 3), -1.0, 1.0)
        own = self.spec.split_agent(agent_obs).position
        g = self.geometry
        peaks = (a[:, 2] + 1.0) * 0.5 * self.peak_max_mm
        return self._clip(
            ppf.gaussian_surface_mm(own + self.radius_px * a[:, :2], peaks, TABLE_I.sigma2, g.rows, g.cols)
        )


class AgentAPFResidual(AgentActionMap):
    """The APF agent's bump with a residual in its own parameters (see the module docstring)."""

    name = "apf_residual"

    def __init__(
        self,
        spec: ObservationSpec,
        geometry: Geometry,
        radius_px: float = 1.0,
        scale_mm: float = 5.0,
        params: APFParams | str | None = None,
        formation: bool = False,
    ):
        super().__init__(spec, geometry)
        self.agents = APFAgents(spec, geometry, params, formation)
        self.residual = BumpResidual(radius_px, scale_mm)

    def proposals(self, actions, agent_obs):
        obs = np.asarray(agent_obs, float).reshape(-1, self.spec.agent_size)
        pos, vel, desired = self.agents.kinematics(obs)
        bumps = self.residual.bumps(self.agents.apf, pos, vel, desired, np.asarray(actions).reshape(-1, 1, 3))
        return self._clip(bumps[:, 0])


AGENT_MAPS: dict[str, type[AgentActionMap]] = {m.name: m for m in (AgentBump, AgentAPFResidual)}


def make_agent_map(
    name: str, spec: ObservationSpec, geometry: Geometry, formation: bool = False, **kwargs
) -> AgentActionMap:
    """An agent action map by name; unknown names raise ValueError naming the choices."""
    if name not in AGENT_MAPS:
        raise ValueError(f"unknown agent action map {name!r}; choose one of {sorted(AGENT_MAPS)}")
    return AGENT_MAPS[name](spec, geometry, formation=formation, **kwargs)
