"""The paper's five experiments (Sec. III-C, Figs. 4-6), defined once, and two ways to run them.

An :class:`Experiment` says which env runs it, its conditions (each a :class:`Group` of trials: every
trial's reset seed and options), how long a trial lasts (s) and how the paper's criteria
(``paper.CRITERIA``) follow from the recorded trials (:class:`Runs`). ``experiments(...)`` builds the
five; the runners record the same trials on any backend:

- :func:`run_batched`: every trial of an experiment at once on the analytic vector env with a batched
  policy (``paper.batched_paper_values``, the calibration's objective);
- :func:`run_with_harness`: one trial after another through the evaluation harness on any backend
  (``benchmarks/reproduce_paper.py``, which also draws the figures from the harness's trajectories).

Both hand :meth:`Experiment.values` the same arrays, so one trial gives one number whichever runner
recorded it. Trial ``i`` of a group is reset with ``seed = group.seeds[i]`` (consecutive seeds); the
seeds are the reproduction's: step speed ``k`` from ``seed + 100 k``, direction ``k`` from
``seed + 1000 + 100 k``, the other experiments from ``seed``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, cast

import numpy as np

from ..fields import direction
from . import metrics as M

SPEEDS = (2, 3, 4, 5, 6, 7, 8)
N_THETAS = (0, 1, 2, 3, 4)
PAPER_TRIALS = {"step": 6, "position": 10, "obstacle": 10, "limit_cycle": 4, "formation": 7}
STEP_S, GOAL_S, ORBIT_S = 4.0, 10.0, 90.0
START, GOAL = (2.0, 8.0), (8.0, 2.0)


@dataclass(frozen=True)
class Group:
    """Trials under one condition: ``seeds[i]`` and ``options[i]`` reset trial i; ``speed`` and
    ``n_theta`` name a step-response condition (None elsewhere)."""

    label: str
    seeds: tuple[int, ...]
    options: tuple[dict, ...]
    speed: float | None = None
    n_theta: int | None = None


@dataclass(frozen=True)
class Runs:
    """The recorded trials of one group: ``t`` (T+1,) s; ``positions`` and ``velocities``
    (T+1, K, n, 2) in pixel and pixel/s for K trials of n balls, as the controller sensed them (with
    camera-like sensing: the camera's samples, noise and velocity filter); ``lost`` (T+1, K) bool,
    cumulative (after a loss the positions and velocities stay at their last values);
    ``true_velocities`` like ``velocities``, the true ones (None: equal to ``velocities``)."""

    t: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    lost: np.ndarray
    true_velocities: np.ndarray | None = None


@dataclass(frozen=True)
class TaskFacts:
    """What the measures need to know about the task: obstacle positions (k, 2) pixel, the orbit's
    centre (pixel) and band (pixel), the formation's target side (pixel)."""

    obstacles: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    centre: tuple[float, float] | None = None
    r_inner: float | None = None
    r_outer: float | None = None
    target_side_px: float | None = None

    @classmethod
    def of(cls, task) -> TaskFacts:
        centre = getattr(task, "centre", None)
        return cls(
            obstacles=np.asarray(getattr(task, "obstacles", np.zeros((0, 2))), float).reshape(-1, 2),
            centre=None if centre is None else tuple(np.asarray(centre, float).reshape(-1)[:2]),
            r_inner=getattr(task, "r_inner", None),
            r_outer=getattr(task, "r_outer", None),
            target_side_px=getattr(task, "target_side_px", None),
        )


@dataclass(frozen=True)
class Experiment:
    """One of the paper's experiments: ``env_id`` (the task and ball count come with it), the
    ``groups`` of trials, each ``duration_s`` long, and ``measure(self, runs by label, task facts)``
    -> criterion values."""

    name: str
    env_id: str
    task: str
    balls: int
    duration_s: float
    groups: tuple[Group, ...]
    measure: Callable[[Experiment, Mapping[str, Runs], TaskFacts], dict[str, float]]

    def steps(self, control_period_s: float) -> int:
        """Control steps per trial."""
        return int(round(self.duration_s / control_period_s))

    def values(self, runs: Mapping[str, Runs], task: TaskFacts) -> dict[str, float]:
        """The criterion values (``paper.CRITERIA`` names, plus diagnostics) of the recorded ``runs``."""
        return self.measure(self, runs, task)


# -- measures --------------------------------------------------------------------------------------
def censored_median(xs, limit: float) -> float:
    """Median with never-reached (nan) entries counted as ``limit``."""
    return float(np.median(np.where(np.isfinite(xs), xs, limit)))


def held(positions: np.ndarray, goal, radius: float = 0.5, hold: float = 1.0) -> bool:
    """Reached ``radius`` of the goal and never left ``hold`` afterwards."""
    d = M.distance_to_goal(positions, np.asarray(goal, float))
    k = np.flatnonzero(d < radius)
    return bool(len(k) and d[k[0] :].max() <= hold)


def time_in_band_alive(positions, lost, centre, r_inner, r_outer) -> float:
    """Fraction of the trial in the band, the time after a loss counted outside."""
    r = M.orbit_radius(positions, centre)
    return float(np.mean((r >= r_inner) & (r <= r_outer) & ~np.asarray(lost)))


def _measure_step(exp: Experiment, runs: Mapping[str, Runs], task: TaskFacts) -> dict[str, float]:
    values: dict[str, float] = {}
    errors = []
    for g in exp.groups:
        assert g.speed is not None and g.n_theta is not None  # a step-response condition
        r, e = runs[g.label], direction(g.n_theta)
        trials = range(r.positions.shape[1])
        if g.label.startswith("speed"):
            true = r.velocities if r.true_velocities is None else r.true_velocities
            for tag, vel in (("", r.velocities), ("true_", true)):  # as sensed (the paper's camera), true
                rises = [M.rise_time(r.t, M.speed_along(vel[:, w, 0], e), g.speed) for w in trials]
                values[f"rise_time_{tag}v{g.speed:g}"] = censored_median(rises, STEP_S)
                values[f"peak_ratio_{tag}v{g.speed:g}"] = float(
                    np.median([M.speed_along(vel[:, w, 0][~r.lost[:, w]], e).max() / g.speed for w in trials])
                )
        else:
            paths = [r.positions[:, w, 0][~r.lost[:, w]] for w in trials]
            errors.append(abs(M.direction_error_deg(paths, e)))
    if errors:
        values["direction_error_deg"] = float(max(errors))
    return values


def _measure_goal(exp: Experiment, runs: Mapping[str, Runs], task: TaskFacts) -> dict[str, float]:
    (r,) = runs.values()
    goal = np.array(GOAL)
    paths = [r.positions[:, w, 0] for w in range(r.positions.shape[1])]
    alive = ~r.lost[-1]
    values = {
        f"{exp.name}_reached": float(
            np.mean([np.isfinite(M.time_to_goal(r.t, p, goal)) and a for p, a in zip(paths, alive)])
        )
    }
    if exp.name == "position":
        values["position_held"] = float(np.mean([held(p, goal) and a for p, a in zip(paths, alive)]))
        values["position_spread_px"] = M.path_spread([M.path_until(p, goal) for p in paths])
    else:
        values["obstacle_clearance"] = float(np.mean([M.min_clearance(p, task.obstacles) >= 1.0 for p in paths]))
    return values


def _measure_limit_cycle(exp: Experiment, runs: Mapping[str, Runs], task: TaskFacts) -> dict[str, float]:
    (r,) = runs.values()
    k = r.positions.shape[1]
    in_band = [
        time_in_band_alive(r.positions[:, w, 0], r.lost[:, w], task.centre, task.r_inner, task.r_outer)
        for w in range(k)
    ]
    orbits = sum(abs(M.orbits_completed(r.positions[:, w, 0], task.centre)) for w in range(k))
    return {
        "limit_cycle_in_band": float(np.mean(in_band)),
        # the paper's 20 orbits are over 4 trials of 90 s: scale shorter or fewer trials to that
        "limit_cycle_orbits": float(orbits * (ORBIT_S / exp.duration_s) * (PAPER_TRIALS["limit_cycle"] / k)),
    }


def _measure_formation(exp: Experiment, runs: Mapping[str, Runs], task: TaskFacts) -> dict[str, float]:
    (r,) = runs.values()
    assert task.target_side_px is not None  # a formation task
    times = [
        M.time_to_formation(r.t, r.positions[:, w], task.target_side_px) if not r.lost[-1, w] else math.nan
        for w in range(r.positions.shape[1])
    ]
    return {"formation_time_s": censored_median(times, GOAL_S)}


# -- the five experiments --------------------------------------------------------------------------
def position_start_options(seed: int, trials: int, jitter_px: float = 0.1) -> list[dict]:
    """The position trials' reset options: start (2, 8) jittered by +- ``jitter_px`` (the paper's
    "minor variations in initial ball position"), goal (8, 2)."""
    rng = np.random.default_rng(seed)
    starts = np.array(START) + rng.uniform(-jitter_px, jitter_px, (trials, 2))
    return [{"start": [s.tolist()], "goal": [list(GOAL)]} for s in starts]


def _group(label: str, first_seed: int, options: Sequence[dict], **kw: Any) -> Group:
    return Group(label, tuple(first_seed + i for i in range(len(options))), tuple(options), **kw)


def experiments(
    seed: int = 0,
    trials: Mapping[str, int] | None = None,
    *,
    speeds: Sequence[float] = SPEEDS,
    n_thetas: Sequence[int] = N_THETAS,
    goal_s: float = GOAL_S,
    orbit_s: float = ORBIT_S,
    formation_s: float = GOAL_S,
    start_jitter_px: float = 0.1,
) -> dict[str, Experiment]:
    """The five experiments by name (``step``, ``position``, ``obstacle``, ``limit_cycle``,
    ``formation``) with the paper's trial counts (``trials`` overrides some), trial lengths in s."""
    tr = {**PAPER_TRIALS, **(trials or {})}
    k = tr["step"]
    step_groups = [
        _group(f"speed v={v:g}", seed + 100 * i, [{"speed": v, "n_theta": 0}] * k, speed=v, n_theta=0)
        for i, v in enumerate(speeds)
    ] + [
        _group(f"direction n_theta={n}", seed + 1000 + 100 * i, [{"speed": 4, "n_theta": n}] * k, speed=4, n_theta=n)
        for i, n in enumerate(n_thetas)
    ]
    goal_groups = {
        name: (_group(name, seed, position_start_options(seed, tr[name], start_jitter_px)),)
        for name in ("position", "obstacle")
    }
    return {
        "step": Experiment(
            "step", "ShapeBallVelocityField-v2", "velocity_field", 1, STEP_S, tuple(step_groups), _measure_step
        ),
        "position": Experiment(
            "position", "ShapeBall-v2", "position", 1, goal_s, goal_groups["position"], _measure_goal
        ),
        "obstacle": Experiment(
            "obstacle", "ShapeBallObstacle-v2", "obstacle", 1, goal_s, goal_groups["obstacle"], _measure_goal
        ),
        "limit_cycle": Experiment(
            "limit_cycle",
            "ShapeBallLimitCycle-v2",
            "limit_cycle",
            1,
            orbit_s,
            (_group("limit_cycle", seed, [{}] * tr["limit_cycle"]),),
            _measure_limit_cycle,
        ),
        "formation": Experiment(
            "formation",
            "ShapeBallFormation-v2",
            "formation",
            3,
            formation_s,
            (_group("formation", seed, [{}] * tr["formation"]),),
            _measure_formation,
        ),
    }


# -- runners ---------------------------------------------------------------------------------------
def run_batched(exp: Experiment, config: Mapping[str, Any], make_policy) -> tuple[dict[str, Runs], TaskFacts]:
    """Every trial of ``exp`` at once: one analytic vector env of all its trials (world = trial), reset
    group by group with each trial's seed and options, stepped ``exp.steps`` times by
    ``make_policy(env)`` (a batched policy with ``predict``)."""
    from ..envs.vector import BatchVectorEnv, MultiBallVectorEnv, ShapeBallVectorEnv

    cfg = {**config, "backend": "analytic"}
    n = sum(len(g.seeds) for g in exp.groups)
    env: BatchVectorEnv
    if exp.balls > 1:
        env = MultiBallVectorEnv(n, exp.task, exp.balls, cfg)
    else:
        env = ShapeBallVectorEnv(n, exp.task, cfg)
    try:
        seeds: list[int | None] = [s for g in exp.groups for s in g.seeds]
        obs, _ = env.reset(seed=seeds)
        start = 0
        for g in exp.groups:
            for i, options in enumerate(g.options):
                mask = np.zeros(n, bool)
                mask[start + i] = True
                obs, _ = env.reset(seed=seeds, options={**options, "reset_mask": mask})
            start += len(g.seeds)
        steps = exp.steps(env.unwrapped.dcfg.control_period_s)
        t, pos, vel, lost, true = _rollout(env, make_policy(env), obs, steps, exp.balls)
        task = TaskFacts.of(env.unwrapped.task)
    finally:
        env.close()
    runs, start = {}, 0
    for g in exp.groups:
        w = slice(start, start + len(g.seeds))
        runs[g.label] = Runs(t, pos[:, w], vel[:, w], lost[:, w], true[:, w])
        start += len(g.seeds)
    return runs, task


def _rollout(env, policy, obs, steps: int, balls: int):
    """Step every world ``steps`` times; (t (T+1,), positions (T+1, N, balls, 2), sensed velocities,
    lost (T+1, N), true velocities)."""
    batch = env.unwrapped.core.display
    s = batch.state()
    pos, vel = [s.positions[:, :balls].copy()], [s.velocities[:, :balls].copy()]
    true = [batch.true_state()[1][:, :balls].copy()]
    gone = np.zeros(env.num_envs, bool)
    lost = [gone.copy()]
    for _ in range(steps):
        # a ball far off the surface can overflow the batched APF's Gaussian into 0 * inf (NaN); such
        # a world is lost already: command it flat
        heights = np.nan_to_num(policy.predict(obs)[0], nan=0.0)
        obs, _, term, _, info = env.step(heights)
        s = batch.state()
        # lost as the env sees it (the sensed state, as the harness records it), before any autoreset
        gone |= term | np.asarray(info["balls_lost"])[:, :balls].any(1)
        pos.append(np.where(gone[:, None, None], pos[-1], s.positions[:, :balls]))
        vel.append(np.where(gone[:, None, None], vel[-1], s.velocities[:, :balls]))
        true.append(np.where(gone[:, None, None], true[-1], batch.true_state()[1][:, :balls]))
        lost.append(gone.copy())
    t = np.arange(steps + 1) * env.unwrapped.dcfg.control_period_s
    return t, np.stack(pos), np.stack(vel), np.stack(lost), np.stack(true)


def run_with_harness(
    exp: Experiment, policy: Any = "apf", env_kwargs: Mapping[str, Any] | None = None
) -> tuple[dict[str, Runs], TaskFacts, dict]:
    """Every trial of ``exp`` through ``evaluation.evaluate`` (``gym.make(exp.env_id, **env_kwargs)``,
    any backend); also returns the harness's ``EvaluationResult`` of each group (its rows and
    trajectories, for tables and figures)."""
    import gymnasium as gym

    from ..envs.env_config import env_config
    from .harness import evaluate

    kwargs = dict(env_kwargs or {})
    period = env_config(kwargs.get("config")).display_config().control_period_s
    steps = exp.steps(period)
    results, runs = {}, {}
    env = gym.make(exp.env_id, **{"max_episode_steps": steps, **kwargs})
    try:
        for g in exp.groups:
            r = evaluate(
                policy, env, len(g.seeds), seed=g.seeds[0], options=list(g.options), max_steps=steps, progress=False
            )
            (trajs,) = r.trajectories.values()
            runs[g.label] = runs_of(trajs, steps, exp.balls, period)
            results[g.label] = r
        task = TaskFacts.of(cast(Any, env.unwrapped).task)
    finally:
        env.close()
    return runs, task, results


def runs_of(trajectories, steps: int, balls: int, control_period_s: float) -> Runs:
    """Harness trajectories as :class:`Runs` of ``steps`` steps, as ``run_batched`` records them: sample
    k at k control periods (when the policy saw it; a camera's timestamp lags that by its latency);
    from the step a ball is lost on (the episode ends there) the trial keeps its last state on the
    surface, marked lost, to the end."""
    pos, vel, true_vel, lost = [], [], [], []
    for tr in trajectories:
        p, v = tr.agent_positions[: steps + 1, :balls], tr.agent_velocities[: steps + 1, :balls]
        true = getattr(tr, "true_velocities", None)
        tv = v if true is None else true[: steps + 1, :balls]
        gone = np.zeros(steps + 1, bool)
        gone[: len(p)] = np.asarray(tr.lost, bool)[: steps + 1].any(axis=1)
        gone[len(p) :] = True
        gone = np.maximum.accumulate(gone)
        keep = len(p) if not gone.any() else max(int(np.argmax(gone)), 1)
        pos.append(np.concatenate([p[:keep], np.repeat(p[keep - 1 : keep], steps + 1 - keep, 0)]))
        vel.append(np.concatenate([v[:keep], np.repeat(v[keep - 1 : keep], steps + 1 - keep, 0)]))
        true_vel.append(np.concatenate([tv[:keep], np.repeat(tv[keep - 1 : keep], steps + 1 - keep, 0)]))
        lost.append(gone)
    t = np.arange(steps + 1) * control_period_s
    return Runs(t, np.stack(pos, 1), np.stack(vel, 1), np.stack(lost, 1), np.stack(true_vel, 1))
