"""Run any number of policies on identical seeded episodes and score them (the library behind
``shapeball evaluate``).

Stable entry point::

    from shapeball_env.evaluation import evaluate
    result = evaluate(["apf", "runs/sac.zip", my_policy], "ShapeBall-v2", episodes=10, seed=0)
    result.summary["apf"]["time_to_goal"]      # mean over episodes
    result.save("out/")                        # results.md, results.csv, summary.csv, results.json, plots

Episode ``i`` of every policy is reset with ``seed + i`` and the same ``options``, so all policies
face the same starts, goals, fields and simulator noise. Same seeds give the same numbers.
"""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from ..tasks import task_class_of
from . import metrics as M
from .output import ResultWriter
from .policies import RandomPolicy, load_policy, policy_name
from .trajectory import Trajectory, _jsonable

OptionsSpec = Mapping[str, Any] | Sequence[Mapping[str, Any] | None] | Callable[[int], Mapping[str, Any] | None] | None


@dataclass
class EvaluationResult:
    """rows: one dict per (policy, episode) of scalar metrics; trajectories: policy -> episodes;
    bundle: policy -> metrics over all its episodes (path_spread, direction_error_deg of the mean
    trajectory, success_rate)."""

    env_id: str
    seed: int
    episodes: int
    rows: list[dict[str, Any]] = field(default_factory=list)
    trajectories: dict[str, list[Trajectory]] = field(default_factory=dict)
    bundle: dict[str, dict[str, float]] = field(default_factory=dict)
    planned: list[str] = field(default_factory=list)  # the policies asked for (an interrupted run has fewer)

    @property
    def policies(self) -> list[str]:
        return list(self.trajectories)

    def metric_info(self) -> dict[str, tuple[str, str]]:
        """Metric name -> (label, unit), from the task of the recorded episodes (``Task.metric_info``)."""
        first = next((ts[0] for ts in self.trajectories.values() if ts), None)
        return dict(task_class_of(first.task).metric_info) if first is not None else {}

    def metric_names(self) -> list[str]:
        names: list[str] = []
        for r in self.rows:
            names += [k for k in r if k not in ("policy", "episode", "seed") and k not in names]
        return names

    @property
    def summary(self) -> dict[str, dict[str, float]]:
        """policy -> metric -> mean over episodes (nan ignored), with ``<metric>_std``,
        ``<metric>_median`` and the bundle metrics."""
        out = {}
        for p in self.policies:
            rows = [r for r in self.rows if r["policy"] == p]
            s: dict[str, float] = {}
            for k in self.metric_names():
                vals = np.array([r.get(k, math.nan) for r in rows], float)
                ok = vals[np.isfinite(vals)]
                s[k] = float(ok.mean()) if len(ok) else math.nan
                s[k + "_std"] = float(ok.std()) if len(ok) else math.nan
                s[k + "_median"] = float(np.median(ok)) if len(ok) else math.nan
            s.update(self.bundle.get(p, {}))
            out[p] = s
        return out

    def table_markdown(self, metrics: Sequence[str] | None = None) -> str:
        """One row per policy: mean +- std over episodes of each metric, and the bundle metrics."""
        names = list(metrics) if metrics else self.metric_names()
        bundle_names = sorted({k for b in self.bundle.values() for k in b})
        head = ["policy"] + names + bundle_names
        lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        summ = self.summary
        for p in self.policies:
            s = summ[p]
            cells = (
                [p]
                + [f"{_fmt(s[k])} ± {_fmt(s[k + '_std'])}" for k in names]
                + [_fmt(s.get(k, math.nan)) for k in bundle_names]
            )
            lines.append("| " + " | ".join(cells) + " |")
        return "\n".join(lines)

    @property
    def complete(self) -> bool:
        """Every policy ran every episode (False for the partial result of an interrupted run)."""
        return all(len(self.trajectories.get(p, [])) == self.episodes for p in (self.planned or self.policies))

    def save(self, out_dir: str | Path, plots: bool = True, trajectories: bool = True, overwrite: bool = True) -> Path:
        """Write results.md, results.csv (per episode; nan = undefined), summary.csv, results.json
        (undefined as null), trajectories/*.npz and PNG plots into ``out_dir``, as a whole: a previous
        result set there is replaced entirely (refused unless ``overwrite``), a folder holding other
        files is refused (``output.ResultWriter``)."""
        return ResultWriter(out_dir, overwrite, trajectories).commit(self, plots)

    def write_files(self, out: Path, plots: bool = True) -> None:
        """The tables (and plots) into an existing folder ``out`` (no trajectories)."""
        names = self.metric_names()
        with open(out / "results.csv", "w", newline="") as f:
            w = csv.DictWriter(f, ["policy", "episode", "seed"] + names)
            w.writeheader()
            w.writerows(self.rows)
        summ = self.summary
        keys = sorted({k for s in summ.values() for k in s})
        with open(out / "summary.csv", "w", newline="") as f:
            sw = csv.writer(f)
            sw.writerow(["policy"] + keys)
            for p in self.policies:
                sw.writerow([p] + [summ[p].get(k, math.nan) for k in keys])
        (out / "results.json").write_text(
            json.dumps(
                _nan_to_none(
                    _jsonable(
                        {
                            "env_id": self.env_id,
                            "seed": self.seed,
                            "episodes": self.episodes,
                            "complete": self.complete,
                            "summary": summ,
                            "episodes_detail": self.rows,
                        }
                    )
                ),
                indent=1,
                allow_nan=False,
            )
        )
        md = [
            f"# Evaluation on {self.env_id}",
            "",
            f"{self.episodes} episode(s) per policy, seeds {self.seed}..{self.seed + self.episodes - 1}; "
            "mean ± std over episodes. Metric definitions: shapeball_env/evaluation/metrics.py.",
            "",
            self.table_markdown(),
            "",
        ]
        info = self.metric_info()
        bundle_names = sorted({k for b in self.bundle.values() for k in b})
        legend = [f"- `{k}`: {info[k][0]} ({info[k][1]})" for k in names + bundle_names if k in info]
        if legend:
            md += ["Columns:", "", *legend, ""]
        if not self.complete:
            md[2:2] = [f"**Interrupted**: {len(self.rows)} completed episode(s) kept.", ""]
        if plots and self.rows:
            from .plots import plot_result

            for png in plot_result(self, out):
                md.append(f"![{png.stem}]({png.name})")
        (out / "results.md").write_text("\n".join(md) + "\n")


