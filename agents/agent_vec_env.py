"""Stable-Baselines3 ``VecEnv`` whose sub-envs are the (world, ball) pairs of a multi-ball vector env:
parameter-shared multi-agent PPO with SB3's own ``PPO``.

``AgentPairVecEnv(vector_env, agent_map, critic, reward_mix)`` over a ``MultiBallVectorEnv`` of N
worlds x n balls has N * n sub-envs, pair k = (world k // n, ball k % n). Each pair observes its
ball's PettingZoo agent vector (``ObservationSpec.agent_vectors``: what ``ShapeBallParallelEnv``
gives that agent), scaled by ``AgentObservation``; with ``critic="central"`` (MAPPO) the world's
global state (the multi-ball env's vector, ``state()`` of the PettingZoo env) follows it, for the
critic of ``agents.mappo.CentralCriticPolicy`` (the actor reads only the agent part). Each pair acts
in its ``agent_actions`` map (3 numbers); a world's surface is the maximum of its agents' proposals
(Eq. 23), as the PettingZoo env composes them. Reward of pair (w, i): (1 - ``reward_mix``) * own +
``reward_mix`` * the mean over the world's balls, own being ball i's reward of the multi-ball env
(task reward, collision and loss penalties). A world's episode ends for all its pairs at once (a lost
ball ends it, as ``lost_ball_ends_episode=True`` in the PettingZoo env), but only the lost ball's pair
is terminated: the others are truncated (``TimeLimit.truncated``, so PPO bootstraps their values from
the terminal observation), so that no ball gains from another's loss ending its episode of negative
rewards. SB3's conventions for the rest (same-step autoreset, ``terminal_observation``,
``is_success`` of the ball at the end).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode
from stable_baselines3.common.vec_env.base_vec_env import VecEnv

from shapeball_env.observation import ObservationSpec

from .agent_actions import AgentActionMap
from .wrappers import _BoxScale, velocity_indices

CRITICS = ("independent", "central")


def agent_velocity_indices(spec: ObservationSpec) -> np.ndarray:
    """Where the balls' velocities (pixel/s) lie in an agent vector (own, then the others')."""
    parts = spec.split_agent(np.arange(spec.agent_size, dtype=float))
    return np.concatenate([parts.velocity.ravel(), parts.others[..., 2:].ravel()]).astype(int)


class AgentObservation:
    """Raw global vectors (B, size) -> the pairs' model observations (B * n, dim), float32.

    The agent vector scaled affinely from its bounds to [-1, 1], velocities divided by
    ``velocity_scale_px_s`` (as ``wrappers.ScaleObservation``); ``central``: the scaled global vector
    appended. ``spec`` must not observe heights (the policies here do not read them)."""

    def __init__(self, spec: ObservationSpec, central: bool, velocity_scale_px_s: float = 5.0):
        if spec.observe_heights:
            raise ValueError("the shared agent policies read no heights: build the env with observe_heights=False")
        if not velocity_scale_px_s > 0:
            raise ValueError(f"velocity_scale_px_s must be > 0 pixel/s, got {velocity_scale_px_s!r}")
        self.spec, self.central = spec, bool(central)
        v = float(velocity_scale_px_s)
        self.agent_scale = _BoxScale(spec.agent_space(), {int(i): v for i in agent_velocity_indices(spec)})
        self.state_scale = _BoxScale(spec.vector_space(), {int(i): v for i in velocity_indices(spec)})
        self.agent_size = spec.agent_size
        lo, hi = self.agent_scale.space.low, self.agent_scale.space.high
        if self.central:
            lo = np.concatenate([lo, self.state_scale.space.low])
            hi = np.concatenate([hi, self.state_scale.space.high])
        self.space = spaces.Box(lo, hi, dtype=np.float32)

    def agents(self, agent_vectors: np.ndarray, states: np.ndarray | None = None) -> np.ndarray:
        """Model observations from raw agent vectors (B, agent size) and, for a central critic, their
        worlds' global vectors (B, size) (None: zeros; the actor never reads them)."""
        own = self.agent_scale.scale(np.asarray(agent_vectors).reshape(-1, self.agent_size))
        if not self.central:
            return own
        if states is None:
            return np.concatenate([own, np.zeros((len(own), self.spec.size), np.float32)], axis=1)
        return np.concatenate([own, self.state_scale.scale(np.asarray(states).reshape(len(own), -1))], axis=1)

    def __call__(self, global_vectors: np.ndarray) -> np.ndarray:
        g = np.asarray(global_vectors).reshape(-1, self.spec.size)
        n = self.spec.n_balls
        agents = self.spec.agent_vectors(g).reshape(len(g) * n, -1)
        return self.agents(agents, np.repeat(g, n, axis=0) if self.central else None)


