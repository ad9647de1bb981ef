"""Native ``gymnasium.vector.VectorEnv``s of N worlds on the batched analytic backend.

``gym.make_vec(id, num_envs=N, vectorization_mode="vector_entry_point", config={...})``:
``ShapeBallVectorEnv`` for the single-ball ids, ``MultiBallVectorEnv`` for the multi-ball ids. Each
world has its env's spaces (``single_action_space``: ``Box(0, max_height_mm, (rows, cols))`` in mm;
``single_observation_space``: the single env's Box or Dict, or ``MultiBallEnv``'s global vector, same
layout and bounds; pixel, pixel/s, mm) and its rewards, termination (a ball off the surface) and loss
penalty. World i with seed s runs bit for bit as the env (``ShapeBallEnv``, ``ShapeBallGoalEnv``,
``MultiBallEnv``) on an ``AnalyticDisplay`` with seed s: ``reset(seed=s)`` seeds world i with s + i.

``render_mode="rgb_array"``: ``render()`` returns every world's top view (the single env's image).
Actions: (N, rows, cols) heights in mm; a wrong shape, NaN or inf raises ``ValueError`` naming
the worlds; values outside [0, max] are clipped (``info["action_clipped"]`` counts them per world).
Autoreset (Gymnasium 1.x, ``autoreset_mode``): ``"next_step"`` (default) returns a finished world's
last observation with terminated/truncated set, and resets it on the next ``step``, ignoring that
step's action (reward 0, not terminated, not truncated); ``"same_step"`` resets it at once and puts
its last observation and info in ``info["final_obs"]`` / ``info["final_info"]`` (masks
``"_final_obs"``, ``"_final_info"``). ``options={"reset_mask": mask}`` resets only some worlds (the
first reset must reset every world: a mask leaving out a world never reset raises ``ValueError``).
Truncation after ``max_episode_steps`` (the registered limit under ``make_vec``; the core counts
each world's steps): None (no limit) or a positive int; anything else (0, -1, "3", True) raises at
construction. Termination and truncation follow the one rule of ``batch_core`` (both True where a
ball is lost on the step the time runs out, as ``gym.make``'s ``TimeLimit`` reports it).

``backend`` (or ``config={"backend": ...}``; ``backends.BACKENDS``): ``"analytic"`` (the vector envs'
default; an ``AnalyticBatch``, N worlds as arrays) or ``"pybullet"``
(N PyBullet worlds stepped in turn through a ``DisplayList``: the reference physics for evaluation,
at the single env's speed per world, and about 34-42 MB of memory per world by preset: an N whose
estimate exceeds the available memory, or ``max_pybullet_worlds``, raises ``ValueError`` before any
world is built; ``world_memory``). Both are views on a ``BatchCore``: the same task functions,
observation spec (``observation_spec``, per world) and info as the single envs, which are views on a
core of one world. ``info``: the env's keys as arrays with a leading N (``ball_positions`` (N, n, 2), ``heights``
(N, rows, cols), ``time_s`` (N,), ``balls_lost`` (N, n), ``action_clipped``, ``is_success``, task
numbers, ...), each with its ``"_key"`` mask (all True).
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from .build import build_core
from .env_config import EnvConfig, env_config
from .multi_ball import default_n_balls


def autoreset(mode: str | AutoresetMode) -> AutoresetMode:
    """An ``AutoresetMode`` from itself, its value ("NextStep") or snake case ("next_step")."""
    if isinstance(mode, AutoresetMode):
        return mode
    modes = {m.value.lower(): m for m in AutoresetMode}
    key = str(mode).replace("_", "").lower()
    if key not in modes:
        raise ValueError(f"autoreset_mode must be one of {[m.value for m in AutoresetMode]}, got {mode!r}")
    return modes[key]


def episode_limit(max_episode_steps: Any) -> int | None:
    """``max_episode_steps`` checked: None (no truncation) or a positive int (control periods)."""
    if max_episode_steps is None:
        return None
    if isinstance(max_episode_steps, (bool, np.bool_)) or not isinstance(max_episode_steps, (int, np.integer)):
        raise TypeError(
            f"max_episode_steps must be a positive int (control periods) or None, got {max_episode_steps!r} "
            f"({type(max_episode_steps).__name__})"
        )
    if max_episode_steps < 1:
        raise ValueError(
            f"max_episode_steps must be a positive int (control periods) or None for no limit, got {max_episode_steps}"
        )
    return int(max_episode_steps)


def vector_config(config: EnvConfig | dict | None, backend: str | None) -> EnvConfig:
    """The env config a vector env runs: its backend is ``backend`` where given, else the one the
    config names (a dict with a ``"backend"`` key, or an ``EnvConfig``), else ``"analytic"`` (the
    vector envs' default); a config naming another backend than ``backend`` is a ValueError."""
    named = config.backend if isinstance(config, EnvConfig) else (config or {}).get("backend")
    if backend is not None and named is not None and named != backend:
        raise ValueError(
            f"backend={backend!r} but config names backend {named!r}: give one of them (or the same in both)"
        )
    cfg = env_config(config)
    return dataclasses.replace(cfg, backend=backend or named or "analytic")


class BatchVectorEnv(VectorEnv):
    """Seeding, resets, validation and autoreset over a ``BatchCore`` of N worlds.

    ``n_balls`` controlled balls of ``task``; ``multi``: the multi-ball env's layout and rewards (the
    global vector, the mean of the balls' rewards with collision penalties) rather than the
    single-ball env's."""

    metadata = {"render_modes": ["rgb_array"], "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(
        self,
        num_envs: int,
        task: str,
        *,
        n_balls: int = 1,
        multi: bool = False,
        config: EnvConfig | dict | None = None,
        max_episode_steps: int | None = None,
        analytic: dict | None = None,
        autoreset_mode: str | AutoresetMode = AutoresetMode.NEXT_STEP,
        render_mode: str | None = None,
        ball_clearance_px: float = 1.0,
        ball_collision_penalty: float = 1.0,
        backend: str | None = None,
        max_pybullet_worlds: int | None = None,
    ):
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.render_mode = render_mode
        if int(num_envs) < 1:
            raise ValueError(f"num_envs must be >= 1, got {num_envs}")
        self.num_envs = n = int(num_envs)
        self.autoreset_mode = autoreset(autoreset_mode)
        self.max_episode_steps = episode_limit(max_episode_steps)
        self.multi = multi
        built = build_core(
            task,
            n_balls,
            vector_config(config, backend),
            num_worlds=n,
            dict_goals=not multi,
            ball_clearance_px=ball_clearance_px if multi else None,
            ball_collision_penalty=ball_collision_penalty if multi else 0.0,
            max_episode_steps=self.max_episode_steps,
            analytic=analytic,
            max_pybullet_worlds=max_pybullet_worlds,
        )
        self.config, self.task, self.observation_spec, self.core = built.config, built.task, built.spec, built.core
        self.dcfg = dcfg = self.core.cfg
        self.metadata = {**self.metadata, "autoreset_mode": self.autoreset_mode, "render_fps": dcfg.control_hz}
        self.n_agents = n_balls
        self.single_observation_space = self.observation_spec.space()
        self.single_action_space = spaces.Box(0.0, dcfg.max_height_mm, dcfg.shape, np.float32)
        self.observation_space = batch_space(self.single_observation_space, n)
        self.action_space = batch_space(self.single_action_space, n)
        self._autoreset = np.zeros(n, dtype=bool)
        self._per_ball = np.zeros((n, n_balls))  # the last step's reward of each ball
        self._all_worlds = np.ones(n, dtype=bool)  # every info key's mask (read-only, shared)
        self._all_worlds.flags.writeable = False
        self._options: dict | None = None

    # -- Gymnasium API ---------------------------------------------------------------------------
    def reset(self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None):
        options = dict(options or {})
        mask = np.asarray(options.pop("reset_mask", np.ones(self.num_envs, dtype=bool)), dtype=bool)
        if mask.shape != (self.num_envs,):
            raise ValueError(f"options['reset_mask'] must have shape ({self.num_envs},), got {mask.shape}")
        seeds: list[int | None]
        if seed is None:
            seeds = [None] * self.num_envs
        elif isinstance(seed, (int, np.integer)):
            seeds = [int(seed) + i for i in range(self.num_envs)]
        else:
            seeds = list(seed)
            if len(seeds) != self.num_envs:
                raise ValueError(f"seed must be an int or {self.num_envs} seeds, got {len(seeds)}")
        never = np.flatnonzero(~mask & ~self.core.started)
        if len(never):
            raise ValueError(
                f"options['reset_mask'] leaves world(s) {never[:10].tolist()} out that have no episode (never "
                "reset, or their last reset failed): the first reset must reset every world (omit reset_mask, "
                "or set it True for them)"
            )
        worlds = np.flatnonzero(mask)
        new = [int(w) for w in worlds if seeds[w] is not None or not self.core.streams.keyed[w]]  # only where seeded
        self.core.seed(new, [seeding.np_random(seeds[w])[0] for w in new])
        self._options = options or None
        self._reset_worlds(worlds)
        self._autoreset[worlds] = False
        none = np.zeros((self.num_envs, self.n_agents), dtype=bool)
        return self.core.observations(), self._info(np.zeros(self.num_envs, dtype=np.int64), none)

    def step(self, actions):
        t = self.core.transition(actions)
        obs, n_clipped, newly_lost = t.observations, t.clipped.copy(), t.lost_now.copy()
        reward = self._rewards(t.rewards)
        terminated, truncated = t.terminated.copy(), t.truncated.copy()
        info = self._info(n_clipped, newly_lost, t.info)
        again = np.flatnonzero(self._autoreset)  # next-step autoreset: these worlds restart now
        if len(again):
            self._reset_worlds(again)
            reward[again], terminated[again], truncated[again] = 0.0, False, False
            obs = self.core.observations(again, into=obs)
            self._restarted(info, again)
        done = terminated | truncated
        if self.autoreset_mode == AutoresetMode.SAME_STEP and done.any():
            ended = np.flatnonzero(done)
            final_obs = np.empty(self.num_envs, dtype=object)
            for w in ended:
                final_obs[w] = self._world_obs(obs, w)
            final_info = {key: value.copy() if isinstance(value, np.ndarray) else value for key, value in info.items()}
            self._reset_worlds(ended)
            obs = self.core.observations(ended, into=obs)
            self._restarted(info, ended)
            info.update(final_obs=final_obs, _final_obs=done.copy(), final_info=final_info, _final_info=done.copy())
        elif self.autoreset_mode == AutoresetMode.NEXT_STEP:
            self._autoreset = done
        return obs, reward, terminated, truncated, info

    def render(self) -> tuple[np.ndarray, ...] | None:
        """With ``render_mode="rgb_array"``: every world's top view (the single env's image), as a tuple."""
        if self.render_mode != "rgb_array":
            return None
        self.core.check_ready()
        return tuple(self.core.render(w, self.config.render_scale) for w in range(self.num_envs))

    def close_extras(self, **kwargs):
        self.core.close()

    # -- internals -------------------------------------------------------------------------------
    def _reset_worlds(self, worlds: np.ndarray) -> None:
        if not len(worlds):
            return
        self.core.reset(worlds, self._options)
        self._per_ball[worlds] = 0.0

    def _rewards(self, per_ball: np.ndarray) -> np.ndarray:
        """The env's (N,) reward of the (N, n) per-ball rewards: the ball's, or their mean (multi)."""
        if not self.multi:
            return per_ball[:, 0]
        self._per_ball = per_ball
        return per_ball.mean(axis=1)

    def _info(
        self, n_clipped: np.ndarray, newly_lost: np.ndarray, info: dict[str, Any] | None = None
    ) -> dict[str, Any]:
        """The env's info: the core's (``info``, else the current one) with the clipped counts, the
        losses of this step, the balls' rewards (multi) and every key's mask."""
        info = self.core.info() if info is None else info
        info["action_clipped"] = np.asarray(n_clipped)
        if self.multi:
            info.update(balls_lost_now=newly_lost.copy(), reward_per_ball=self._per_ball.copy())
        else:
            info["ball_lost_now"] = newly_lost[:, 0].copy()
        for key in list(info):
            info["_" + key] = self._all_worlds
        return info

    def _restarted(self, info: dict[str, Any], worlds: np.ndarray) -> None:
        """``info``'s rows of ``worlds`` after their reset: their new episodes' entries, nothing clipped
        or lost in this step, a zero reward per ball."""
        for key, value in self.core.info(worlds).items():
            rows = info.get(key)
            if isinstance(rows, np.ndarray) and rows.shape[:1] == (self.num_envs,):
                rows[worlds] = value
            else:
                info[key] = value
        info["action_clipped"][worlds] = 0
        if self.multi:
            info["balls_lost_now"][worlds] = False
            info["reward_per_ball"][worlds] = 0.0
        else:
            info["ball_lost_now"][worlds] = False

    def _world_obs(self, obs, w: int | np.integer):
        return {k: v[w].copy() for k, v in obs.items()} if isinstance(obs, dict) else obs[w].copy()


class ShapeBallVectorEnv(BatchVectorEnv):
    """N worlds of ``ShapeBallEnv`` / ``ShapeBallGoalEnv`` (one ball, the task's static obstacles)."""

    def __init__(
        self,
        num_envs: int = 1,
        task: str = "position",
        config: EnvConfig | dict | None = None,
        max_episode_steps: int | None = None,
        analytic: dict | None = None,
        autoreset_mode: str | AutoresetMode = AutoresetMode.NEXT_STEP,
        render_mode: str | None = None,
        backend: str | None = None,
        max_pybullet_worlds: int | None = None,
    ):
        super().__init__(
            num_envs,
            task,
            config=config,
            max_episode_steps=max_episode_steps,
            analytic=analytic,
            autoreset_mode=autoreset_mode,
            render_mode=render_mode,
            backend=backend,
            max_pybullet_worlds=max_pybullet_worlds,
        )


class MultiBallVectorEnv(BatchVectorEnv):
    """N worlds of ``MultiBallEnv``: n controlled balls (then the task's static obstacles), one controller."""

    def __init__(
        self,
        num_envs: int = 1,
        task: str = "position",
        n_balls: int | None = None,
        config: EnvConfig | dict | None = None,
        max_episode_steps: int | None = None,
        analytic: dict | None = None,
        autoreset_mode: str | AutoresetMode = AutoresetMode.NEXT_STEP,
        render_mode: str | None = None,
        ball_clearance_px: float = 1.0,
        ball_collision_penalty: float = 1.0,
        backend: str | None = None,
        max_pybullet_worlds: int | None = None,
    ):
        m = default_n_balls(task, None) if n_balls is None else int(n_balls)
        if m < 1:
            raise ValueError(f"n_balls must be >= 1, got {n_balls}")
        super().__init__(
            num_envs,
            task,
            n_balls=m,
            multi=True,
            config=config,
            max_episode_steps=max_episode_steps,
            analytic=analytic,
            autoreset_mode=autoreset_mode,
            render_mode=render_mode,
            ball_clearance_px=ball_clearance_px,
            ball_collision_penalty=ball_collision_penalty,
            backend=backend,
            max_pybullet_worlds=max_pybullet_worlds,
        )
