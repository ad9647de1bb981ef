"""Score policies across a grid of physics variations: robustness to the display you will meet.

``physics_grid(policies, env_id, grid, episodes, seed)`` runs ``evaluate`` once per grid point (the
cartesian product of the values listed per parameter) with those physics values fixed, every policy
on the same seeded episodes at every point. Parameters are the names of ``config.RANDOMIZABLE`` with
their units in the names: display fields (``actuator_tau_s``, ``actuator_delay_s``,
``actuator_max_rate_mm_s``, ``gain_spread``, ``ball_mass_g``, ``skin_transition_px``), the
dissipation's ``rolling_resistance_mm`` and ``damping_per_s``, and the camera's ``latency_s``.
A point's values override the base config (``env_kwargs["config"]``: preset, physics, ...), its
domain randomisation included: a parameter the grid sets is taken out of ``display.randomization``
(the other ranges stay). ``point_physics`` gives the effective value of every parameter at a point
and the ranges still randomised; ``grid.json`` records both for each point.

A grid holds at most ``MAX_GRID_POINTS`` points unless ``max_points`` (``--max-grid-points``) says
more. ``on_point`` is called with each point as it completes (the CLI saves it at once, atomically,
as ``points/point_NNNNN.json``); ``done`` passes points completed by an earlier run, which are not run
again (``--resume``). Ctrl-C raises ``GridInterrupted`` carrying the points completed so far.

``GridResult.save(out)`` writes ``grid.md`` (per point and policy the mean of each headline metric),
``grid.csv`` (one row per point x policy with every metric mean), ``grid.json`` and ``grid.png`` (per
headline metric, each policy's mean against the grid points; a heat map per policy where the grid has
two parameters).
"""

from __future__ import annotations

import csv
import io
import itertools
import json
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..atomic_file import write_text_atomically
from ..config import RANDOMIZABLE, check_number
from ..envs.env_config import env_config
from .harness import evaluate

# The metrics a grid reports first, where the task has them (definitions: metrics.py).
HEADLINE = (
    "success",
    "time_to_goal",
    "settling_error",
    "steady_speed_ratio",
    "rise_time",
    "time_in_band",
    "orbits",
    "time_to_formation",
    "min_clearance",
    "balls_lost",
)
_DISSIPATION = ("rolling_resistance_mm", "damping_per_s")
MAX_GRID_POINTS = 1000
"""Largest grid run without ``max_points`` (``--max-grid-points``): each point runs every policy."""
POINTS_DIR = "points"


class GridInterrupted(KeyboardInterrupt):
    """Ctrl-C during ``physics_grid``: ``result`` holds every point completed before it."""

    def __init__(self, result: GridResult):
        super().__init__(f"interrupted after {len(result.points)} completed point(s)")
        self.result = result


def grid_size(grid: Mapping[str, Sequence[float]]) -> int:
    """Number of points (the product of the values listed per parameter)."""
    return math.prod(len(v) for v in grid.values())


def parse_grid(grid: Mapping[str, Sequence[float]], max_points: int = MAX_GRID_POINTS) -> dict[str, list[float]]:
    """``grid`` checked: known parameter names, a non-empty list of finite values in range for each,
    at most ``max_points`` points in all."""
    if not isinstance(grid, Mapping) or not grid:
        raise ValueError('physics grid must be a non-empty JSON object, e.g. {"damping_per_s": [0, 0.5, 1.5]}')
    out = {}
    for name, values in grid.items():
        if name not in RANDOMIZABLE:
            raise ValueError(f"physics grid: unknown parameter {name!r}; choose from {sorted(RANDOMIZABLE)}")
        if not isinstance(values, (list, tuple)) or not values:
            raise ValueError(f"physics grid: {name} must be a non-empty list of values, got {values!r}")
        lo, hi = RANDOMIZABLE[name]
        out[name] = [check_number(f"physics grid {name}", v, lo, hi) for v in values]
    n = grid_size(out)
    if n > max_points:
        shape = " x ".join(f"{len(v)} {k}" for k, v in out.items())
        raise ValueError(
            f"physics grid has {n} points ({shape}), more than the limit of {max_points}; "
            f"pass --max-grid-points {n} (max_points={n}) to run it anyway, or list fewer values"
        )
    return out


def point_config(base: Mapping[str, Any] | None, values: Mapping[str, float]) -> dict[str, Any]:
    """The env config dict of one grid point: ``base`` with ``values`` applied where each belongs; a
    parameter set here is no longer randomised (the grid's value wins over ``display.randomization``)."""
    cfg = json.loads(json.dumps(dict(base or {})))  # a deep copy of plain data
    display = cfg.setdefault("display", {})
    base_display = env_config(cfg).display_config()
    resolved = base_display.dissipation  # the base's own losses, kept where not varied
    ranges = base_display.randomization.as_dict()
    if ranges:  # the base's (or its physics preset's) ranges, less the parameters the grid fixes
        display["randomization"] = {n: r for n, r in ranges.items() if n not in values}
    for name, v in values.items():
        if name in _DISSIPATION:
            display["dissipation"] = {
                "rolling_resistance_mm": resolved.rolling_resistance_mm,
                "damping_per_s": resolved.damping_per_s,
                **(display.get("dissipation") if isinstance(display.get("dissipation"), dict) else {}),
                name: v,
            }
        elif name == "latency_s":
            cfg.setdefault("sensing", {})["latency_s"] = v
        else:
            display[name] = v
    return cfg


