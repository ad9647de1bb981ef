"""The env logic, once: B worlds of one task on a ``BatchDisplay``.

Every env is a view on a ``BatchCore``: the single-ball, multi-ball and PettingZoo envs (and the
hardware envs, which are those envs on a ``HardwareDisplay``) on a batch of one, the vector envs on
N worlds. The core draws each world's episode from that world's generator (start positions, then
per-episode task parameters kept in arrays with a leading B, then the display seed), steps the
display, detects balls leaving the surface, scores the task (pure functions of the arrays), builds
the observations through the ``ObservationSpec`` and the ``info`` arrays. Balls are ordered agents
first, then the task's static obstacles. Positions in pixels, velocities in pixel/s, heights in mm.

``BatchCore.transition(actions)`` is the one step of every env: it validates the (B, rows, cols)
heights, steps the display and returns a ``Transition`` (observations, per-ball rewards,
terminated, truncated, losses, info; leading B). The envs only reshape it for their API.

The episode rule, the same in every env kind:

- terminated: the task's end. Where a loss is a failure (position, obstacle, formation, limit
  cycle) any ball off the surface ends the episode; where leaving is the natural end (velocity
  field) every ball must have left. (The PettingZoo env ends each agent on its own ball's loss.)
- truncated: the episode was cut, either by the time limit (``max_episode_steps`` control periods
  counted by the core since the world's reset; the Gymnasium envs get theirs from the registered
  ``TimeLimit``, which applies the same rule) or because the display gave up (a non-empty
  ``"truncated_reason"`` in its ``extra_info``, e.g. a ball lost from the camera's view on hardware).
- The two are independent, as Gymnasium allows: on a step where both hold, both are True
  (``TimeLimit`` does the same). A learner that bootstraps on truncation should test
  ``truncated and not terminated``, as Stable-Baselines3 does.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, cast

import numpy as np

from ..batch_display import BatchDisplay, BatchState, as_batch
from ..config import BALL_COLOURS
from ..display import Display, on_surface
from ..observation import ObservationSpec
from ..render import TopViewRenderer
from ..tasks import Task
from ..world_streams import WorldStreams
from .episode import validate_batch, validate_heights


@dataclass(frozen=True)
class Transition:
    """One step of every world (each array with a leading B): ``observations`` (the spec's arrays,
    or a Dict of them), ``rewards`` (B, n) of each ball, ``terminated`` and ``truncated`` (B,) (the
    module's rule), ``lost`` (B, n) balls off the surface so far and ``lost_now`` (B, n) in this
    step, ``clipped`` (B,) action entries clipped to the actuator range, and ``info`` (the core's
    info arrays with ``action_clipped``)."""

    observations: np.ndarray | dict[str, np.ndarray]
    rewards: np.ndarray
    terminated: np.ndarray
    truncated: np.ndarray
    lost: np.ndarray
    lost_now: np.ndarray
    clipped: np.ndarray
    info: dict[str, Any]


class BatchCore:
    """B worlds of ``task`` on ``display``; ``ball_clearance_px`` (several balls): each step a ball is
    closer than it to another controlled ball costs ``ball_collision_penalty`` (None: no such term);
    ``max_episode_steps``: control periods after which a world's episode is truncated (None: no
    limit here, as in the Gymnasium envs, which ``gym.make`` wraps in ``TimeLimit``)."""

    def __init__(
        self,
        display: BatchDisplay,
        task: Task,
        spec: ObservationSpec,
        off_surface_penalty: float,
        ball_clearance_px: float | None = None,
        ball_collision_penalty: float = 0.0,
        max_episode_steps: int | None = None,
    ):
        n_expected = task.n_agents + len(task.obstacles)
        if len(display.balls) != n_expected:
            raise ValueError(f"display has {len(display.balls)} balls, task needs {n_expected}")
        if ball_clearance_px is not None and (ball_clearance_px < 0 or ball_collision_penalty < 0):
            raise ValueError("ball_clearance_px and ball_collision_penalty must be >= 0")
        if max_episode_steps is not None and (isinstance(max_episode_steps, bool) or int(max_episode_steps) < 1):
            raise ValueError(f"max_episode_steps must be a positive int or None, got {max_episode_steps!r}")
        self.display, self.task, self.spec = display, task, spec
        self.cfg, self.num_worlds, self.n = display.config, display.num_worlds, task.n_agents
        self.penalty = off_surface_penalty
        self.clearance_px, self.collision_penalty = ball_clearance_px, ball_collision_penalty
        b = self.num_worlds
        self.episode = {k: np.zeros((b, *shape)) for k, shape in task.episode_shapes().items()}
        self.lost = np.zeros((b, self.n), dtype=bool)
        self.commands = np.zeros((b, *self.cfg.shape))  # the last validated heights (mm) each world got
        self.started = np.zeros(b, dtype=bool)
        self.steps = np.zeros(b, dtype=np.int64)  # control periods since each world's reset
        self.max_episode_steps = None if max_episode_steps is None else int(max_episode_steps)
        self.state: BatchState | None = None
        self._step_cache: dict[str, Any] = {}  # what one step's rewards, observations and info share
        self.closed = False
        self.world: Display | None = None  # the one world's Display, where the core drives one
        self._rebuild: Callable[[], Display] | None = None  # builds that world again after close()
        self._renderer: TopViewRenderer | None = None
        self.streams = WorldStreams(b)  # one random stream per world (``seed`` keys them)
        self._keyed_from: np.random.Generator | None = None  # the generator a one-world core was keyed from
        self._compiled = self._compile()

    # -- episodes ------------------------------------------------------------------------------
    def seed(self, worlds: Sequence[int] | np.ndarray, rngs: Sequence[np.random.Generator]) -> None:
        """Key the random streams of ``worlds`` from their generators (one each; ``world_streams``):
        where an env is seeded. Every later reset of a world draws from its stream."""
        self.streams.seed(worlds, rngs)

    def seed_world(self, rng: np.random.Generator) -> None:
        """A one-world env's ``seed``: key its stream from ``rng`` where it is a generator this core has
        not keyed from (the env was seeded, or its ``np_random`` replaced); else the stream goes on."""
        if rng is not self._keyed_from:
            self.seed([0], [rng])
            self._keyed_from = rng

    def reset(self, worlds: Sequence[int] | np.ndarray, options: Mapping | None) -> None:
        """New episodes in ``worlds`` (seeded), drawn for all of them at once (``Task.draw_batch``, each
        world from its own stream). Every world's draw (options included) is validated before any
        display is reset; a failed reset leaves those worlds not started (``step`` refuses until a
        reset succeeds)."""
        self.check_open()
        worlds = np.asarray(worlds, dtype=np.intp)
        if not len(worlds):
            return
        self.started[worlds] = False
        draw = self.streams.draw(worlds)
        starts, params = self.task.draw_batch(draw, options)
        seeds = draw.integers(2**31)  # each episode's display seed (gains, randomised physics, camera noise)
        k = len(worlds)
        obstacles = np.broadcast_to(self.task.obstacles, (k, *self.task.obstacles.shape))
        positions = np.concatenate([np.asarray(starts, dtype=float).reshape(k, self.n, 2), obstacles], axis=1)
        for key, values in self.episode.items():
            values[worlds] = params[key]
        self.state = self.display.reset(worlds, positions, seeds)
        self._step_cache.clear()
        self.lost[worlds] = False
        self.steps[worlds] = 0
        self.commands[worlds] = 0.0
        self.started[worlds] = True

    # -- the transition ------------------------------------------------------------------------
    def validate(self, actions: Any, batched: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """(heights (B, rows, cols) clipped to [0, max_height_mm] mm, clipped entries (B,)) of
        ``actions``: (B, rows, cols), or (rows, cols) for a core of one world with ``batched=False``
        (the single-world envs' action). ValueError on a wrong shape, NaN or inf (naming the worlds
        of a batch)."""
        max_mm = float(self.cfg.max_height_mm)
        if batched:
            return validate_batch(actions, (self.num_worlds, *self.cfg.shape), max_mm)
        if self.num_worlds != 1:
            raise ValueError(f"an unbatched action needs a core of one world, this one has {self.num_worlds}")
        heights, n_clipped = validate_heights(actions, self.cfg.shape, max_mm)
        return heights[None], np.array([n_clipped], dtype=np.int64)

    def transition(self, actions: Any, *, batched: bool = True, clipped: np.ndarray | None = None) -> Transition:
        """Validate ``actions`` (``validate``), run one control period of every world and return the
        ``Transition``. ``clipped`` (B,): entries the caller already clipped (the PettingZoo env's
        proposals), counted in ``action_clipped``. RuntimeError before a successful reset."""
        self.check_ready()
        fused = self._compiled_step(actions, batched)
        if fused is None:
            heights, n_clipped = self.validate(actions, batched)
            lost_now = self.step(heights)
            obs = self.observations()
            rewards = self.rewards(lost_now, obs)
        else:
            n_clipped, lost_now, obs, rewards = fused.n_clipped, fused.newly_lost, fused.observations, fused.rewards
        if clipped is not None:
            n_clipped = n_clipped + np.asarray(clipped, dtype=np.int64)
        info = self.info()
        info["action_clipped"] = n_clipped
        return Transition(
            observations=obs,
            rewards=rewards,
            terminated=self.terminated(),
            truncated=self.truncated(info),
            lost=self.lost.copy(),
            lost_now=lost_now,
            clipped=n_clipped,
            info=info,
        )

    def step(self, heights_mm: np.ndarray) -> np.ndarray:
        """Run one control period of every world with validated (B, rows, cols) heights; returns the
        balls lost in this step (B, n). ``transition`` is the envs' step (validation, rewards, ...)."""
        self.commands = np.array(heights_mm, dtype=float)
        self.state = self.display.step(self.commands)
        self.steps += 1
        self._step_cache.clear()
        on = on_surface(self.state.positions[:, : self.n], self.cfg.rows, self.cfg.cols)
        newly_lost = ~on & ~self.lost
        self.lost |= ~on
        return newly_lost

    def _compile(self):
        """The display's compiled transition for this core (``BatchDisplay.compiled_transition``), or None."""
        return self.display.compiled_transition(
            self.task, self.spec, self.penalty, self.clearance_px, self.collision_penalty
        )

    def _compiled_step(self, actions: Any, batched: bool):
        """``transition``'s validation, step, observations and rewards in the display's one compiled
        call, or None where there is none or ``actions`` has the wrong shape (``validate`` says why)."""
        if self._compiled is None:
            return None
        a = np.asarray(actions)
        if not batched:
            if self.num_worlds != 1:
                return None
            a = a[None]
        if a.shape != (self.num_worlds, *self.cfg.shape):
            return None
        if a.dtype != np.float64 or not a.flags.c_contiguous:  # one compiled signature (float32 actions cast)
            a = np.ascontiguousarray(a, dtype=np.float64)
        fused = self._compiled(a, self.episode, self.lost)
        if fused is None:  # a NaN or inf: nothing moved; validate raises the error naming the worlds
            self.validate(actions, batched)
            raise AssertionError("the compiled step refused actions that validate accepts")
        self.commands = fused.heights
        self.state = self.display.state()
        self.steps += 1
        self._step_cache = {"desired": fused.desired if self._compiled.has_desired else None, "heights": fused.actual}
        if self.task.reports_success:
            self._step_cache["success"] = fused.success
        if self.clearance_px is not None:
            self._step_cache["clearance"] = fused.clearance
        return fused

    def rebuilds_with(self, world: Display, rebuild: Callable[[], Display] | None) -> None:
        """The core drives ``world`` (its one world's ``Display``) and, after ``close()``,
        ``reopen_if_closed`` replaces it with ``rebuild()`` (None: a closed core stays closed, as one
        on a display it was given does)."""
        self.world, self._rebuild = world, rebuild

    @property
    def reopens(self) -> bool:
        """Whether a reset after ``close()`` builds a new world."""
        return self._rebuild is not None

    def reopen_if_closed(self) -> None:
        """After ``close()``, drive a new world like the one it built (a display it was given stays closed)."""
        if self.closed and self._rebuild is not None:
            world = self._rebuild()
            self.reopen(as_batch(world))
            self.world = world

    def check_open(self) -> None:
        if self.closed:
            raise RuntimeError("the env is closed; " + ("reset() opens it again" if self.reopens else "make a new one"))

    def check_ready(self, worlds=slice(None)) -> None:
        """RuntimeError unless an episode runs in every world (closed env, no successful reset yet)."""
        self.check_open()
        if self.state is None or not np.all(self.started[worlds]):
            raise RuntimeError("call reset() before step() (no reset yet, or the last reset failed)")

    def close(self) -> None:
        if not self.closed:
            self.closed = True
            self.state = None
            self.display.close()

    def reopen(self, display: BatchDisplay) -> None:
        """Drive ``display`` (new, with the closed one's config, balls and worlds) after ``close()``; every
        world waits for a reset."""
        old = (self.cfg, tuple(self.display.balls), self.num_worlds)
        if (display.config, tuple(display.balls), display.num_worlds) != old:
            raise ValueError("a reopened env needs a display with the same config, balls and number of worlds")
        self.display, self.closed, self.state = display, False, None
        self._compiled = self._compile()
        self.started[:] = False
        self._step_cache.clear()

    # -- state -------------------------------------------------------------------------------------
    @property
    def positions(self) -> np.ndarray:
        """(B, n, 2) controlled balls' positions (pixel)."""
        return cast(BatchState, self.state).positions[:, : self.n]

    @property
    def velocities(self) -> np.ndarray:
        """(B, n, 2) controlled balls' velocities (pixel/s)."""
        return cast(BatchState, self.state).velocities[:, : self.n]

    def _once(self, key: str, compute):
        """``compute()``, evaluated once per step or reset."""
        if key not in self._step_cache:
            self._step_cache[key] = compute()
        return self._step_cache[key]

    def heights_mm(self) -> np.ndarray:
        """Actual (B, rows, cols) actuator heights (mm) after the last step or reset."""
        return self._once("heights", self.display.heights_mm)

    def desired(self) -> np.ndarray | None:
        """The task's desired velocities (B, n, 2) pixel/s at the balls, or None."""
        return self._once("desired", lambda: self.task.desired_velocity(self.episode, self.positions))

    def clearance(self) -> np.ndarray:
        """(B, n) distance (pixel) from each ball to the nearest other controlled ball still on the
        surface (inf when there is none)."""
        return self._once("clearance", self._clearance)

    def _clearance(self) -> np.ndarray:
        pos, n = self.positions, self.n
        if n == 1:
            return np.full((self.num_worlds, 1), np.inf)
        d = np.linalg.norm(pos[:, :, None, :] - pos[:, None, :, :], axis=-1)
        off = self.lost
        d[np.eye(n, dtype=bool)[None] | off[:, None, :] | off[:, :, None]] = np.inf
        return d.min(axis=2)

    def observations(self, worlds: np.ndarray | None = None, into=None) -> np.ndarray | dict[str, np.ndarray]:
        """Every world's observation (``ObservationSpec.build``); with ``worlds``, only theirs written
        into the rows of ``into`` (a batch of observations, e.g. after resetting those worlds)."""
        w = slice(None) if worlds is None else worlds
        desired = self.desired() if self.spec.task_block == "desired" else None
        heights = self.heights_mm() if self.spec.observe_heights else None
        goals = self.episode.get("goals")
        obs = self.spec.build(
            self.positions[w],
            self.velocities[w],
            self.task.obstacles,
            None if goals is None else goals[w],
            None if desired is None else desired[w],
            None if heights is None else heights[w],
        )
        if worlds is None:
            return obs
        if isinstance(into, dict):
            for key, value in cast(dict, obs).items():
                into[key][worlds] = value
        else:
            into[worlds] = obs
        return into

    def rewards(self, newly_lost: np.ndarray, observations=None) -> np.ndarray:
        """(B, n) reward of each ball: the task's, minus the loss penalty where a loss is a failure,
        minus the collision penalty while too close to another ball. Goal tasks with Dict observations
        score the float32 goals of ``observations`` (as ``compute_reward`` does for HER)."""
        if self.spec.goal_dict and observations is not None:
            goal_task = cast(Any, self.task)  # goal_dict: a goal task, which has goal_reward
            reward = goal_task.goal_reward(observations["achieved_goal"], observations["desired_goal"])[:, None]
        else:
            reward = self.task.reward(self.episode, self.positions, self.velocities)
        reward = np.asarray(reward, dtype=np.float64)
        if self.task.lost_is_failure:
            reward = reward - self.penalty * newly_lost
        if self.clearance_px is not None:
            reward = reward - self.collision_penalty * (self.clearance() < self.clearance_px)
        return reward

    def terminated(self) -> np.ndarray:
        """(B,) the episode is over: any ball lost where a loss is a failure, else every ball."""
        return np.asarray(self.lost.any(axis=1) if self.task.lost_is_failure else self.lost.all(axis=1))

    def truncated(self, info: Mapping[str, Any]) -> np.ndarray:
        """(B,) the episode was cut: ``max_episode_steps`` reached, or the display gave up (a
        non-empty ``"truncated_reason"`` in ``info``); independent of ``terminated``."""
        if self.max_episode_steps is None:
            cut = np.zeros(self.num_worlds, dtype=bool)
        else:
            cut = self.steps >= self.max_episode_steps
        reasons = info.get("truncated_reason")
        if reasons is not None:
            cut = cut | np.array([bool(r) for r in np.asarray(reasons, dtype=object).reshape(-1)], dtype=bool)
        return cut

    def info(self, worlds: np.ndarray | None = None) -> dict[str, Any]:
        """The info arrays of every world (leading B), or of ``worlds`` only (leading len(worlds)): ball
        states, heights, time, losses, the task's success, goals or desired velocities (pixel/s) and
        metrics, the ball clearance (several balls) and the display's own entries."""
        w = slice(None) if worlds is None else np.asarray(worlds, dtype=np.intp)
        s, pos, vel, lost = cast(BatchState, self.state), self.positions[w], self.velocities[w], self.lost[w]
        episode = self.episode if worlds is None else {key: value[w] for key, value in self.episode.items()}
        info: dict[str, Any] = {
            "ball_positions": s.positions[w].copy(),
            "ball_velocities": s.velocities[w].copy(),
            "ball_visible": s.visible[w].copy(),
            "heights": self.heights_mm() if worlds is None else self.heights_mm()[w],  # a copy of the actuators
            "time_s": np.asarray(s.timestamps, dtype=float)[w].copy(),
            "balls_lost": lost.copy(),
        }
        if worlds is None:
            success = self._once("success", lambda: self.task.success(episode, pos, vel))
        else:
            success = self.task.success(episode, pos, vel)
        if success is not None:
            info["success_per_ball"] = success
            info["is_success"] = np.all(success & ~lost, axis=1)
        if "goals" in episode:
            info["goals"] = episode["goals"].copy()
        desired = self.desired()
        if desired is not None:
            info["desired_velocity"] = desired[w].copy()
        info.update(self.task.metrics(episode, pos, vel))
        if self.clearance_px is not None:
            info["ball_clearance"] = self.clearance()[w].copy()
        for key, value in self.display.extra_info().items():  # batched arrays per world; anything else as it is
            batched = isinstance(value, np.ndarray) and value.shape[:1] == (self.num_worlds,)
            info[key] = value[w].copy() if batched else value
        return info

    # -- images ------------------------------------------------------------------------------------
    def render(self, world: int, scale: int) -> np.ndarray:
        """Top view of one world (RGB uint8): surface heights, balls and what the task draws over them
        (``Task.overlay``: goals in their ball's colour, light rings such as a band)."""
        c = self.cfg
        if self._renderer is None:
            self._renderer = TopViewRenderer(c.rows, c.cols, c.max_height_mm, scale, c.skin_interpolation)
        colours = [BALL_COLOURS[spec.colour] for spec in self.display.balls]
        balls = list(zip(cast(BatchState, self.state).positions[world], colours))
        marks = self.task.overlay({k: v[world] for k, v in self.episode.items()})
        goals = list(zip(marks["goals"], colours))
        rings = [(centre, r, (235, 235, 235)) for centre, r in marks["rings"]]
        return self._renderer.render(self.heights_mm()[world], balls, goals, rings, c.ball_radius_px)


def core_of(env) -> BatchCore:
    """The ``BatchCore`` under a shapeball env (Gymnasium, PettingZoo or vector, wrapped or not); its
    ``cfg`` is the display config every backend shares, its ``task`` the task."""
    base = getattr(env, "unwrapped", env)
    while not hasattr(base, "core") and hasattr(base, "env"):  # PettingZoo's AEC wrappers
        base = base.env
    core = getattr(base, "core", None)
    if not isinstance(core, BatchCore):
        raise ValueError(f"{type(env).__name__} is not a shapeball env (it has no batch core)")
    return core


def world_info(info: Mapping[str, Any], world: int) -> dict[str, Any]:
    """One world's entries of batched ``info`` (numbers as Python scalars, arrays as arrays)."""
    out = {}
    for key, value in info.items():
        v = value[world]
        if isinstance(v, np.generic) or (isinstance(v, np.ndarray) and v.ndim == 0):
            v = v.item()
        out[key] = v
    return out
