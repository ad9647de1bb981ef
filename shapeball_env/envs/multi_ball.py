"""Several controlled balls on one display: the centralised Gymnasium env and the core it shares
with the PettingZoo env (``envs/parallel.py``).

``MultiBallEnv(task, n_balls, config, render_mode, display, ...)``: one controller for every ball.
  Action: ``Box(0, max_height_mm, (rows, cols), float32)`` heights in mm, validated and clipped as in
  the single-ball env. Observation: the global state vector of ``ObservationSpec``
  (``env.observation_spec``, float32), in this order:
    for each ball i = 0..n-1: position x, y (pixel), velocity vx, vy (pixel/s);
    for each ball: its goal x, y (pixel; goal tasks) or its desired velocity (pixel/s; field tasks);
    static obstacle positions (pixel, 2 each);
    actual actuator heights (mm, rows*cols, row-major) if ``observe_heights``.
  Reward: the mean over balls of each ball's reward (task reward, minus ``ball_collision_penalty``
  for each step the ball is closer than ``ball_clearance_px`` to another controlled ball, minus
  ``off_surface_penalty`` on the step it is lost where the task counts a loss as failure).
  Termination: where a loss is a failure (position, obstacle, formation, limit cycle) the episode
  ends as soon as any ball leaves the surface; where leaving is the natural end (velocity field) it
  ends once every ball has left. Truncation: the registered ``TimeLimit`` (``gym.make``), or the
  display giving up (hardware); both may be True on one step (``batch_core``'s rule).
  ``info``: the world's info of ``BatchCore`` (all balls' positions, velocities, goals, heights,
  ``balls_lost``, task metrics, ``ball_clearance`` (n,) pixel) plus ``reward_per_ball`` (n,) and
  ``balls_lost_now`` (n,).

``render_mode``: ``"rgb_array"`` (``render()`` returns the top view) or ``"human"`` (a pygame window, the
``viewer`` extra, drawn at every reset and step in real time). ``close()`` frees the display (the
PyBullet client) and the window; a later ``reset()`` builds a new display where the env built its own.

``display``: any ``Display`` with the task's balls (n controlled balls, then the task's static
obstacles), e.g. a hardware backend; ``None`` builds the display of ``config.backend``. When a
display is given and ``n_balls`` is None, n is the display's number of non-static balls.
Both envs are views on a ``BatchCore`` of one world (``MultiBallCore``).
"""

from __future__ import annotations

from typing import Any, cast

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from ..display import Display
from ..tasks import task_class
from ..viewer import RENDER_MODES, make_viewer
from .batch_core import BatchCore, world_info
from .build import Built, build_core
from .env_config import EnvConfig

DEFAULT_N_BALLS = 2


def multi_ball_core(
    task: str,
    n_balls: int | None,
    config: EnvConfig | dict | None,
    display: Display | None,
    ball_clearance_px: float = 1.0,
    ball_collision_penalty: float = 1.0,
    max_episode_steps: int | None = None,
) -> Built:
    """``build_core`` for n controlled balls (default: ``default_n_balls``) sharing one surface: the
    global vector observation and the collision penalty (``max_episode_steps``: the core's time
    limit, the PettingZoo env's ``max_cycles``)."""
    if ball_clearance_px < 0 or ball_collision_penalty < 0:
        raise ValueError("ball_clearance_px and ball_collision_penalty must be >= 0")
    n = default_n_balls(task, display) if n_balls is None else int(n_balls)
    if n < 1:
        raise ValueError(f"n_balls must be >= 1, got {n_balls}")
    return build_core(
        task,
        n,
        config,
        display=display,
        dict_goals=False,
        ball_clearance_px=ball_clearance_px,
        ball_collision_penalty=ball_collision_penalty,
        max_episode_steps=max_episode_steps,
        core_class=MultiBallCore,
    )


def default_n_balls(task: str, display: Display | None) -> int:
    """Controlled balls when none is given: the display's non-static balls, the task's required
    count (3 for formation), else 2."""
    if display is not None:
        return sum(not b.static for b in display.balls)
    return getattr(task_class(task), "n_agents_required", DEFAULT_N_BALLS)


class MultiBallCore(BatchCore):
    """One world of n controlled balls, as the multi-ball Gymnasium env and the PettingZoo env share it
    (``multi_ball_core`` builds it)."""

    @property
    def colours(self) -> list[str]:
        """The controlled balls' colour names."""
        return [b.colour for b in self.display.balls[: self.n]]

    def global_vector(self) -> np.ndarray:
        """The world's global state vector (``ObservationSpec.build``)."""
        return cast(np.ndarray, self.observations())[0]  # several balls: a vector, never a Dict

    def agent_vectors(self) -> np.ndarray:
        """(n, agent size) every agent's vector (``ObservationSpec.agent_vectors``)."""
        return self.spec.agent_vectors(cast(np.ndarray, self.observations()))[0]


class MultiBallEnv(gym.Env):
    """Centralised control of several balls (see the module docstring for spaces and rewards)."""

    metadata = {"render_modes": RENDER_MODES, "render_fps": 26}
    action_space: spaces.Box  # the actuator heights (mm)

    def __init__(
        self,
        task: str = "position",
        n_balls: int | None = None,
        config: EnvConfig | dict | None = None,
        render_mode: str | None = None,
        display: Display | None = None,
        ball_clearance_px: float = 1.0,
        ball_collision_penalty: float = 1.0,
    ):
        self.render_mode = render_mode
        self._viewer = make_viewer(render_mode, f"shapeball: {task}")
        built = multi_ball_core(task, n_balls, config, display, ball_clearance_px, ball_collision_penalty)
        self.config, self.task = built.config, built.task
        self.core = cast(MultiBallCore, built.core)
        self.observation_spec = self.core.spec
        self.n_balls = self.core.n
        dcfg = self.core.cfg
        self.metadata = {**self.metadata, "render_fps": dcfg.control_hz}
        self.action_space = spaces.Box(0.0, dcfg.max_height_mm, dcfg.shape, np.float32)
        self.observation_space = self.observation_spec.space()

    @property
    def display(self) -> Display:
        """The display the balls roll on (a new one after a reset that followed ``close()``)."""
        assert self.core.world is not None  # an env's core drives one world
        return self.core.world

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        self.core.reopen_if_closed()
        self.core.check_open()
        super().reset(seed=seed)
        self.core.seed_world(self.np_random)
        self.core.reset([0], options)
        info = world_info(self.core.info(), 0)
        info["balls_lost_now"] = np.zeros(self.n_balls, dtype=bool)
        if self._viewer is not None:
            self.render()
        return self.core.global_vector(), info

    def step(self, action):
        t = self.core.transition(action, batched=False)
        rewards = t.rewards[0]
        info = world_info(t.info, 0)
        info["balls_lost_now"] = t.lost_now[0]
        info["reward_per_ball"] = rewards
        if self._viewer is not None:
            self.render()
        return (
            cast(np.ndarray, t.observations)[0],
            float(rewards.mean()),
            bool(t.terminated[0]),
            bool(t.truncated[0]),
            info,
        )

    def state(self) -> np.ndarray:
        """The global state vector (the observation)."""
        return self.core.global_vector()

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
        """Free the display (the PyBullet client) and the window; ``reset()`` builds a new display."""
        if self._viewer is not None:
            self._viewer.close()
        self.core.close()
