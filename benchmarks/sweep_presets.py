"""PyBullet fidelity settings against the converged reference on the position runs, and what each costs.

Each candidate SimConfig (skin vertex intervals per pixel, physics rate, skin updates per control
period, solver iterations) runs validate_analytic.py's paper position run and its 20 random position
runs (APF, default physics, the same seeded episodes); per episode the max path distance (pixel) to the
reference's run (PyBullet at 8320 Hz, 16 skin vertices per pixel, 1 skin update per period). Target:
within 0.1 pixel on every one. Cost, median over ``--rounds``: steps/s of the paper's run with the APF in
the loop (the evaluation harness, as in validate_analytic.py) and of the env alone under a wandering bump
(bench_throughput.py's actions), each timed beside the v1 ids' default preset (4 vertices per pixel at
2080 Hz): on a shared machine read the cost, time per step over theirs.

    python benchmarks/sweep_presets.py                  # resumable: accuracy runs cached in --cache
    python benchmarks/sweep_presets.py --only v8_2080_u1_i10     # accuracy of some, printed; no timing

Writes benchmarks/results/preset_sweep.md and .json.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
import validate_analytic as va  # noqa: E402
from bench_throughput import bump_actions, time_steps  # noqa: E402

# (skin vertices per pixel, physics Hz, skin updates per control period, solver iterations)
CANDIDATES: tuple[tuple[int, float, int, int], ...] = (
    (4, 2080.0, 1, 10),  # the v1 ids' default preset
    (3, 2080.0, 1, 10),  # the v1 ids' fast preset
    (8, 4160.0, 2, 10),  # the former precise preset
    (8, 4160.0, 1, 10),
    (8, 2080.0, 1, 10),
    (6, 2080.0, 1, 10),
    (10, 2080.0, 1, 10),
    (12, 2080.0, 1, 10),
    (16, 2080.0, 1, 10),
    (16, 4160.0, 1, 10),  # the precise preset
    (4, 4160.0, 1, 10),
    (4, 2080.0, 1, 20),
    (3, 2080.0, 1, 5),
    (10, 2080.0, 1, 5),
    (8, 2080.0, 1, 5),
    (10, 4160.0, 1, 10),  # the default and fast presets
    (10, 4160.0, 1, 5),
    (12, 4160.0, 1, 10),
)  # not below 2080 Hz: a ball on a moving slope is 4-8 % off there (bench_fidelity.py); at 2080 Hz a skin of
# 10 or more vertices per pixel puts a coasting ball's losses 3-7 % off the model (coast_losses.py)
BASELINE = "v4_2080_u1_i10"
RUNS = (va.PAPER_RUN, va.RANDOM_RUNS)


def name(vpp: int, hz: float, updates: int, iterations: int) -> str:
    return f"v{vpp}_{hz:g}_u{updates}_i{iterations}"


def display(vpp: int, hz: float, updates: int, iterations: int) -> dict:
    return {
        "skin_vertices_per_pixel": vpp,
        "physics_hz": hz,
        "skin_updates_per_step": updates,
        "solver_iterations": iterations,
    }


def _apf_steps_per_s(c: str) -> float:
    """Steps/s of candidate ``c`` on the paper's position run through the evaluation harness."""
    env_id, episodes, seed, options, policy, *_ = va.EXPERIMENTS[va.PAPER_RUN]
    t0 = time.perf_counter()
    res = va.evaluate(
        policy, env_id, episodes, seed, options=options, env_kwargs={"config": va.BACKENDS[c]}, progress=False
    )
    wall = time.perf_counter() - t0
    (pol,) = res.policies
    return sum(len(t.agent_positions) - 1 for t in res.trajectories[pol]) / wall


def _env_steps_per_s(c: str, actions: list[np.ndarray]) -> float:
    """Env steps/s of candidate ``c`` under ``actions``."""
    return 1.0 / time_steps(gym.make("ShapeBall-v2", config=va.BACKENDS[c], max_episode_steps=10**9), actions)


