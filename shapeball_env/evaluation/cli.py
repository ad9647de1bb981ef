"""``shapeball evaluate``: run policies on identical seeded episodes and write a table and plots.

Example::

    shapeball evaluate --policy apf --policy runs/sac.zip --task ShapeBall-v0 --episodes 10 --seed 0 --out eval/

writes ``eval/results.md``, ``results.csv`` (per episode), ``summary.csv``, ``results.json``, PNG
plots and ``trajectories/*.npz`` (format: ``shapeball_env/evaluation/trajectory.py``).
"""

from __future__ import annotations

import argparse
import json
import sys


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser("evaluate", help="compare policies on identical seeded episodes",
                              description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--policy", action="append", required=True,
                   help="apf, apf:table2, random, zero, path.zip or algo:path.zip (repeatable)")
    p.add_argument("--task", default="ShapeBall-v0", help="a registered env id (default ShapeBall-v0)")
    p.add_argument("--episodes", type=int, default=10)
    p.add_argument("--seed", type=int, default=0, help="episode i uses seed + i")
    p.add_argument("--out", default="evaluation", help="output folder")
    p.add_argument("--max-steps", type=int, default=None, help="cap on steps per episode")
    p.add_argument("--options", default=None, help="JSON reset options for every episode, e.g. '{\"speed\": 4}'")
    p.add_argument("--config", default=None, help="JSON env config (EnvConfig fields), e.g. '{\"preset\": \"fast\"}'")
    p.add_argument("--stochastic", action="store_true", help="sample SB3 actions instead of deterministic ones")
    p.add_argument("--no-plots", action="store_true")
    p.add_argument("--no-trajectories", action="store_true", help="do not write trajectories/*.npz")
    p.set_defaults(func=run)
    return p


def run(args) -> int:
    from .harness import evaluate

    if args.episodes < 1:
        print("shapeball evaluate: --episodes must be >= 1", file=sys.stderr)
        return 2
    try:
        options = json.loads(args.options) if args.options else None
        env_kwargs = {"config": json.loads(args.config)} if args.config else None
    except json.JSONDecodeError as e:
        print(f"shapeball evaluate: bad JSON: {e}", file=sys.stderr)
        return 2
    try:
        result = evaluate(args.policy, args.task, episodes=args.episodes, seed=args.seed, options=options,
                          env_kwargs=env_kwargs, max_steps=args.max_steps, deterministic=not args.stochastic)
    except (FileNotFoundError, ValueError) as e:
        print(f"shapeball evaluate: {e}", file=sys.stderr)
        return 2
    out = result.save(args.out, plots=not args.no_plots, trajectories=not args.no_trajectories)
    print(result.table_markdown())
    print(f"\nwrote {out}/results.md, results.csv, summary.csv, results.json")
    return 0
