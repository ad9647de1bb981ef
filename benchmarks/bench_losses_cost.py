"""What applying the rolling losses on PyBullet costs: control steps per second, v1 (applied) against v0
(PyBullet's own), at every preset, interleaved in one process (the ratio is what to read on a shared machine).

Each run: ``ShapeBall-v2`` / ``ShapeBall-v0`` (PyBullet), a ball rolling down a 1 degree plane
commanded every step, ``--steps`` control steps, repeated ``--repeats`` times alternately.

    python benchmarks/bench_losses_cost.py

Writes benchmarks/results/losses_cost.md and .json.
"""

from __future__ import annotations

import argparse
import json
import time
import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np

import shapeball_env  # noqa: F401  (registers the ids)

RESULTS = Path(__file__).parent / "results"


def steps_per_s(env_id: str, preset: str, steps: int) -> float:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        env = gym.make(env_id, config={"preset": preset})
    env.reset(seed=0, options={"start": [[8.0, 5.0]], "goal": [[1.0, 5.0]]})
    plane = np.repeat((np.tan(np.radians(1.0)) * (np.arange(10) + 0.5) * 60.0)[:, None], 10, axis=1).astype(np.float32)
    t0 = time.perf_counter()
    for _ in range(steps):
        env.step(plane)
    wall = time.perf_counter() - t0
    env.close()
    return steps / wall


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=100)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args(argv)
    rows = []
    for preset in ("fast", "default", "precise"):
        runs: dict[str, list[float]] = {"ShapeBall-v0": [], "ShapeBall-v2": []}
        for _ in range(args.repeats):
            for env_id in runs:
                runs[env_id].append(steps_per_s(env_id, preset, args.steps))
        v0, v1 = (float(np.median(runs[k])) for k in ("ShapeBall-v0", "ShapeBall-v2"))
        rows.append({"preset": preset, "v0_steps_per_s": v0, "v1_steps_per_s": v1, "ratio": v1 / v0, "runs": runs})
        print(rows[-1], flush=True)
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "losses_cost.json").write_text(json.dumps({"steps": args.steps, "rows": rows}, indent=1))
    md = [
        "# What the applied losses cost on PyBullet",
        "",
        f"`python benchmarks/bench_losses_cost.py`: control steps/s of `ShapeBall-v2` (losses applied each substep) "
        f"and `ShapeBall-v0` (PyBullet's own), a ball rolling down a 1 degree plane, {args.steps} steps, median of "
        f"{args.repeats} interleaved runs in one process on a shared machine: read the ratio.",
        "",
        "| preset | v0 (steps/s) | v1 (steps/s) | v1 / v0 |",
        "|---|---|---|---|",
        *[
            f"| {r['preset']} | {r['v0_steps_per_s']:.0f} | {r['v1_steps_per_s']:.0f} | {r['ratio']:.2f} |"
            for r in rows
        ],
    ]
    (RESULTS / "losses_cost.md").write_text("\n".join(md) + "\n")
    print("\n".join(md))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