def steps_per_s(cands: list[str], rounds: int, env_steps: int) -> dict[str, dict[str, float]]:
    """Per candidate, medians over ``rounds``: steps/s (``"apf"`` the paper's position run through the
    evaluation harness, ``"env"`` ``env_steps`` env steps under a wandering bump) and the cost, time per step
    over that of the v1 default preset's settings timed right after it (``"apf_cost"``, ``"env_cost"``)."""
    runs: dict[str, dict[str, list[float]]] = {c: {"apf": [], "env": [], "apf_cost": [], "env_cost": []} for c in cands}
    actions = bump_actions(env_steps)
    for _ in range(rounds):
        for c in cands:
            for k, timed in (("apf", _apf_steps_per_s), ("env", lambda c: _env_steps_per_s(c, actions))):
                mine, base = timed(c), timed(BASELINE)
                runs[c][k].append(mine)
                runs[c][f"{k}_cost"].append(base / mine)
    return {c: {k: float(np.median(v)) for k, v in r.items()} for c, r in runs.items()}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--only", nargs="+", help="candidates whose accuracy to print (a full run writes the results)")
    ap.add_argument("--cache", default="runs/validate")
    ap.add_argument("--rounds", type=int, default=3, help="timing rounds (median of)")
    ap.add_argument("--env-steps", type=int, default=200, help="env steps per timing round")
    args = ap.parse_args(argv)
    by_name = {name(*c): c for c in CANDIDATES}
    cands = args.only or list(by_name)
    unknown = set(cands) - set(by_name)
    if unknown:
        raise SystemExit(f"unknown candidates {sorted(unknown)}; choose from {list(by_name)}")
    for c in cands:
        va.BACKENDS[c] = {"backend": "pybullet", "display": display(*by_name[c])}
    cache = Path(args.cache)
    cache.mkdir(parents=True, exist_ok=True)
    ref = {r: va.run(va.REFERENCE, r, cache) for r in RUNS}
    rows = []
    for c in cands:
        t0 = time.perf_counter()
        d = [x[0] for r in RUNS for x in va.distances(va.run(c, r, cache)["paths"], ref[r]["paths"])]
        rows.append(
            {
                "candidate": c,
                "display": va.BACKENDS[c]["display"],
                "episode_max_px": [round(x, 4) for x in d],
                "worst_px": max(d),
                "within": int(sum(x <= va.TARGET_PX for x in d)),
                "episodes": len(d),
            }
        )
        wall = time.perf_counter() - t0
        print(f"{c}: worst {max(d):.3f}, {rows[-1]['within']} of {len(d)} ({wall:.0f} s)", flush=True)
    if args.only:
        return 0
    speed = steps_per_s(cands, args.rounds, args.env_steps)
    for r in rows:
        for k in ("apf", "env"):
            r[f"{k}_steps_per_s"] = speed[r["candidate"]][k]
            r[f"{k}_cost_vs_default"] = speed[r["candidate"]][f"{k}_cost"]
    va.RESULTS.mkdir(exist_ok=True)
    (va.RESULTS / "preset_sweep.json").write_text(
        json.dumps({"reference": va.BACKENDS[va.REFERENCE], "target_px": va.TARGET_PX, "rows": rows}, indent=1)
    )
    md = [
        "# PyBullet fidelity settings against the converged reference (position runs, APF, default physics)",
        "",
        "`python benchmarks/sweep_presets.py`. Reference: PyBullet at 8320 Hz, 16 skin vertices per pixel, 1 skin "
        "update per control period. The paper's position run and the 20 random ones of validate_analytic.py "
        f"(21 episodes); per episode the max path distance to the reference's run. Target: {va.TARGET_PX} pixel. "
        f"Steps/s, median of {args.rounds} rounds: the paper's run with the APF in the loop (evaluation "
        f"harness) and the env alone ({args.env_steps} steps under a wandering bump); shared machine: read the "
        "cost, time per step over that of the v1 ids' default preset (4 vertices per pixel at 2080 Hz) timed "
        "right after each (median of the rounds' ratios).",
        "",
        "| skin vertices per pixel | physics Hz | skin updates per period | solver iterations | worst (pixel) "
        "| median (pixel) | within 0.1 pixel | steps/s, APF | cost vs v1 default, APF | env steps/s | cost vs v1 "
        "default, env |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in sorted(rows, key=lambda r: r["env_steps_per_s"], reverse=True):
        d = r["display"]
        md.append(
            f"| {d['skin_vertices_per_pixel']} | {d['physics_hz']:g} | {d['skin_updates_per_step']} "
            f"| {d['solver_iterations']} | {r['worst_px']:.3f} | {np.median(r['episode_max_px']):.3f} "
            f"| {r['within']} of {r['episodes']} | {r['apf_steps_per_s']:.0f} | {r['apf_cost_vs_default']:.2f} "
            f"| {r['env_steps_per_s']:.0f} | {r['env_cost_vs_default']:.2f} |"
        )
    (va.RESULTS / "preset_sweep.md").write_text("\n".join(md) + "\n")
    print("\n".join(md))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