def point_physics(cfg: Mapping[str, Any] | None) -> dict[str, Any]:
    """What an env built from ``cfg`` runs with: ``{"values": every parameter of ``RANDOMIZABLE`` (its
    unit in its name), "randomized": {name: [low, high]} still drawn per episode}``."""
    c = env_config(json.loads(json.dumps(dict(cfg or {}))))
    d, sensing = c.display_config(), c.sensing_config()
    values = {}
    for name in RANDOMIZABLE:
        if name in _DISSIPATION:
            values[name] = getattr(d.dissipation, name)
        elif name == "latency_s":
            values[name] = sensing.latency_s
        else:
            values[name] = getattr(d, name)
    return {"values": {k: float(v) for k, v in values.items()}, "randomized": d.randomization.as_dict()}


@dataclass
class GridResult:
    """points: one dict of parameter values per grid point; summaries[k]: policy -> metric -> mean at
    point k; physics[k]: ``point_physics`` of point k's config; indices[k]: its place in the grid's
    cartesian product (points may be a part of the grid after Ctrl-C)."""

    env_id: str
    seed: int
    episodes: int
    grid: dict[str, list[float]]
    points: list[dict[str, float]] = field(default_factory=list)
    summaries: list[dict[str, dict[str, float]]] = field(default_factory=list)
    physics: list[dict[str, Any]] = field(default_factory=list)
    indices: list[int] = field(default_factory=list)
    run: dict[str, Any] = field(default_factory=dict)

    @property
    def complete(self) -> bool:
        return len(self.points) == grid_size(self.grid)

    def record(self, k: int) -> dict[str, Any]:
        """Point k as saved in ``grid.json`` and ``points/``."""
        return {
            "index": self.indices[k] if k < len(self.indices) else k,
            "values": self.points[k],
            "physics": self.physics[k] if k < len(self.physics) else None,
            "summary": _jsonable(self.summaries[k]),
        }

    @property
    def policies(self) -> list[str]:
        return list(self.summaries[0]) if self.summaries else []

    def headline(self) -> list[str]:
        present = {m for s in self.summaries for p in s.values() for m in p}
        return [m for m in HEADLINE if m in present]

    def table_markdown(self) -> str:
        names, metrics = list(self.grid), self.headline()
        head = names + ["policy"] + metrics
        lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        for point, summary in zip(self.points, self.summaries):
            for p in self.policies:
                cells = [f"{point[n]:g}" for n in names] + [p] + [_fmt(summary[p].get(m, math.nan)) for m in metrics]
                lines.append("| " + " | ".join(cells) + " |")
        return "\n".join(lines)

    def save(self, out_dir: str | Path, plots: bool = True) -> Path:
        """grid.csv, grid.json, grid.md (each written atomically) and, for a complete grid, grid.png."""
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        metrics = sorted({m for s in self.summaries for p in s.values() for m in p})
        buf = io.StringIO()
        w = csv.writer(buf)
        w.writerow(list(self.grid) + ["policy"] + metrics)
        for point, summary in zip(self.points, self.summaries):
            for p in self.policies:
                w.writerow([point[n] for n in self.grid] + [p] + [summary[p].get(m, math.nan) for m in metrics])
        write_text_atomically(out / "grid.csv", buf.getvalue())
        data = {
            "env_id": self.env_id,
            "seed": self.seed,
            "episodes": self.episodes,
            "grid": self.grid,
            "complete": self.complete,
            "run": self.run,
            "points": [self.record(k) for k in range(len(self.points))],
        }
        write_text_atomically(out / "grid.json", json.dumps(data, indent=1))
        total = grid_size(self.grid)
        part = "" if self.complete else f"**Interrupted: {len(self.points)} of {total} points completed.**\n\n"
        write_text_atomically(
            out / "grid.md",
            f"# {self.env_id}: policies across a physics grid\n\n{part}{self.episodes} episode(s) per point and "
            f"policy (seeds {self.seed}..{self.seed + self.episodes - 1}, the same at every point); means over "
            "episodes.\n\n" + self.table_markdown() + ("\n\n![grid](grid.png)\n" if plots and self.complete else "\n"),
        )
        if plots and self.complete:
            self.plot(out / "grid.png")
        return out

    def plot(self, path: Path) -> Path:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        metrics, names = self.headline(), list(self.grid)
        heat = len(names) == 2
        cols = len(self.policies) if heat else 1
        fig, axes = plt.subplots(len(metrics), cols, figsize=(4.2 * cols + 2, 2.8 * len(metrics)), squeeze=False)
        labels = [", ".join(f"{n}={pt[n]:g}" for n in names) for pt in self.points]
        for r, m in enumerate(metrics):
            if heat:  # one colour scale per metric, shared by the policies; the value in each cell
                a, b = (self.grid[n] for n in names)
                zs = {
                    p: np.array([s[p].get(m, math.nan) for s in self.summaries], float).reshape(len(a), len(b))
                    for p in self.policies
                }
                finite = np.concatenate([z[np.isfinite(z)] for z in zs.values()])
                lim = (finite.min(), finite.max()) if len(finite) else (0.0, 1.0)
                for c, (p, z) in enumerate(zs.items()):
                    ax = axes[r, c]
                    im = ax.imshow(z, origin="lower", aspect="auto", cmap="viridis", vmin=lim[0], vmax=lim[1])
                    for (i, j), v in np.ndenumerate(z):
                        ax.text(j, i, _fmt(v), ha="center", va="center", color="w", fontsize=8)
                    ax.set_xticks(range(len(b)), [f"{v:g}" for v in b])
                    ax.set_yticks(range(len(a)), [f"{v:g}" for v in a])
                    ax.set_xlabel(names[1]), ax.set_ylabel(names[0]), ax.set_title(f"{p}: {m}")
                    fig.colorbar(im, ax=ax)
            else:
                ax = axes[r, 0]
                for p in self.policies:
                    ax.plot(range(len(self.points)), [s[p].get(m, math.nan) for s in self.summaries], "o-", label=p)
                ax.set_xticks(range(len(labels)), labels, rotation=30, ha="right", fontsize=7)
                ax.set_ylabel(m), ax.legend(fontsize=7)
        fig.suptitle(f"{self.env_id} across the physics grid ({self.episodes} episodes per point)")
        fig.tight_layout()
        fig.savefig(path, dpi=90)
        plt.close(fig)
        return path


