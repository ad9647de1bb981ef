"""The analytic backend against PyBullet (the reference) on the paper's experiments, APF in the loop.

The same seeded episodes (the same starts, goals and fields) on both backends at the default preset
and physics, through the evaluation harness; per experiment the path distance between the two runs
of an episode (max and mean over its steps, pixel) and the experiment's own figure on each backend:

  position      the paper's run (2, 8) -> (8, 2) and 20 random ones, 10 s: time to goal (s)
  field         uniform field v = 2..8 pixel/s (n_theta = 0), 4 s: steady speed u_ss / v
  limit_cycle   20 s about (5, 5): time in the band 2.5-3.5 pixel
  obstacle      (2, 8) -> (8, 2) around the static ball at (5, 5): clearance (pixel), time to goal
  formation     three balls from three corners, Table II, 10 s: time to formation (s)

The targets: max path distance <= 0.15 pixel over a 10 s position episode, time to goal and
steady speed within 3 %.

    python benchmarks/validate_analytic.py

Writes benchmarks/results/analytic_validation.md and .json.
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path

import numpy as np

from shapeball_env.evaluation import evaluate

RESULTS = Path(__file__).parent / "results"
PAPER = {"start": [[2.0, 8.0]], "goal": [[8.0, 2.0]]}
SPEEDS = (2, 3, 4, 5, 6, 7, 8)


def runs(env_id: str, episodes: int, seed: int, options=None, policy: str = "apf", steps: int | None = None):
    """{backend: EvaluationResult} of the same episodes on PyBullet and on the analytic backend."""
    return {
        b: evaluate(
            policy,
            env_id,
            episodes,
            seed,
            options=options,
            env_kwargs={"config": {"backend": b}},
            max_steps=steps,
            progress=False,
        )
        for b in ("pybullet", "analytic")
    }


def path_distances(res) -> list[tuple[float, float]]:
    """Per episode (max, mean) distance between the two backends' ball paths over their common steps."""
    out, (policy,) = [], res["pybullet"].policies
    for a, b in zip(res["pybullet"].trajectories[policy], res["analytic"].trajectories[policy]):
        n = min(len(a.positions), len(b.positions))
        d = np.linalg.norm(a.positions[:n] - b.positions[:n], axis=-1)
        out.append((float(d.max()), float(d.mean())))
    return out


def metric(res, name: str, backend: str) -> list[float]:
    return [r.get(name, math.nan) for r in res[backend].rows]


def rel(a: float, b: float) -> float:
    return abs(b - a) / abs(a) if np.isfinite(a) and np.isfinite(b) and a else math.nan


def experiment(name: str, res, figure: str) -> dict:
    dist = path_distances(res)
    fa, fb = metric(res, figure, "pybullet"), metric(res, figure, "analytic")
    return {
        "experiment": name,
        "episodes": len(dist),
        "max_path_px": max(d[0] for d in dist),
        "mean_path_px": float(np.mean([d[1] for d in dist])),
        "worst_episode_max_px": [round(d[0], 4) for d in dist],
        "figure": figure,
        "pybullet": fa,
        "analytic": fb,
        "worst_relative_difference": max((rel(a, b) for a, b in zip(fa, fb)), default=math.nan),
    }


def main() -> None:
    t0 = time.perf_counter()
    rows = [
        experiment("position, paper's run", runs("ShapeBall-v0", 1, 0, PAPER), "time_to_goal"),
        experiment("position, 20 random runs", runs("ShapeBall-v0", 20, 100), "time_to_goal"),
    ]
    for v in SPEEDS:
        rows.append(
            experiment(
                f"uniform field v = {v}",
                runs("ShapeBallVelocityField-v0", 2, 10 * v, {"speed": float(v), "n_theta": 0}),
                "steady_speed_ratio",
            )
        )
    rows.append(experiment("limit cycle, 20 s", runs("ShapeBallLimitCycle-v0", 2, 0), "time_in_band"))
    rows.append(experiment("obstacle, paper's layout", runs("ShapeBallObstacle-v0", 1, 0, PAPER), "min_clearance"))
    rows.append(
        experiment("formation, Table II", runs("ShapeBallFormation-v0", 2, 0, policy="apf:table2"), "time_to_formation")
    )
    wall = time.perf_counter() - t0
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "analytic_validation.json").write_text(json.dumps({"wall_s": wall, "rows": rows}, indent=1))
    lines = [
        "# Analytic backend against PyBullet (default preset and physics, APF in the loop)",
        "",
        f"`python benchmarks/validate_analytic.py` ({wall:.0f} s). Same seeded episodes on both backends; path "
        "distance between the two runs of each episode over their common steps. Targets: max path "
        "distance <= 0.15 pixel over a 10 s position episode, time to goal and steady speed within 3 %.",
        "",
        "| experiment | episodes | max path distance (pixel) | mean (pixel) | figure | PyBullet | analytic "
        "| worst relative difference |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        fmt = ", ".join(_f(x) for x in r["pybullet"][:6]), ", ".join(_f(x) for x in r["analytic"][:6])
        more = " ..." if r["episodes"] > 6 else ""
        lines.append(
            f"| {r['experiment']} | {r['episodes']} | {r['max_path_px']:.3f} | {r['mean_path_px']:.3f} | {r['figure']} "
            f"| {fmt[0]}{more} | {fmt[1]}{more} | {_pct(r['worst_relative_difference'])} |"
        )
    (RESULTS / "analytic_validation.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


def _f(x: float) -> str:
    return "–" if not np.isfinite(x) else f"{x:.3g}"


def _pct(x: float) -> str:
    return "–" if not np.isfinite(x) else f"{100 * x:.1f} %"


if __name__ == "__main__":
    main()