class EvaluationInterrupted(KeyboardInterrupt):
    """Ctrl-C during ``evaluate``: ``result`` holds every episode completed before it."""

    def __init__(self, result: EvaluationResult):
        super().__init__(f"interrupted after {len(result.rows)} completed episode(s)")
        self.result = result


def evaluate(
    policies: Any,
    env: str | gym.Env | Callable[[], gym.Env],
    episodes: int = 10,
    seed: int = 0,
    *,
    options: OptionsSpec = None,
    env_kwargs: Mapping[str, Any] | None = None,
    max_steps: int | None = None,
    deterministic: bool = True,
    progress: bool = True,
    policy_kwargs: Mapping[str, Any] | None = None,
    names: Sequence[str] | None = None,
    on_episode: Callable[[str, int, Trajectory], None] | None = None,
) -> EvaluationResult:
    """Run each policy for ``episodes`` episodes; episode i uses ``reset(seed=seed + i, options=...)``.

    policies: one spec or a list/tuple of specs, or a dict name -> spec; a spec is anything
        ``load_policy`` takes ("apf", "random", "zero", "model.zip", "sac:model.zip", an object with
        ``predict``, a callable obs -> action).
    env: a registered id (``gym.make(id, **env_kwargs)``, one fresh env per policy), a factory
        ``() -> env``, or an env instance (used for every policy and not closed).
    options: reset options: one dict for every episode, a list (one per episode) or ``f(i)``.
    max_steps: stop an episode after this many steps (default: the env's own time limit).
    on_episode: called as ``on_episode(policy name, episode index, trajectory)`` after each episode
        (``output.ResultWriter.episode`` saves it at once).
    Returns an :class:`EvaluationResult`; Ctrl-C raises :class:`EvaluationInterrupted` carrying the
    episodes completed so far.
    """
    specs = _policy_specs(policies, names)
    env_id = env if isinstance(env, str) else getattr(getattr(env, "spec", None), "id", None) or type(env).__name__
    result = EvaluationResult(str(env_id), seed, episodes, planned=list(specs))
    bar = _progress(len(specs) * episodes, progress)
    try:
        for name, spec in specs.items():
            e, owned = _make_env(env, env_kwargs)
            try:
                policy = load_policy(spec, e, **dict(policy_kwargs or {}))
                trajs = result.trajectories.setdefault(name, [])
                for i in range(episodes):
                    opts = _options(options, i)
                    traj = record_episode(
                        e,
                        policy,
                        seed + i,
                        opts,
                        deterministic=deterministic,
                        max_steps=max_steps,
                        meta={"policy": name, "env_id": str(env_id), "episode": i},
                    )
                    trajs.append(traj)
                    result.rows.append({"policy": name, "episode": i, "seed": seed + i, **M.trajectory_metrics(traj)})
                    if on_episode is not None:
                        on_episode(name, i, traj)
                    if bar is not None:
                        bar.update(1)
            finally:
                if name in result.trajectories:
                    if result.trajectories[name]:
                        result.bundle[name] = bundle_metrics(result.trajectories[name])
                    else:
                        del result.trajectories[name]
                if owned:
                    e.close()
    except KeyboardInterrupt:
        raise EvaluationInterrupted(result) from None
    finally:
        if bar is not None:
            bar.close()
    return result


