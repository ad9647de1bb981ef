"""Stable-Baselines3 ``VecEnv`` over a ``ShapeBallVectorEnv`` (N analytic worlds in one process).

``SB3VecAdapter(vector_env)`` puts the vector env in same-step autoreset (SB3's convention: a
finished world's last observation in ``infos[i]["terminal_observation"]`` and its reset
observation returned, ``infos[i]["TimeLimit.truncated"]`` for time limits). With ``flatten=True``
(default) a goal task's Dict observation becomes one Box [observation, desired_goal]
(``shapeball_env.flat_observation``, the form the evaluation harness gives a Box model) so that
``PPO("MlpPolicy", vec)`` trains on it; ``flatten=False`` keeps the Dict (MultiInputPolicy, HER).
With ``rescale_actions=True`` (default) the policy acts in [-1, 1] per actuator, mapped affinely to
[0, max_height_mm]. Per-world ``infos`` carry only what SB3 reads (terminal observation, time-limit
flag, ``is_success`` at episode ends, and on goal tasks ``ball_lost_now``); wrap in ``VecMonitor``
for episode statistics. ``get_images`` gives every world's image (``render_mode="rgb_array"``), so
SB3's ``VecVideoRecorder`` records the worlds tiled; on goal tasks ``compute_reward`` (reachable
through ``env_method``, as HER calls it) is the goal env's, so ``HerReplayBuffer`` relabels on it.

``VecActionMap`` and ``VecScaleObservation`` are ``wrappers.ActionMapWrapper`` and
``wrappers.ScaleObservation`` for all worlds at once (same maps, same fixed scaling), so a model
trained on ``make_analytic_vec_env`` (the YAML's ``env_wrapper`` translated) has the spaces of the
single env with those wrappers, and runs on the PyBullet env through ``agents.loader`` unchanged.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvWrapper

from shapeball_env.flat_observation import flat_goal_space, flatten_goal
from shapeball_env.observation import ObservationSpec

from . import hyperparams as hpmod
from .actions import ActionMap, make_action_map
from .wrappers import make_scales, scale_observation, scaled_space


class SB3VecAdapter(VecEnv):
    def __init__(self, vector_env, flatten: bool = True, rescale_actions: bool = True):
        env = vector_env.unwrapped
        if env.autoreset_mode != AutoresetMode.SAME_STEP:
            env.autoreset_mode = AutoresetMode.SAME_STEP
            env.metadata = {**env.metadata, "autoreset_mode": AutoresetMode.SAME_STEP}
        self.venv, self.flatten = env, flatten and isinstance(env.single_observation_space, spaces.Dict)
        obs_space = env.single_observation_space
        if self.flatten:
            obs_space = flat_goal_space(obs_space)
        act = env.single_action_space
        self._lo, self._hi = act.low.astype(np.float64), act.high.astype(np.float64)
        self.rescale = rescale_actions
        if rescale_actions:
            act = spaces.Box(-1.0, 1.0, act.shape, np.float32)
        super().__init__(env.num_envs, obs_space, act)
        self.metadata = {**self.metadata, "render_fps": env.metadata.get("render_fps", 30)}
        self._goal = hasattr(env.task, "goal_reward") and isinstance(env.single_observation_space, spaces.Dict)
        self._actions: np.ndarray | None = None
        self._seed: int | None = None

    def _obs(self, obs):
        return flatten_goal(obs) if self.flatten else obs

    def reset(self):
        obs, _ = self.venv.reset(seed=self._seed)
        self._seed = None
        return self._obs(obs)

    def seed(self, seed: int | None = None):
        self._seed = seed
        return [None if seed is None else seed + i for i in range(self.num_envs)]

    def step_async(self, actions: np.ndarray) -> None:
        a = np.asarray(actions, dtype=np.float64).reshape(self.num_envs, *self.venv.single_action_space.shape)
        if self.rescale:
            a = self._lo + (self._hi - self._lo) * (0.5 * (np.clip(a, -1.0, 1.0) + 1.0))
        self._actions = a

    def step_wait(self):
        obs, reward, terminated, truncated, info = self.venv.step(self._actions)
        done = terminated | truncated
        infos: list[dict[str, Any]]
        if self._goal:  # what compute_reward reads when HER relabels a stored transition
            lost = np.where(done, info["final_info"]["ball_lost_now"], False) if done.any() else done
            infos = [{"ball_lost_now": b} for b in lost.tolist()]
        else:
            infos = [{} for _ in range(self.num_envs)]
        if done.any():
            final_obs, final_info = info["final_obs"], info["final_info"]
            success = final_info.get("is_success")
            for w in np.flatnonzero(done):
                fo = final_obs[w]
                infos[w]["terminal_observation"] = flatten_goal(fo) if self.flatten else fo
                infos[w]["TimeLimit.truncated"] = bool(truncated[w] and not terminated[w])
                if success is not None:
                    infos[w]["is_success"] = bool(success[w])
        return self._obs(obs), reward.astype(np.float32), done, infos

    def compute_reward(self, achieved_goal, desired_goal, info) -> np.ndarray:
        """The goal env's ``compute_reward`` for every world (goal tasks): the task's goal reward on
        goals (pixel) with any leading dimensions, minus ``off_surface_penalty`` where ``info`` (a dict
        or an array of the per-world dicts ``step_wait`` returns) says the ball was lost; HER calls
        it through ``env_method``."""
        if not self._goal:
            raise AttributeError(f"{type(self.venv).__name__} is not on a goal task: it has no compute_reward")
        reward = np.asarray(self.venv.task.goal_reward(achieved_goal, desired_goal), np.float64)
        if isinstance(info, dict):
            lost = np.full(reward.shape, float(info.get("ball_lost_now", False)))
        else:
            lost = np.array([float(i.get("ball_lost_now", False)) for i in np.ravel(info)]).reshape(reward.shape)
        return reward - self.venv.config.off_surface_penalty * lost

    def get_images(self) -> list[np.ndarray | None]:
        """Every world's top view (the single env's image, uint8 RGB) with ``render_mode="rgb_array"``."""
        images = self.venv.render()
        return list(images) if images is not None else [None] * self.num_envs

    def close(self) -> None:
        self.venv.close()

    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        return [self._attr(attr_name) for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        setattr(self.venv, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs) -> list[Any]:
        return [self._attr(method_name)(*method_args, **method_kwargs) for _ in self._get_indices(indices)]

    def _attr(self, name: str) -> Any:
        """An attribute of the vector env, or ``compute_reward`` (the worlds' goal env method, here)."""
        return self.compute_reward if name == "compute_reward" and self._goal else getattr(self.venv, name)

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]


