"""The kept RL models and the APF across a grid of physics variations, on PyBullet.

For every task with a kept model (``benchmarks/results/rl/models/<env id>/*.zip``): both policies on
the same unseen seeded episodes at each point of the grid (damping 0.05 / 0.5 /s x camera latency
0 / 0.1 s around the default physics), through ``evaluation.physics_grid``.

    python benchmarks/rl_physics_grid.py [--episodes 5]

Writes benchmarks/results/rl/physics_grid/<env id>/grid.{md,csv,json,png} and physics_grid/README.md.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from shapeball_env.evaluation.physics_grid import physics_grid

ROOT = Path(__file__).resolve().parent / "results" / "rl"
GRID = {"damping_per_s": [0.05, 0.5], "latency_s": [0.0, 0.1]}
SEED = 900_000  # never used in training


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--episodes", type=int, default=5)
    args = ap.parse_args(argv)
    parts = [
        "# Kept RL models vs the APF across the physics grid (PyBullet)",
        "",
        f"`python benchmarks/rl_physics_grid.py --episodes {args.episodes}`; grid {GRID}; episodes seeded "
        f"{SEED} + i (unseen in training), the same for both policies at every point; means over episodes.",
        "",
    ]
    for model in sorted(ROOT.glob("models/*/*.zip")):
        env_id = model.parent.name
        result = physics_grid({"apf": "apf", model.stem: str(model)}, env_id, GRID, args.episodes, SEED, progress=False)
        out = result.save(ROOT / "physics_grid" / env_id)
        parts += [f"## {env_id}", "", result.table_markdown(), "", f"![{env_id}]({env_id}/grid.png)", ""]
        print(f"{env_id}: {out}", flush=True)
    (ROOT / "physics_grid" / "README.md").write_text("\n".join(parts))


if __name__ == "__main__":
    main()