def record_episode(
    env: gym.Env,
    policy,
    seed: int,
    options: Mapping[str, Any] | None = None,
    *,
    deterministic: bool = True,
    max_steps: int | None = None,
    meta: Mapping[str, Any] | None = None,
    on_step: Callable[[Mapping[str, Any]], None] | None = None,
) -> Trajectory:
    """Run one episode of ``policy`` on ``env`` from ``reset(seed=seed, options=options)`` and record it.

    Before the episode a ``RandomPolicy`` is seeded with ``seed`` and a policy's ``reset()`` (if it has
    one, e.g. the APF's velocity filter) is called; ``predict`` gets ``episode_start=[True]`` on the
    first step. The episode ends on termination, truncation or after ``max_steps`` steps. ``on_step(info)``
    is called with the reset's info and then each step's (e.g. to feed a live view)."""
    if isinstance(policy, RandomPolicy):
        policy.seed(seed)
    if hasattr(policy, "reset") and callable(policy.reset):
        policy.reset()
    obs, info = env.reset(seed=seed, options=dict(options) if options else None)
    base: Any = env.unwrapped  # a shapeball env: its task, core and display
    task = base.task
    m = int(getattr(task, "n_agents", 1))
    rec = _Recorder(m)
    rec.add_state(info)
    if on_step is not None:
        on_step(info)
    state, start = None, np.ones((1,), dtype=bool)
    steps = 0
    while True:
        action, state = policy.predict(obs, state=state, episode_start=start, deterministic=deterministic)
        start = np.zeros((1,), dtype=bool)
        obs, reward, terminated, truncated, info = env.step(action)
        rec.add_step(action, base.core.commands[0], reward)
        rec.add_state(info)
        if on_step is not None:
            on_step(info)
        steps += 1
        if terminated or truncated or (max_steps is not None and steps >= max_steps):
            break
    cfg = base.display.config
    task_meta = task_metadata(task, {k: v[0] for k, v in base.core.episode.items()})
    full_meta = {
        **(meta or {}),
        "seed": seed,
        "options": options or {},
        "task": task_meta,
        "control_period_s": cfg.control_period_s,
        "rows": cfg.rows,
        "cols": cfg.cols,
        "max_height_mm": cfg.max_height_mm,
        "sensing": base.display.sensing_metadata(),
        "n_agents": m,
        "has_success": rec.has_success,
        "terminated": bool(terminated),
        "truncated": bool(truncated),
        "truncated_reason": str(info.get("truncated_reason") or ""),
    }
    return rec.finish(task, full_meta)


