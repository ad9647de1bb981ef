"""A parameter-shared agent model (``agents.marl``) as a policy on any multi-ball shapeball env.

``SharedAgentPolicy(model, run, env)`` acts for every ball with one model from that ball's own
agent observation, composing the balls' proposals by the maximum (Eq. 23):

- ``predict(obs)`` on the centralised envs (``MultiBallEnv``, its vector env, the hardware multi-ball
  env): global vectors in, the surface in the env's action space out (one or a batch);
- ``policy(observations)`` on the PettingZoo env: {agent: agent vector} in, {agent: proposal (rows,
  cols) mm} out (the env composes them), as ``baselines.apf.APFAgents`` does.

An env observing the heights while the run did not is accepted (they are dropped). Actions are the
model's deterministic ones by default; the global state a MAPPO critic reads is never needed (its
actor does not read it).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any

import numpy as np

from baselines.apf import Geometry
from baselines.apf.batched import is_formation
from shapeball_env.envs.batch_core import core_of
from shapeball_env.observation import ObservationSpec

from .agent_actions import make_agent_map
from .agent_vec_env import AgentObservation
from .wrappers import heights_to_action


class SharedAgentPolicy:
    """One model for every ball (see the module docstring); ``run``: the run's ``MARLSpec``."""

    def __init__(self, model, run, env):
        self.model, self.run, self.env = model, run, env
        here = ObservationSpec.of(env)
        self.spec = dataclasses.replace(here, observe_heights=False)
        self.observe = AgentObservation(self.spec, run.critic == "central", run.velocity_scale_px_s)
        if self.observe.space.shape != model.observation_space.shape:
            raise ValueError(
                f"the model observes {model.observation_space.shape} entries, this env's balls "
                f"{self.observe.space.shape} ({here.n_balls} balls, {here.n_obstacles} obstacles): it was trained "
                f"on {run.env_id}"
            )
        self._here = here
        geometry = Geometry.of(core_of(env).cfg)
        self.map = make_agent_map(run.action, self.spec, geometry, formation=is_formation(env), **run.action_kwargs)
        self.action_space = getattr(env, "single_action_space", None) or _action_space(env)
        self.h_max = float(geometry.max_height_mm)

    # -- PettingZoo ------------------------------------------------------------------------------
    def proposals(self, agent_vectors: np.ndarray, deterministic: bool = True) -> np.ndarray:
        """(B, rows, cols) mm: the proposals of B agents from their raw agent vectors (B, agent size)."""
        raw = self._cut(np.asarray(agent_vectors, float).reshape(-1, self._here.agent_size), agent=True)
        actions, _ = self.model.predict(self.observe.agents(raw), deterministic=deterministic)
        return self.map.proposals(actions, raw)

    def __call__(self, observations: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        """{agent: proposal (rows, cols) float32 mm} for the live agents' observations."""
        agents = list(observations)
        if not agents:
            return {}
        heights = self.proposals(np.stack([np.asarray(observations[a]) for a in agents])).astype(np.float32)
        return dict(zip(agents, heights))

    # -- centralised envs ----------------------------------------------------------------------
    def surfaces(self, global_vectors: np.ndarray, deterministic: bool = True) -> np.ndarray:
        """(B, rows, cols) mm from B raw global vectors: every ball's proposal, composed by Eq. (23)."""
        g = np.asarray(global_vectors, float).reshape(-1, self._here.size)
        agents = self._here.agent_vectors(g).reshape(len(g) * self.spec.n_balls, -1)
        props = self.proposals(agents, deterministic)
        return props.reshape(len(g), self.spec.n_balls, *props.shape[1:]).max(axis=1)

    def predict(
        self, observation: Any, state: Any = None, episode_start: np.ndarray | None = None, deterministic: bool = True
    ) -> tuple[np.ndarray, Any]:
        batched = np.ndim(observation) == 2
        heights = self.surfaces(observation, deterministic)
        out = np.stack([heights_to_action(h, self.action_space, self.h_max) for h in heights])
        return (out if batched else out[0]), state

    def reset(self) -> None:
        """Stateless (kept for the interface the APF policy also offers)."""

    def _cut(self, vectors: np.ndarray, agent: bool) -> np.ndarray:
        """Vectors without the heights the env observes and the run did not."""
        if not self._here.observe_heights:
            return vectors
        return vectors[:, : (self.spec.agent_size if agent else self.spec.size)]


def _action_space(env):
    space = env.action_space
    return space(env.possible_agents[0]) if callable(space) else space


def load_shared_run(path, env, allow_list=None, config: bytes | None = None) -> SharedAgentPolicy:
    """A shared-agent run (folder, or a model zip with its ``config.yml`` beside it or one folder up)
    as a ``SharedAgentPolicy`` for ``env``; every file read once and, with an ``allow_list``
    (``sha256sum`` format), refused unless its SHA-256 is listed (``config``: the bytes of
    ``config.yml``, read and checked by the caller)."""
    import io

    import yaml
    from stable_baselines3 import PPO

    from shapeball_env.model_files import MAX_TEXT_BYTES, allow_list_of, read_checked
    from shapeball_env.plugins import RUN_CONFIG_FILE

    from .loader import find_run
    from .marl import spec_from

    run_dir, model_path = find_run(path)
    allowed = allow_list_of(allow_list)
    if config is None:
        config = read_checked(run_dir / RUN_CONFIG_FILE, allowed, MAX_TEXT_BYTES)
    run = spec_from(yaml.safe_load(config.decode("utf-8")))
    model = PPO.load(io.BytesIO(read_checked(model_path, allowed)), device="cpu")
    return SharedAgentPolicy(model, run, env)