class AgentPairVecEnv(VecEnv):
    """The (world, ball) pairs of a multi-ball vector env as SB3 sub-envs (see the module docstring)."""

    def __init__(
        self,
        vector_env,
        agent_map: AgentActionMap,
        critic: str = "independent",
        reward_mix: float = 0.0,
        velocity_scale_px_s: float = 5.0,
    ):
        if critic not in CRITICS:
            raise ValueError(f"critic must be one of {CRITICS}, got {critic!r}")
        if not 0.0 <= reward_mix <= 1.0:
            raise ValueError(f"reward_mix must be in [0, 1], got {reward_mix!r}")
        env = vector_env.unwrapped
        if not env.multi:
            raise ValueError("AgentPairVecEnv needs a multi-ball vector env (gym.make_vec of a multi-ball id)")
        env.autoreset_mode = AutoresetMode.SAME_STEP
        env.metadata = {**env.metadata, "autoreset_mode": AutoresetMode.SAME_STEP}
        self.venv, self.map, self.reward_mix = env, agent_map, float(reward_mix)
        self.spec: ObservationSpec = env.observation_spec
        self.worlds, self.n = env.num_envs, self.spec.n_balls
        self.observe = AgentObservation(self.spec, critic == "central", velocity_scale_px_s)
        super().__init__(self.worlds * self.n, self.observe.space, agent_map.space)
        self._global: np.ndarray | None = None
        self._actions: np.ndarray | None = None
        self._seed: int | None = None
        self.last_info: dict[str, Any] = {}  # the vector env's info of the last step (final_info included)

    @property
    def task(self):
        """The vector env's task (its reward parameters, e.g. an obstacle's ``collision_penalty``)."""
        return self.venv.task

    def surfaces(self, actions: np.ndarray, global_vectors: np.ndarray) -> np.ndarray:
        """(N, rows, cols) mm: each world's maximum (Eq. 23) of its agents' proposals."""
        agents = self.spec.agent_vectors(global_vectors).reshape(self.worlds * self.n, -1)
        props = self.map.proposals(actions, agents)
        return props.reshape(self.worlds, self.n, *props.shape[1:]).max(axis=1)

    def reset(self):
        obs, _ = self.venv.reset(seed=self._seed)
        self._seed = None
        self._global = np.asarray(obs)
        return self.observe(self._global)

    def seed(self, seed: int | None = None):
        self._seed = seed
        return [None if seed is None else seed + i for i in range(self.num_envs)]

    def step_async(self, actions: np.ndarray) -> None:
        if self._global is None:
            raise RuntimeError("call reset() before step()")
        self._actions = np.asarray(actions, float).reshape(self.num_envs, -1)

    def step_wait(self):
        obs, _, terminated, truncated, info = self.venv.step(self.surfaces(self._actions, self._global))
        done = terminated | truncated
        self.last_info = info
        own = np.asarray(info["reward_per_ball"], float).copy()
        final_info = info.get("final_info", {}) if done.any() else {}
        if done.any():
            own[done] = np.asarray(final_info["reward_per_ball"])[done]
        reward = (1.0 - self.reward_mix) * own + self.reward_mix * own.mean(axis=1, keepdims=True)
        self._global = np.asarray(obs)
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        if done.any():
            success = final_info.get("success_per_ball")
            lost = np.asarray(final_info["balls_lost"])
            for w in np.flatnonzero(done):
                terminal = self.observe(info["final_obs"][w][None])
                for i in range(self.n):
                    k = w * self.n + i
                    infos[k]["terminal_observation"] = terminal[i]
                    # only a ball's own loss ends its episode; the others are cut (their values bootstrap)
                    infos[k]["TimeLimit.truncated"] = not bool(lost[w][i])
                    if success is not None:
                        infos[k]["is_success"] = bool(success[w][i] and not lost[w][i])
        dones = np.repeat(done, self.n)
        return self.observe(self._global), reward.reshape(-1).astype(np.float32), dones, infos

    def close(self) -> None:
        self.venv.close()

    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        return [getattr(self.venv, attr_name) for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        setattr(self.venv, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs) -> list[Any]:
        return [getattr(self.venv, method_name)(*method_args, **method_kwargs) for _ in self._get_indices(indices)]

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]
