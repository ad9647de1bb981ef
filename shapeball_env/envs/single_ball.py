"""Single-ball Gymnasium env: one controlled ball (plus the task's static obstacles) on a display.

Action: ``Box(0, max_height_mm, (rows, cols), float32)``, the actuator heights in mm. Wrong shape,
NaN or inf raise ``ValueError``; values outside [0, max] are clipped and ``info["action_clipped"]``
counts them. Terminated when the ball leaves the surface; truncated by ``gym.make``'s ``TimeLimit``
or by the display giving up (hardware); both may be True on one step (``batch_core``'s rule).
Wrap with ``gymnasium.wrappers.RescaleAction(env, -1.0, 1.0)`` for RL libraries.

Observation: ``shapeball_env.observation.ObservationSpec`` (``env.observation_spec``): the vector
of ball position x, y (pixel), velocity vx, vy (pixel/s), the desired velocity at the ball (pixel/s;
velocity-field and limit-cycle tasks), obstacle positions (pixel, 2 each; obstacle task), actual
actuator heights (mm, row-major) if ``observe_heights``. Goal tasks (position, obstacle) return a
Dict with ``observation``, ``achieved_goal`` (ball x, y) and ``desired_goal`` (goal x, y) and have a
vectorised ``compute_reward`` for HER.

A view on a ``BatchCore`` of one world: ``display`` (any ``Display``: a hardware display, an
``AnalyticDisplay``) or, when None, a new world of ``config.backend``.

``render_mode``: ``"rgb_array"`` (``render()`` returns the top view, RGB uint8) or ``"human"`` (a pygame
window, the ``viewer`` extra, drawn at every reset and step in real time). ``close()`` frees the
display (the PyBullet client) and the window; a later ``reset()`` builds a new display where the env
built its own (a display it was given stays closed).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from ..display import Display
from ..tasks import goal_conditioned
from ..viewer import RENDER_MODES, make_viewer
from .batch_core import world_info
from .build import build_core
from .env_config import EnvConfig


class ShapeBallEnv(gym.Env):
    """Single ball on a field task (velocity field, limit cycle): Box observations."""

    metadata = {"render_modes": RENDER_MODES, "render_fps": 26}
    action_space: spaces.Box  # the actuator heights (mm)

    def __init__(
        self,
        task: str = "position",
        config: EnvConfig | dict | None = None,
        render_mode: str | None = None,
        display: Display | None = None,
    ):
        self.render_mode = render_mode
        goal = goal_conditioned(task)
        if goal != isinstance(self, ShapeBallGoalEnv):
            raise ValueError(f"task {task!r} needs {'ShapeBallGoalEnv' if goal else 'ShapeBallEnv'}")
        built = build_core(task, 1, config, display=display, dict_goals=True)
        self.config, self.task, self.observation_spec, self.core = built.config, built.task, built.spec, built.core
        self._viewer = make_viewer(render_mode, f"shapeball: {task}")
        dcfg = self.core.cfg
        self.metadata = {**self.metadata, "render_fps": dcfg.control_hz}
        self.action_space = spaces.Box(0.0, dcfg.max_height_mm, dcfg.shape, np.float32)
        self.observation_space = self.observation_spec.space()

    @property
    def display(self) -> Display:
        """The display the ball rolls on (a new one after a reset that followed ``close()``)."""
        assert self.core.world is not None  # an env's core drives one world
        return self.core.world

    def _observation(self, batched):
        if isinstance(batched, dict):
            return {k: v[0] for k, v in batched.items()}
        return batched[0]

    # -- Gymnasium API ---------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        self.core.reopen_if_closed()
        self.core.check_open()
        super().reset(seed=seed)
        self.core.seed_world(self.np_random)
        self.core.reset([0], options)
        info = world_info(self.core.info(), 0)
        info["ball_lost_now"] = False
        if self._viewer is not None:
            self.render()
        return self._observation(self.core.observations()), info

    def step(self, action):
        t = self.core.transition(action, batched=False)
        info = world_info(t.info, 0)
        info["ball_lost_now"] = bool(t.lost_now[0, 0])
        if self._viewer is not None:
            self.render()
        return (
            self._observation(t.observations),
            float(t.rewards[0, 0]),
            bool(t.terminated[0]),
            bool(t.truncated[0]),
            info,
        )

    def render(self):
        """The top view (RGB uint8) for ``rgb_array``; shown in the window for ``human`` (returns None)."""
        if self.render_mode is None:
            return None
        frame = self.core.render(0, self.config.render_scale)
        if self._viewer is None:
            return frame
        self._viewer.show(frame, self.metadata["render_fps"])
        return None

    def close(self):
        if self._viewer is not None:
            self._viewer.close()
        self.core.close()


class ShapeBallGoalEnv(ShapeBallEnv):
    """Single ball on a goal task (position, obstacle): goal-conditioned Dict observations."""

    def compute_reward(self, achieved_goal, desired_goal, info) -> np.ndarray | float:
        """Goal reward (see the task) minus ``off_surface_penalty`` where info says the ball was lost.

        Works on single transitions and on batches (leading dimensions; ``info`` a dict or an array
        of dicts), as HER relabelling needs."""
        reward = self.task.goal_reward(achieved_goal, desired_goal)  # type: ignore[attr-defined]  # a goal task's
        lost: float | np.ndarray
        if isinstance(info, dict):
            lost = float(info.get("ball_lost_now", False))
        else:
            lost = np.array([float(i.get("ball_lost_now", False)) for i in np.ravel(info)]).reshape(np.shape(reward))
        return reward - self.config.off_surface_penalty * lost
