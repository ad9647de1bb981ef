"""Every backend against the converged PyBullet reference on the paper's experiments, APF in the loop.

The same seeded episodes (the same starts, goals and fields) on the reference (PyBullet at the rate and
skin where it converged, benchmarks/results/pybullet_convergence.md: 16 skin vertices per pixel,
8320 Hz), on PyBullet ``fast``, ``default`` and ``precise`` (and at 10 skin vertices per pixel, 2080 Hz)
and on the analytic backend (with and without its flight), default physics, through the evaluation
harness; per experiment and backend the path distance to the reference's run of each episode (max and
mean over its steps, pixel) and the experiment's own figure:

  position      the paper's run (2, 8) -> (8, 2) and 20 random ones, 10 s: time to goal (s)
  field         uniform field v = 2..8 pixel/s (n_theta = 0), 4 s: steady speed u_ss / v
  limit_cycle   20 s about (5, 5): time in the band 2.5-3.5 pixel
  obstacle      (2, 8) -> (8, 2) around the static ball at (5, 5): clearance (pixel), time to goal;
                the obstacle is on the straight line, where the symmetric field lets a ball stall
                (benchmarks/obstacle_ridge.py), so also from (2, 8.1), 0.1 pixel off it
  formation     three balls from three corners, Table II, 10 s: time to formation (s)

Target: every backend within 0.1 pixel of the reference on the paper's runs and the 20 random position
runs. Also the steps per second of each backend over all its runs (one process; the machine may be shared).

    python benchmarks/validate_analytic.py                  # resumable: runs cached per backend and experiment
    python benchmarks/validate_analytic.py --backends analytic "pybullet default"
    python benchmarks/validate_analytic.py --experiments obstacle formation   # those rows only

``--experiments`` takes names or their first words (``obstacle`` picks both obstacle runs); a subset
writes analytic_validation_<words>.md and .json beside the full table.

Writes benchmarks/results/analytic_validation.md and .json (the runs are cached in ``--cache``,
default runs/validate/).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np

from shapeball_env.envs.env_config import env_config
from shapeball_env.evaluation import evaluate

RESULTS = Path(__file__).parent / "results"
PAPER = {"start": [[2.0, 8.0]], "goal": [[8.0, 2.0]]}
SPEEDS = (2, 3, 4, 5, 6, 7, 8)
TARGET_PX = 0.1
REFERENCE = "reference"
BACKENDS: dict[str, dict] = {
    REFERENCE: {"backend": "pybullet", "display": {"physics_hz": 8320.0, "skin_vertices_per_pixel": 16}},
    "pybullet fast": {"backend": "pybullet", "preset": "fast"},
    "pybullet default": {"backend": "pybullet", "preset": "default"},
    "pybullet precise": {"backend": "pybullet", "preset": "precise"},
    "analytic": {"backend": "analytic"},
    "analytic, no flight": {"backend": "analytic", "analytic": {"flight": False}},
}
PAPER_RUN, RANDOM_RUNS, OBSTACLE = "position, paper's run", "position, 20 random runs", "obstacle, paper's layout"
OFF_LINE = "obstacle, 0.1 pixel off the line"
# name -> (env id, episodes, seed, options, policy, figure, counts toward the target)
EXPERIMENTS: dict[str, tuple[str, int, int, dict | None, str, str, bool]] = {
    PAPER_RUN: ("ShapeBall-v2", 1, 0, PAPER, "apf", "time_to_goal", True),
    RANDOM_RUNS: ("ShapeBall-v2", 20, 100, None, "apf", "time_to_goal", True),
    **{
        f"uniform field v = {v}": (
            "ShapeBallVelocityField-v2",
            2,
            10 * v,
            {"speed": float(v), "n_theta": 0},
            "apf",
            "steady_speed_ratio",
            False,
        )
        for v in SPEEDS
    },
    "limit cycle, 20 s": ("ShapeBallLimitCycle-v2", 2, 0, None, "apf", "time_in_band", False),
    OBSTACLE: ("ShapeBallObstacle-v2", 1, 0, PAPER, "apf", "min_clearance", True),
    OFF_LINE: ("ShapeBallObstacle-v2", 1, 0, {**PAPER, "start": [[2.0, 8.1]]}, "apf", "min_clearance", False),
    "formation, Table II": ("ShapeBallFormation-v2", 2, 0, None, "apf:table2", "time_to_formation", True),
}


def settings_key(backend: str) -> str:
    """A short hash of the backend's resolved display, sensing and analytic settings: a cached run is reused
    only while the settings it was run with (a preset's values among them) are unchanged."""
    cfg = env_config(BACKENDS[backend])
    resolved = [cfg.backend, asdict(cfg.display_config()), asdict(cfg.sensing_config()), asdict(cfg.analytic_config())]
    return hashlib.sha256(json.dumps(resolved, sort_keys=True, default=str).encode()).hexdigest()[:10]


def run(backend: str, name: str, cache: Path) -> dict:
    """{"paths": [(T+1, m, 2) per episode], "figure": [per episode], "steps": n, "wall_s": s} (cached per
    backend, experiment and ``settings_key``)."""
    slug = "".join(ch if ch.isalnum() else "_" for ch in f"{backend}__{name}") + f"__{settings_key(backend)}"
    f = cache / f"{slug}.npz"
    env_id, episodes, seed, options, policy, figure, _ = EXPERIMENTS[name]
    if f.exists():
        z = np.load(f)
        return {
            "paths": [z[f"p{i}"] for i in range(episodes)],
            "figure": list(z["figure"]),
            "steps": int(z["steps"]),
            "wall_s": float(z["wall_s"]),
        }
    t0 = time.perf_counter()
    res = evaluate(
        policy, env_id, episodes, seed, options=options, env_kwargs={"config": BACKENDS[backend]}, progress=False
    )
    wall = time.perf_counter() - t0
    (pol,) = res.policies
    paths = [t.agent_positions for t in res.trajectories[pol]]
    out = {
        "paths": paths,
        "figure": [r.get(figure, math.nan) for r in res.rows],
        "steps": int(sum(len(p) - 1 for p in paths)),
        "wall_s": wall,
    }
    np.savez(
        f, figure=np.array(out["figure"]), steps=out["steps"], wall_s=wall, **{f"p{i}": p for i, p in enumerate(paths)}
    )
    return out


def distances(a: list[np.ndarray], b: list[np.ndarray]) -> list[tuple[float, float]]:
    """Per episode (max, mean) distance (pixel) between two runs' ball paths over their common steps."""
    out = []
    for x, y in zip(a, b):
        n = min(len(x), len(y))
        d = np.linalg.norm(x[:n] - y[:n], axis=-1)
        out.append((float(d.max()), float(d.mean())))
    return out


def pick(words: list[str] | None) -> list[str]:
    """The experiments named, or whose name starts with one of ``words`` (all of them for None)."""
    if not words:
        return list(EXPERIMENTS)
    out = [n for n in EXPERIMENTS if any(n == w or n.startswith(w) for w in words)]
    if not out:
        raise SystemExit(f"--experiments {words} names none of {list(EXPERIMENTS)}")
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--backends", nargs="+", default=list(BACKENDS), choices=list(BACKENDS))
    ap.add_argument("--experiments", nargs="+", help="names or first words of the experiments to run (default all)")
    ap.add_argument("--cache", default="runs/validate")
    ap.add_argument(
        "--skin-updates",
        type=int,
        default=1,
        help="the reference's skin updates per control period, to judge a config that updates the skin more "
        "often (give it a --cache of its own: the cached reference runs are named by backend only)",
    )
    args = ap.parse_args(argv)
    experiments = pick(args.experiments)
    suffix = "" if args.skin_updates == 1 else f"_updates{args.skin_updates}"
    if args.experiments:
        suffix += "_" + "_".join("".join(ch for ch in w if ch.isalnum()) for w in args.experiments)
    BACKENDS[REFERENCE]["display"]["skin_updates_per_step"] = args.skin_updates
    cache = Path(args.cache)
    cache.mkdir(parents=True, exist_ok=True)
    backends = [REFERENCE] + [b for b in args.backends if b != REFERENCE]
    found: dict[tuple[str, str], dict] = {}
    for b in backends:
        for name in experiments:
            t0 = time.perf_counter()
            found[(b, name)] = run(b, name, cache)
            print(f"{b} | {name}: {time.perf_counter() - t0:.0f} s", flush=True)
    rows, speed = [], {}
    for b in backends:
        steps = sum(found[(b, n)]["steps"] for n in experiments)
        speed[b] = steps / sum(found[(b, n)]["wall_s"] for n in experiments)
        if b == REFERENCE:
            continue
        for name in experiments:
            *_, figure, counts = EXPERIMENTS[name]
            d = distances(found[(b, name)]["paths"], found[(REFERENCE, name)]["paths"])
            fr, fb = found[(REFERENCE, name)]["figure"], found[(b, name)]["figure"]
            rows.append(
                {
                    "backend": b,
                    "experiment": name,
                    "episodes": len(d),
                    "max_path_px": max(x[0] for x in d),
                    "mean_path_px": float(np.mean([x[1] for x in d])),
                    "episode_max_px": [round(x[0], 4) for x in d],
                    "figure": figure,
                    "reference": [float(x) for x in fr],
                    "value": [float(x) for x in fb],
                    "counts_toward_target": counts,
                }
            )
    RESULTS.mkdir(exist_ok=True)
    out = {"reference": BACKENDS[REFERENCE], "target_px": TARGET_PX, "steps_per_s": speed, "rows": rows}
    (RESULTS / f"analytic_validation{suffix}.json").write_text(json.dumps(out, indent=1))
    command = " ".join(
        ["python benchmarks/validate_analytic.py"]
        + ([f"--skin-updates {args.skin_updates}"] if args.skin_updates != 1 else [])
        + ([f"--experiments {' '.join(args.experiments)}"] if args.experiments else [])
    )
    md = [
        "# Every backend against the converged PyBullet reference (default physics, APF in the loop)",
        "",
        f"`{command}`. Reference: PyBullet at 8320 Hz with 16 skin vertices per pixel "
        f"(where doubling the rate moves a path < 0.02 pixel), {args.skin_updates} skin update(s) per control "
        "period. Same seeded episodes on every backend; path "
        "distance to the reference's run of each episode over their common steps. Target: within "
        f"{TARGET_PX} pixel on the paper's runs and the 20 random position runs.",
        "",
    ]
    if experiments == list(EXPERIMENTS):
        md += _summary(backends, rows, found, speed)
    md += [
        "| experiment | backend | episodes | max path distance (pixel) | mean (pixel) | figure | reference "
        "| backend's | steps/s (shared machine) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for name in experiments:
        for r in (r for r in rows if r["experiment"] == name):
            more = " ..." if r["episodes"] > 4 else ""
            ref, val = (", ".join(_f(x) for x in r[k][:4]) + more for k in ("reference", "value"))
            run_b = found[(r["backend"], name)]
            md.append(
                f"| {name} | {r['backend']} | {r['episodes']} | {r['max_path_px']:.3f} | {r['mean_path_px']:.3f} "
                f"| {r['figure']} | {ref} | {val} | {run_b['steps'] / run_b['wall_s']:.0f} |"
            )
    (RESULTS / f"analytic_validation{suffix}.md").write_text("\n".join(md) + "\n")
    print("\n".join(md))
    return 0


def _summary(backends: list[str], rows: list[dict], found: dict, speed: dict[str, float]) -> list[str]:
    """The one-line-per-backend table of the full run."""
    md = [
        "| backend | paper's position run (pixel) | 20 random runs: worst (pixel), within target | obstacle: path "
        "(pixel), clearance (reference: "
        f"{found[(REFERENCE, OBSTACLE)]['figure'][0]:.3f}) | 0.1 pixel off the line: path, clearance (reference: "
        f"{found[(REFERENCE, OFF_LINE)]['figure'][0]:.3f}) | formation (pixel) | steps/s (shared machine) |",
        "|---|---|---|---|---|---|---|",
    ]
    for b in backends[1:]:
        by = {r["experiment"]: r for r in rows if r["backend"] == b}
        rand, obst, off = by[RANDOM_RUNS], by[OBSTACLE], by[OFF_LINE]
        within = sum(x <= TARGET_PX for x in rand["episode_max_px"])
        md.append(
            f"| {b} | {by[PAPER_RUN]['max_path_px']:.3f} "
            f"| {rand['max_path_px']:.3f}, {within} of {rand['episodes']} | {obst['max_path_px']:.2f}, "
            f"{obst['value'][0]:.3f} | {off['max_path_px']:.2f}, {off['value'][0]:.3f} "
            f"| {by['formation, Table II']['max_path_px']:.3f} | {speed[b]:.0f} |"
        )
    return md + [f"| {REFERENCE} | – | – | – | – | – | {speed[REFERENCE]:.1f} |", ""]


def _f(x: float) -> str:
    return "–" if not np.isfinite(x) else f"{x:.3g}"


if __name__ == "__main__":
    raise SystemExit(main())
