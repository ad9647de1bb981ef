"""Why the analytic and PyBullet obstacle runs part ways on the paper's layout: the ridge line.

The paper's obstacle run goes from (2, 8) to (8, 2) around a static ball at (5, 5), which sits on the
straight line between them (x + y = 10). The APF field is symmetric about that line, so a ball on it has
no reason to turn either way: it rolls up to the obstacle, stalls and swings back on the line until
something breaks the symmetry. Per backend (APF, default physics) this measures the ball's offset from
the line, x + y - 10 (pixel), after 5, 20 and 35 control steps, the least centre distance to the
obstacle (pixel; the balls touch at 2r = 0.667 pixel on a level skin, nearer in 3-D where the rolling
ball rides higher) and the time to goal; then the same from starts 0.1-0.3 pixel off the line, where
the runs of both backends pass on the same side.

    python benchmarks/obstacle_ridge.py      # about 8 minutes on one core

Writes benchmarks/results/obstacle_ridge.md and .json.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from shapeball_env.evaluation import evaluate

RESULTS = Path(__file__).parent / "results"
GOAL, OBSTACLE = [8.0, 2.0], np.array([5.0, 5.0])
BACKENDS = {
    "analytic": {"backend": "analytic"},
    "pybullet default (4 skin vertices/pixel)": {"backend": "pybullet"},
    "pybullet, 16 skin vertices/pixel": {"backend": "pybullet", "display": {"skin_vertices_per_pixel": 16}},
    "pybullet, 8320 Hz": {"backend": "pybullet", "display": {"physics_hz": 8320.0}},
    "pybullet, 50 solver iterations": {"backend": "pybullet", "display": {"solver_iterations": 50}},
    "pybullet precise": {"backend": "pybullet", "preset": "precise"},
    "pybullet reference (16 vertices/pixel, 8320 Hz)": {
        "backend": "pybullet",
        "display": {"physics_hz": 8320.0, "skin_vertices_per_pixel": 16},
    },
}
STARTS = ([2.0, 8.0], [2.0, 8.1], [2.1, 8.0], [2.0, 8.2], [2.0, 8.3])
OFF_LINE_BACKENDS = (
    "analytic",
    "pybullet default (4 skin vertices/pixel)",
    "pybullet reference (16 vertices/pixel, 8320 Hz)",
)


def obstacle_run(config: dict, start: list[float]) -> dict:
    """One 10 s APF obstacle run from ``start``: the offsets from the line, least clearance, time to goal."""
    res = evaluate(
        "apf",
        "ShapeBallObstacle-v2",
        1,
        0,
        options={"start": [start], "goal": [GOAL]},
        env_kwargs={"config": config},
        progress=False,
    )
    path = res.trajectories[res.policies[0]][0].positions[:, 0]
    gap = np.linalg.norm(path - OBSTACLE, axis=1)
    k = int(gap.argmin())
    ttg = res.rows[0].get("time_to_goal", math.nan)
    return {
        "offset_px": {n: float(path[n].sum() - 10.0) for n in (5, 20, 35)},
        "min_clearance_px": float(gap[k]),
        "closest_step": k,
        "side_at_closest_px": float(path[k].sum() - 10.0),
        "time_to_goal_s": None if ttg is None or not math.isfinite(ttg) else float(ttg),
    }


def main() -> int:
    rows = []
    for name, config in BACKENDS.items():
        rows.append({"backend": name, "start": STARTS[0], **obstacle_run(config, STARTS[0])})
        print(rows[-1], flush=True)
    for start in STARTS[1:]:
        for name in OFF_LINE_BACKENDS:
            rows.append({"backend": name, "start": start, **obstacle_run(BACKENDS[name], start)})
            print(rows[-1], flush=True)
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "obstacle_ridge.json").write_text(json.dumps(rows, indent=1))

    def offset(x: float) -> str:
        return f"{x:+.4f}" if abs(x) >= 1e-4 else f"{x:+.0e}"

    def ttg(r):
        return "–" if r["time_to_goal_s"] is None else f"{r['time_to_goal_s']:.2f}"

    md = [
        "# The obstacle run on the ridge line (APF, default physics)",
        "",
        "`python benchmarks/obstacle_ridge.py`. Start to (8, 2) around the static ball at (5, 5). Offset: "
        "x + y - 10 (pixel) of the ball after n control steps (the paper's start is on the line x + y = 10 "
        "through the obstacle). Clearance: least centre distance to the obstacle (pixel; touching at "
        "0.667 pixel on a level skin).",
        "",
        "| start | backend | offset at 5 / 20 / 35 steps (pixel) | least clearance (pixel), at step | side there "
        "(pixel) | time to goal (s) |",
        "|---|---|---|---|---|---|",
    ]
    for r in rows:
        o = r["offset_px"]
        md.append(
            f"| ({r['start'][0]:g}, {r['start'][1]:g}) | {r['backend']} | {offset(o[5])} / {offset(o[20])} / "
            f"{offset(o[35])} | {r['min_clearance_px']:.3f}, {r['closest_step']} | {r['side_at_closest_px']:+.3f} "
            f"| {ttg(r)} |"
        )
    (RESULTS / "obstacle_ridge.md").write_text("\n".join(md) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
