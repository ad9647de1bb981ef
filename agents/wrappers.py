"""Gymnasium wrappers that put a shapeball env in the form SB3 learns from.

``ActionMapWrapper`` makes the policy act through an ``actions.ActionMap`` (raw, repulsor, dct,
residual); it must sit directly on the shapeball env (or on wrappers that leave observations
unchanged), because the maps read the raw observation (ball position in pixel, goal, obstacles).
``ScaleObservation`` maps every Box of the observation affinely from its bounds to [-1, 1]
(fixed, so a saved model needs no running statistics), except the balls' velocities (pixel/s,
where the env's ``ObservationSpec`` puts them), which are divided by ``velocity_scale_px_s``
instead: their bounds (+-50 pixel/s, reached only by a falling ball) would squash the usual 0-5
pixel/s to a few hundredths. It keeps HER's ``compute_reward`` exact by unscaling goals before
calling the env's own.
Both are usable from rl-zoo3-format YAML (``env_wrapper:``).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from shapeball_env.observation import ObservationSpec

from .actions import ActionMap, make_action_map


class ActionMapWrapper(gym.Wrapper):
    """Policy action in ``map.space`` -> heights (mm) -> the inner env's action space."""

    def __init__(self, env: gym.Env, action: str | ActionMap = "repulsor", **map_kwargs):
        super().__init__(env)
        self.map = action if isinstance(action, ActionMap) else make_action_map(action, env, **map_kwargs)
        self.action_space = self.map.space
        self._obs: Any = None

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        self._obs = obs
        return obs, info

    def step(self, action):
        if self._obs is None:
            raise RuntimeError("call reset() before step()")
        inner = heights_to_action(self.map.heights(action, self._obs), self.env.action_space, self.map.h_max)
        obs, reward, terminated, truncated, info = self.env.step(inner)
        self._obs = obs
        return obs, reward, terminated, truncated, info


def heights_to_action(heights_mm: np.ndarray, action_space: spaces.Box, h_max_mm: float) -> np.ndarray:
    """Heights in [0, h_max_mm] -> the same surface in ``action_space`` (identity for the env's own mm Box)."""
    lo, hi = action_space.low, action_space.high
    return (lo + (hi - lo) * (np.asarray(heights_mm, float).reshape(action_space.shape) / h_max_mm)).astype(
        action_space.dtype
    )


class _BoxScale:
    """Affine map of one Box to [-1, 1] and back; ``typical`` {index: scale} maps x[i] -> x[i] / scale."""

    def __init__(self, box: spaces.Box, typical: dict[int, float] | None = None):
        if not (np.all(np.isfinite(box.low)) and np.all(np.isfinite(box.high))):
            raise ValueError("ScaleObservation needs finite observation bounds")
        self.low, self.high = box.low.astype(np.float64), box.high.astype(np.float64)
        self.half = np.where(self.high > self.low, 0.5 * (self.high - self.low), 1.0)
        self.mid = 0.5 * (self.high + self.low)
        for i, scale in (typical or {}).items():
            self.half[i], self.mid[i] = scale, 0.0
        lo, hi = (self.low - self.mid) / self.half, (self.high - self.mid) / self.half
        self.space = spaces.Box(lo.astype(np.float32), hi.astype(np.float32), dtype=np.float32)

    def scale(self, x):
        return ((np.asarray(x, np.float64) - self.mid) / self.half).astype(np.float32)

    def unscale(self, y):
        return np.asarray(y, np.float64) * self.half + self.mid


class ScaleObservation(gym.ObservationWrapper):
    """Each Box (or each Box of a Dict) of the observation scaled from its bounds to [-1, 1]; the
    ball velocity (pixel/s) divided by ``velocity_scale_px_s`` (so +-50 pixel/s -> +-10)."""

    def __init__(self, env: gym.Env, velocity_scale_px_s: float = 5.0):
        super().__init__(env)
        self._scales = make_scales(env.observation_space, ObservationSpec.of(env), velocity_scale_px_s)
        self.observation_space = scaled_space(self._scales)

    def observation(self, observation):
        return scale_observation(self._scales, observation)

    def unscale(self, observation):
        if None in self._scales:
            return self._scales[None].unscale(observation)
        return {k: self._scales[k].unscale(v) for k, v in observation.items()}

    def compute_reward(self, achieved_goal, desired_goal, info):
        """The env's reward on unscaled goals (HER relabels scaled goals)."""
        a = self._scales["achieved_goal"].unscale(achieved_goal)
        d = self._scales["desired_goal"].unscale(desired_goal)
        return self.env.unwrapped.compute_reward(a, d, info)


def velocity_indices(spec: ObservationSpec) -> np.ndarray:
    """Where the balls' velocities (pixel/s) lie in the observation vector, as ``spec.split`` reads them."""
    index = np.arange(spec.size, dtype=float)
    obs = {"observation": index, "desired_goal": np.zeros(2)} if spec.goal_dict else index
    return spec.split(obs).velocities.ravel().astype(int)


def make_scales(space: spaces.Space, spec: ObservationSpec, velocity_scale_px_s: float = 5.0) -> dict:
    """{Dict key or None: _BoxScale} for the observation space of an env with ``spec``."""
    if velocity_scale_px_s <= 0:
        raise ValueError("velocity_scale_px_s must be > 0")
    vel = {int(i): velocity_scale_px_s for i in velocity_indices(spec)}
    if isinstance(space, spaces.Dict):
        return {k: _BoxScale(s, vel if k == "observation" else None) for k, s in space.spaces.items()}
    return {None: _BoxScale(space, vel)}


def scaled_space(scales: dict) -> spaces.Space:
    if None in scales:
        return scales[None].space
    return spaces.Dict({k: s.space for k, s in scales.items()})


def scale_observation(scales: dict, observation):
    if None in scales:
        return scales[None].scale(observation)
    return {k: scales[k].scale(v) for k, v in observation.items()}
