"""PettingZoo env: every controlled ball is an agent (``ball_0``, ``ball_1``, ...), each with a colour.

``parallel_env(task, n_balls, config, render_mode, display, max_cycles, reward_mix, ...)`` builds the
ParallelEnv; ``env(...)`` the AEC version (``pettingzoo.utils.parallel_to_aec``, order-enforcing).

Actions: each live agent proposes ``Box(0, max_height_mm, (rows, cols), float32)`` heights in mm.
The display gets the element-wise maximum of the proposals (Eq. 23), clipped to [0, max_height_mm],
and the physics advances **once** per step (one control period). A missing action for a live agent,
an action for an unknown or finished agent, a non-dict, or a malformed proposal (shape, NaN, inf)
raises ``ValueError`` naming the agent. ``infos[agent]["action_clipped"]`` counts its clipped entries.

Observation of agent i (float32 vector): its ball's position (pixel) and velocity (pixel/s), its
goal (goal tasks) or desired velocity (field tasks), the other controlled balls' positions and
velocities in index order, the static obstacles' positions, the actual heights (mm, row-major) if
``observe_heights``. ``state()`` is the global vector of ``MultiBallEnv`` (all balls, all goals,
obstacles, heights) in ``state_space``.

Rewards: r_i = (1 - reward_mix) * own_i + reward_mix * mean_j own_j over the agents live at the
step, where own_i is the task's reward for ball i minus ``ball_collision_penalty`` while closer than
``ball_clearance_px`` to another ball, minus ``off_surface_penalty`` when lost (failure tasks).
``reward_mix`` = 0: individual rewards; 1: fully shared.

A ball leaving the surface terminates **its agent** (removed from ``agents``); the others go on.
With ``lost_ball_ends_episode=True`` the first loss terminates every agent. All live agents are
truncated after ``max_cycles`` steps (the core's time limit) or when the display gives up
(hardware), on the same rule as every env (``batch_core``): an agent whose ball is lost on that
step is both terminated and truncated. Once every agent is done, ``step({})`` returns five empty
dicts and advances nothing (as PettingZoo's own parallel conversions do); any action is refused until
``reset()``. ``display`` plugs in any backend exactly as in ``MultiBallEnv``; ``render_mode`` and
``close()`` are as there (``"human"``: a pygame window; ``reset()`` after ``close()`` builds a new display).

``infos[agent]["episode_summary"]`` is the world's info dict (every ball's state, heights, goals, task
metrics; one object shared by all agents). It is not called ``episode``: Stable-Baselines3 reads
``info["episode"]`` as Monitor statistics (``r``, ``l``, ``t``).

SuperSuit's ``pettingzoo_env_to_vec_env_v1`` needs agents that never drop out alone: use
``lost_ball_ends_episode=True`` there, or wrap with ``black_death_v3`` (lost agents then see zero
observations and rewards until the episode ends). SuperSuit 3.11's ``black_death_v3`` tests
``terminations & truncations`` of the live agents, so unless the last ones are lost on the step the
time runs out it ends the episode on the empty step after the env's last one: one extra transition
with zero observations and rewards.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, cast

import numpy as np
from gymnasium import logger, spaces
from gymnasium.utils import seeding
from pettingzoo import ParallelEnv
from pettingzoo.utils import BaseWrapper, parallel_to_aec

from ..display import Display
from ..viewer import RENDER_MODES, make_viewer
from .batch_core import world_info
from .env_config import EnvConfig
from .episode import validate_heights
from .multi_ball import MultiBallCore, multi_ball_core


class ShapeBallParallelEnv(ParallelEnv):
    metadata = {"name": "shapeball_v2", "render_modes": RENDER_MODES, "render_fps": 26, "is_parallelizable": True}

    def __init__(
        self,
        task: str = "position",
        n_balls: int | None = None,
        config: EnvConfig | dict | None = None,
        render_mode: str | None = None,
        display: Display | None = None,
        max_cycles: int = 260,
        reward_mix: float = 0.0,
        lost_ball_ends_episode: bool = False,
        ball_clearance_px: float = 1.0,
        ball_collision_penalty: float = 1.0,
    ):
        if not 0.0 <= reward_mix <= 1.0:
            raise ValueError(f"reward_mix must be in [0, 1], got {reward_mix}")
        if int(max_cycles) < 1:
            raise ValueError(f"max_cycles must be >= 1, got {max_cycles}")
        self.render_mode, self.max_cycles = render_mode, int(max_cycles)
        self.reward_mix, self.lost_ball_ends_episode = float(reward_mix), bool(lost_ball_ends_episode)
        self._viewer = make_viewer(render_mode, f"shapeball: {task}")
        built = multi_ball_core(
            task, n_balls, config, display, ball_clearance_px, ball_collision_penalty, max_episode_steps=self.max_cycles
        )
        self.config, self.task = built.config, built.task
        self.core = cast(MultiBallCore, built.core)
        self.observation_spec = self.core.spec
        dcfg = self.core.cfg
        self.metadata = {**self.metadata, "render_fps": dcfg.control_hz}
        self.possible_agents = [f"ball_{i}" for i in range(self.core.n)]
        self.agents: list[str] = []
        self.agent_colours = dict(zip(self.possible_agents, self.core.colours))
        self._index = {a: i for i, a in enumerate(self.possible_agents)}
        obs_space = self.observation_spec.agent_space()
        self.observation_spaces = {
            a: obs_space if i == 0 else _copy_box(obs_space) for i, a in enumerate(self.possible_agents)
        }
        self.action_spaces = {
            a: spaces.Box(0.0, dcfg.max_height_mm, dcfg.shape, np.float32) for a in self.possible_agents
        }
        self.state_space = self.observation_spec.space()
        self._max_mm = float(dcfg.max_height_mm)
        self._rng: np.random.Generator | None = None
        self._episode_over = False  # every agent finished (an empty step() is answered, not refused)

    @property
    def display(self) -> Display:
        """The display the balls roll on (a new one after a reset that followed ``close()``)."""
        assert self.core.world is not None  # an env's core drives one world
        return self.core.world

    # -- spaces -----------------------------------------------------------------------------------
    def observation_space(self, agent: str) -> spaces.Box:
        return self.observation_spaces[self._check_agent(agent)]

    def action_space(self, agent: str) -> spaces.Box:
        return self.action_spaces[self._check_agent(agent)]

    def _check_agent(self, agent) -> str:
        if agent not in self._index:
            raise ValueError(f"unknown agent {agent!r}; agents are {self.possible_agents}")
        return agent

    # -- PettingZoo API -----------------------------------------------------------------------------
    def reset(self, seed: int | None = None, options: dict[str, Any] | None = None):
        """Start an episode. ``seed`` seeds the task's draws, the display and the agents' spaces;
        ``options`` go to the task (e.g. ``start``, ``goal`` arrays for all balls)."""
        self.core.reopen_if_closed()
        self.core.check_open()
        self.agents = []  # no live agents until this reset succeeds
        self._episode_over = False
        if seed is not None or self._rng is None:
            self._rng, _ = seeding.np_random(seed)
        if seed is not None:
            for i, a in enumerate(self.possible_agents):
                self.action_spaces[a].seed(seed + i)
                self.observation_spaces[a].seed(seed + i)
        self.core.seed_world(self._rng)
        self.core.reset([0], options)
        info = world_info(self.core.info(), 0)
        self.agents = list(self.possible_agents)
        zero = np.zeros(self.core.n)
        if self._viewer is not None:
            self.render()
        return self._observations(self.agents), self._infos(self.agents, info, zero, zero, {a: 0 for a in self.agents})

    def step(self, actions: Mapping[str, Any]):
        self.core.check_open()
        if not self.agents:
            if not self._episode_over:
                raise RuntimeError("no live agents: call reset() before step()")
            self._validate(actions)  # only an empty dict passes: every agent is finished
            return {}, {}, {}, {}, {}
        proposals, clipped = self._validate(actions)
        heights = np.max(np.stack(proposals), axis=0)  # Eq. (23); each proposal already clipped
        t = self.core.transition(heights[None], clipped=np.array([sum(clipped.values())]))
        own, lost, lost_now = t.rewards[0], t.lost[0], t.lost_now[0]
        info = world_info(t.info, 0)
        live = np.array([self._index[a] for a in self.agents])
        shared = float(own[live].mean())
        mixed = (1.0 - self.reward_mix) * own + self.reward_mix * shared
        end_all = self.lost_ball_ends_episode and bool(lost_now.any())
        terminations = {a: bool(lost[self._index[a]] or end_all) for a in self.agents}
        truncations = {a: bool(t.truncated[0]) for a in self.agents}  # max_cycles, or the display gave up
        rewards = {a: float(mixed[self._index[a]]) for a in self.agents}
        stepped = list(self.agents)
        obs = self._observations(stepped, t.observations)
        infos = self._infos(stepped, info, own, np.full(self.core.n, shared), clipped)
        self.agents = [a for a in stepped if not (terminations[a] or truncations[a])]
        self._episode_over = not self.agents
        if self._viewer is not None:
            self.render()
        return obs, rewards, terminations, truncations, infos

    def state(self) -> np.ndarray:
        """Global state for centralised training: ``MultiBallEnv``'s observation vector."""
        return self.core.global_vector()

    def render(self):
        """The top view (RGB uint8) for ``rgb_array``; shown in the window for ``human`` (returns None)."""
        if self.render_mode is None:
            logger.warn("render() called without a render_mode; pass render_mode='rgb_array' or 'human'")
            return None
        frame = self.core.render(0, self.config.render_scale)
        if self._viewer is None:
            return frame
        self._viewer.show(frame, float(self.core.cfg.control_hz))
        return None

    def close(self):
        if self._viewer is not None:
            self._viewer.close()
        self.core.close()

    # -- internals -----------------------------------------------------------------------------------
    def _validate(self, actions) -> tuple[list[np.ndarray], dict[str, int]]:
        if not isinstance(actions, Mapping):
            raise ValueError(
                f"actions must be a dict agent -> (rows, cols) heights in mm, got {type(actions).__name__}"
            )
        unknown = [a for a in actions if a not in self._index]
        if unknown:
            raise ValueError(f"actions for unknown agent(s) {unknown}; agents are {self.possible_agents}")
        finished = [a for a in actions if a not in self.agents]
        if finished:
            raise ValueError(f"actions for finished agent(s) {finished}; live agents are {self.agents}")
        missing = [a for a in self.agents if a not in actions]
        if missing:
            raise ValueError(f"missing action(s) for live agent(s) {missing}")
        proposals, clipped = [], {}
        for a in self.agents:
            h, n = self.validate_action(a, actions[a])
            proposals.append(h)
            clipped[a] = n
        return proposals, clipped

    def validate_action(self, agent: str, action) -> tuple[np.ndarray, int]:
        """(heights clipped to the range, clipped count) of one agent's proposal; ValueError naming it."""
        return validate_heights(action, self.action_spaces[agent].shape, self._max_mm, what=f"action of {agent}")

    def _observations(self, agents: list[str], batched=None) -> dict[str, np.ndarray]:
        """Each agent's vector (``ObservationSpec.agent_vectors``) of ``batched`` (the core's
        observations; None: the current ones)."""
        vecs = self.core.agent_vectors() if batched is None else self.core.spec.agent_vectors(batched)[0]
        return {a: vecs[self._index[a]] for a in agents}

    def _infos(self, agents, info, own, shared, clipped) -> dict[str, dict]:
        """Per agent: its colour, own and shared reward, lost flag, success, goal, clipped count;
        ``episode_summary`` is the world's info dict (one object shared by all agents)."""
        out = {}
        for a in agents:
            i = self._index[a]
            d = {
                "colour": self.agent_colours[a],
                "reward_own": float(own[i]),
                "reward_shared": float(shared[i]),
                "lost": bool(info["balls_lost"][i]),
                "clearance": float(info["ball_clearance"][i]),
                "action_clipped": clipped.get(a, 0),
                "episode_summary": info,
            }
            if "success_per_ball" in info:
                d["is_success"] = bool(info["success_per_ball"][i])
            if "goals" in info:
                d["goal"] = info["goals"][i]
            out[a] = d
        return out


def _copy_box(box: spaces.Box) -> spaces.Box:
    return spaces.Box(box.low.copy(), box.high.copy(), dtype=box.dtype)


def parallel_env(**kwargs) -> ShapeBallParallelEnv:
    """The ParallelEnv; keyword arguments as ``ShapeBallParallelEnv``."""
    return ShapeBallParallelEnv(**kwargs)


class _CheckedAEC(BaseWrapper):
    """The AEC form, rejecting a malformed action in the ``step`` that gives it (``parallel_to_aec``
    alone stores it and fails at the last agent's step, and on every step after until reset)."""

    def step(self, action) -> None:
        agent, base = self.agent_selection, self.unwrapped
        if action is not None and agent in base.agents:
            base.validate_action(agent, action)
        self.env.step(action)


def env(**kwargs):
    """The AEC env: ``parallel_to_aec(parallel_env(**kwargs))`` (order-enforcing wrapper included),
    validating each agent's action where it is given."""
    return _CheckedAEC(parallel_to_aec(parallel_env(**kwargs)))