def task_metadata(task, episode: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """Name and the parameters of ``task`` and of its ``episode`` (one world's per-episode arrays)
    that its metrics need (JSON-able): the task's own ``metadata``."""
    if hasattr(task, "metadata"):
        return task.metadata(episode)
    return {"name": getattr(task, "name", type(task).__name__)}


def bundle_metrics(trajs: Sequence[Trajectory]) -> dict[str, float]:
    """Metrics over all episodes of one policy, from its task class (``Task.bundle_metrics``, looked
    up by the stored name): success_rate, and e.g. a bundle's path_spread or the field's mean
    direction error."""
    if not trajs:
        return {}
    return task_class_of(trajs[0].task).bundle_metrics(trajs, trajs[0].task)


class _Recorder:
    def __init__(self, m: int):
        self.m = m
        self.t: list = []
        self.pos: list = []
        self.vel: list = []
        self.true_vel: list = []
        self.vis: list = []
        self.h: list = []
        self.lost: list = []
        self.succ: list = []
        self.des: list = []
        self.actions: list = []
        self.commands: list = []
        self.rewards: list = []
        self.goals: np.ndarray | None = None
        self.has_success = False

    def add_state(self, info):
        pos = np.asarray(info["ball_positions"], float)
        self.t.append(float(info["time_s"]))
        self.pos.append(pos)
        self.vel.append(np.asarray(info["ball_velocities"], float))
        self.true_vel.append(np.asarray(info.get("true_ball_velocities", info["ball_velocities"]), float))
        self.vis.append(np.asarray(info.get("ball_visible", np.ones(len(pos), bool)), bool))
        self.h.append(np.asarray(info["heights"], float))
        self.lost.append(np.asarray(info.get("balls_lost", np.zeros(self.m, bool)), bool)[: self.m])
        succ = info.get("success_per_ball")
        self.has_success = self.has_success or succ is not None
        self.succ.append(np.asarray(succ, bool)[: self.m] if succ is not None else np.zeros(self.m, bool))
        des = info.get("desired_velocity")
        self.des.append(np.asarray(des, float).reshape(self.m, 2) if des is not None else np.full((self.m, 2), np.nan))
        if self.goals is None and info.get("goals") is not None:
            self.goals = np.asarray(info["goals"], float).reshape(-1, 2)

    def add_step(self, action, command, reward):
        self.actions.append(np.asarray(action, np.float32))
        self.commands.append(np.asarray(command, float))
        r = np.asarray(reward, float).ravel()
        self.rewards.append(np.broadcast_to(r if r.size == self.m else r.sum(), (self.m,)).copy())

    def finish(self, task, meta) -> Trajectory:
        obstacles = np.asarray(getattr(task, "obstacles", np.zeros((0, 2))), float).reshape(-1, 2)
        goals = self.goals if self.goals is not None else np.zeros((0, 2))
        meta["task"]["goals"] = goals.tolist()
        meta["task"]["obstacles"] = obstacles.tolist()

        def st(xs):
            return np.stack(xs) if xs else np.zeros((0,))

        return Trajectory(
            time_s=np.array(self.t),
            positions=st(self.pos),
            velocities=st(self.vel),
            visible=st(self.vis),
            heights_mm=st(self.h),
            actions=st(self.actions),
            commands_mm=st(self.commands),
            rewards=st(self.rewards),
            lost=st(self.lost),
            success=st(self.succ),
            desired_velocity=st(self.des),
            goals=goals,
            obstacles=obstacles,
            meta=meta,
            true_velocities=st(self.true_vel),
        )


def _policy_specs(policies, names) -> dict[str, Any]:
    if isinstance(policies, Mapping):
        return dict(policies)
    if isinstance(policies, (str, bytes)) or not isinstance(policies, (list, tuple)):
        policies = [policies]
    out: dict[str, Any] = {}
    for k, spec in enumerate(policies):
        name = names[k] if names else policy_name(spec)
        base, n = name, 2
        while name in out:
            name, n = f"{base}-{n}", n + 1
        out[name] = spec
    return out


def _make_env(env, env_kwargs):
    if isinstance(env, str):
        import shapeball_env  # noqa: F401  (registers the ids)

        return gym.make(env, **dict(env_kwargs or {})), True
    if isinstance(env, gym.Env):
        return env, False
    return env(), True


def _options(options: OptionsSpec, i: int):
    if options is None:
        return None
    if callable(options):
        return options(i)
    if isinstance(options, Mapping):
        return options
    return options[i]


def _progress(total: int, enabled: bool):
    if not enabled:
        return None
    from tqdm.auto import tqdm

    return tqdm(total=total, desc="episodes", unit="ep")


def _nan_to_none(x):
    """Undefined metrics (nan, e.g. a goal never reached) as JSON null."""
    if isinstance(x, dict):
        return {k: _nan_to_none(v) for k, v in x.items()}
    if isinstance(x, list):
        return [_nan_to_none(v) for v in x]
    return None if isinstance(x, float) and not math.isfinite(x) else x


def _fmt(x: float) -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "–"
    return f"{x:.3g}"