def physics_grid(
    policies: Any,
    env_id: str,
    grid: Mapping[str, Sequence[float]],
    episodes: int = 5,
    seed: int = 0,
    *,
    env_kwargs: Mapping[str, Any] | None = None,
    progress: bool = True,
    max_points: int = MAX_GRID_POINTS,
    on_point: Callable[[GridResult, int], object] | None = None,
    done: Mapping[int, Mapping[str, Any]] | None = None,
    run: Mapping[str, Any] | None = None,
    **evaluate_kwargs,
) -> GridResult:
    """Evaluate ``policies`` on ``env_id`` at every point of ``grid`` (see the module docstring).

    on_point(result, k) is called after point k of ``result`` completes; done maps grid indices to
    records (``GridResult.record``) of points already completed, which are taken as they are."""
    grid = parse_grid(grid, max_points)
    kwargs = dict(env_kwargs or {})
    base = kwargs.pop("config", None)
    result = GridResult(env_id, seed, episodes, grid, run=dict(run or {}))
    names = list(grid)
    try:
        for index, combo in enumerate(itertools.product(*(grid[n] for n in names))):
            values = dict(zip(names, combo))
            cfg = point_config(base, values)
            prior = (done or {}).get(index)
            if prior is not None and prior.get("values") != values:
                prior = None  # saved for another grid: run it
            if prior is not None:
                summary = prior["summary"]
                summary = {p: {m: math.nan if v is None else v for m, v in s.items()} for p, s in summary.items()}
            else:
                summary = evaluate(
                    policies,
                    env_id,
                    episodes,
                    seed,
                    env_kwargs={**kwargs, "config": cfg},
                    progress=progress,
                    **evaluate_kwargs,
                ).summary
            result.points.append(values)
            result.summaries.append(summary)
            result.physics.append(point_physics(cfg))
            result.indices.append(index)
            if on_point is not None and prior is None:
                on_point(result, len(result.points) - 1)
    except KeyboardInterrupt:
        raise GridInterrupted(result) from None
    return result


def save_point(out_dir: str | Path, result: GridResult, k: int) -> Path:
    """Write point k of ``result`` to ``out_dir/points/point_NNNNN.json`` (atomically)."""
    path = Path(out_dir) / POINTS_DIR / f"point_{result.indices[k]:05d}.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    write_text_atomically(path, json.dumps(result.record(k), indent=1))
    return path


def save_run(out_dir: str | Path, run: Mapping[str, Any]) -> Path:
    """Write what identifies a grid run (its arguments) to ``out_dir/points/run.json`` (atomically)."""
    path = Path(out_dir) / POINTS_DIR / "run.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    write_text_atomically(path, json.dumps(dict(run), indent=1))
    return path


def load_points(out_dir: str | Path) -> dict[int, dict[str, Any]]:
    """The point records saved in ``out_dir/points/`` by an earlier run, by grid index (an unreadable
    file is skipped: that point runs again)."""
    done = {}
    for path in sorted((Path(out_dir) / POINTS_DIR).glob("point_[0-9]*.json")):
        try:
            rec = json.loads(path.read_text())
            done[int(rec["index"])] = rec
        except (OSError, ValueError, KeyError, TypeError):
            continue
    return done


def _fmt(x: float) -> str:
    return "–" if not np.isfinite(x) else f"{x:.3g}"


def _jsonable(x):
    if isinstance(x, dict):
        return {k: _jsonable(v) for k, v in x.items()}
    return None if isinstance(x, float) and not math.isfinite(x) else x