class VecActionMap(VecEnvWrapper):
    """Policy actions in ``map.space`` -> heights (mm) for every world, from the raw observations.

    Sits directly on an ``SB3VecAdapter(..., rescale_actions=False)`` (actions in mm)."""

    def __init__(self, venv: SB3VecAdapter, action: str | ActionMap = "repulsor", **map_kwargs):
        self.map = action if isinstance(action, ActionMap) else make_action_map(action, venv.venv, **map_kwargs)
        super().__init__(venv, action_space=self.map.space)
        self._obs: Any = None

    def reset(self):
        self._obs = self.venv.reset()
        return self._obs

    def step_async(self, actions: np.ndarray) -> None:
        if self._obs is None:
            raise RuntimeError("call reset() before step()")
        self.venv.step_async(self.map.heights_batch(np.asarray(actions), self._obs))

    def step_wait(self):
        obs, reward, done, infos = self.venv.step_wait()
        self._obs = obs
        return obs, reward, done, infos


class VecScaleObservation(VecEnvWrapper):
    """``wrappers.ScaleObservation`` on batched observations (terminal observations too)."""

    def __init__(self, venv: VecEnv, velocity_scale_px_s: float = 5.0):
        spec = ObservationSpec.of(venv.unwrapped.venv)  # the vector env under the SB3VecAdapter
        self._scales = make_scales(venv.observation_space, spec, velocity_scale_px_s)
        super().__init__(venv, observation_space=scaled_space(self._scales))

    def reset(self):
        return scale_observation(self._scales, self.venv.reset())

    def step_wait(self):
        obs, reward, done, infos = self.venv.step_wait()
        for info in infos:
            if "terminal_observation" in info:
                info["terminal_observation"] = scale_observation(self._scales, info["terminal_observation"])
        return scale_observation(self._scales, obs), reward, done, infos

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs) -> list[Any]:
        """As the wrapped env's; ``compute_reward`` gets the goals unscaled (HER relabels scaled ones),
        as ``wrappers.ScaleObservation.compute_reward`` does."""
        if method_name == "compute_reward" and "achieved_goal" in self._scales:
            achieved, desired, *rest = method_args
            method_args = (
                self._scales["achieved_goal"].unscale(achieved),
                self._scales["desired_goal"].unscale(desired),
                *rest,
            )
        return self.venv.env_method(method_name, *method_args, indices=indices, **method_kwargs)


VEC_WRAPPERS = {"ActionMapWrapper": VecActionMap, "ScaleObservation": VecScaleObservation}


def make_analytic_vec_env(env_id: str, n_envs: int, env_kwargs: dict | None, wrappers, seed: int | None = None):
    """``gym.make_vec`` on the analytic backend, adapted to SB3, with the YAML's ``env_wrapper`` list
    translated to their batched forms (``VEC_WRAPPERS``); goal tasks keep their Dict observation."""
    import gymnasium as gym

    kwargs = dict(env_kwargs or {})
    kwargs["config"] = {k: v for k, v in dict(kwargs.get("config") or {}).items() if k != "backend"}
    vec = gym.make_vec(env_id, num_envs=int(n_envs), vectorization_mode="vector_entry_point", **kwargs)
    env: VecEnv = SB3VecAdapter(vec, flatten=False, rescale_actions=False)
    for name, kw in hpmod.wrapper_specs(wrappers):
        short = name.rsplit(".", 1)[-1]
        if short not in VEC_WRAPPERS:
            known = list(VEC_WRAPPERS)
            raise ValueError(f"wrapper {name} has no batched form for the analytic backend; known: {known}")
        env = VEC_WRAPPERS[short](env, **kw)
    if seed is not None:
        env.seed(seed)
        env.action_space.seed(seed)
    return env
