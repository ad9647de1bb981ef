"""``shapeball evaluate``: run policies on identical seeded episodes and write a table and plots.

Example::

    shapeball evaluate --policy apf --policy runs/sac.zip --task ShapeBall-v2 --episodes 10 --seed 0 --out eval/

writes ``eval/results.md``, ``results.csv`` (per episode), ``summary.csv``, ``results.json``, PNG
plots and ``trajectories/*.npz`` (format: ``shapeball_env/evaluation/trajectory.py``).

The output folder is checked before any episode runs; a folder holding results is replaced (as a
whole) only with ``--overwrite``. Each episode's trajectory is saved as it completes; Ctrl-C keeps
the completed episodes as a result set marked interrupted.

With ``--physics-grid '{"damping_per_s": [0, 0.5, 1.5], "latency_s": [0, 0.1]}'`` every policy is
scored at each point of the grid of physics values instead (``physics_grid.py``; parameters: the
names of ``config.RANDOMIZABLE``; a grid value wins over the same parameter's
``display.randomization``), into ``grid.md``, ``grid.csv``, ``grid.json`` and ``grid.png``. Each point
is saved as it completes (``points/``); Ctrl-C keeps the completed points, and ``--resume`` runs only
the points missing from ``--out``. A grid over ``--max-grid-points`` (default 1000) is refused.

Model files are code: an SB3 .zip, a VecNormalize .pkl and a run's config.yml can run anything when
loaded. Load only files you trust; for shipped models pass --allow-list SHA256SUMS (a sha256sum file
from a source you trust): every model file is checked against it before it is read.
"""

from __future__ import annotations

import argparse
import json
import os
import pickle
import sys
from pathlib import Path


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "evaluate",
        help="compare policies on identical seeded episodes",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "--policy",
        action="append",
        required=True,
        help="apf, apf:table2, random, zero, path.zip, algo:path.zip or a run folder (repeatable); "
        "model files are code: load only files you trust",
    )
    p.add_argument("--task", default="ShapeBall-v2", help="a registered env id (default ShapeBall-v2)")
    p.add_argument("--episodes", type=int, default=10)
    p.add_argument("--seed", type=int, default=0, help="episode i uses seed + i")
    p.add_argument("--out", default="evaluation", help="output folder")
    p.add_argument("--overwrite", action="store_true", help="replace the results already in --out (as a whole)")
    p.add_argument(
        "--vecnormalize",
        default=None,
        metavar="PKL",
        help="VecNormalize statistics for the .zip policies (a pickle: code, load only if trusted)",
    )
    p.add_argument(
        "--allow-list",
        default=None,
        metavar="SHA256SUMS",
        help="refuse any model file whose SHA-256 is not listed in this sha256sum-format file",
    )
    p.add_argument("--max-steps", type=int, default=None, help="cap on steps per episode")
    p.add_argument("--options", default=None, help="JSON reset options for every episode, e.g. '{\"speed\": 4}'")
    p.add_argument("--config", default=None, help='JSON env config (EnvConfig fields), e.g. \'{"preset": "fast"}\'')
    p.add_argument(
        "--physics-grid",
        default=None,
        metavar="JSON",
        help="score every policy at each point of a grid of physics values, e.g. '{\"damping_per_s\": [0, 1.5]}'",
    )
    p.add_argument(
        "--max-grid-points",
        type=int,
        default=None,
        metavar="N",
        help="--physics-grid: run a grid of more than 1000 points (each point runs every policy)",
    )
    p.add_argument(
        "--resume",
        action="store_true",
        help="--physics-grid: keep the points already saved in --out by the same run and run the rest",
    )
    p.add_argument("--stochastic", action="store_true", help="sample SB3 actions instead of deterministic ones")
    p.add_argument("--no-plots", action="store_true")
    p.add_argument("--no-trajectories", action="store_true", help="do not write trajectories/*.npz")
    p.set_defaults(func=run)
    return p


def run(args) -> int:
    from .harness import EvaluationInterrupted, evaluate
    from .output import ResultWriter

    def fail(message) -> int:
        print(f"shapeball evaluate: {message}", file=sys.stderr)
        return 2

    if args.episodes < 1:
        return fail("--episodes must be >= 1")
    try:
        options = json.loads(args.options) if args.options else None
        env_kwargs = {"config": json.loads(args.config)} if args.config else None
    except json.JSONDecodeError as e:
        return fail(f"bad JSON: {e}")
    if options is not None and not isinstance(options, dict):
        return fail(f"--options must be a JSON object, got {type(options).__name__}")
    if args.vecnormalize is not None:
        problem = check_pickle(args.vecnormalize)
        if problem:
            return fail(f"--vecnormalize {args.vecnormalize}: {problem}")
    if args.physics_grid is not None:
        return run_grid(args, options, env_kwargs, fail)
    try:
        writer = ResultWriter(args.out, overwrite=args.overwrite, trajectories=not args.no_trajectories)
    except OSError as e:
        return fail(str(e))
    policy_kwargs = {k: v for k, v in (("vecnormalize", args.vecnormalize), ("allow_list", args.allow_list)) if v}
    try:
        result = evaluate(
            args.policy,
            args.task,
            episodes=args.episodes,
            seed=args.seed,
            options=options,
            env_kwargs=env_kwargs,
            max_steps=args.max_steps,
            deterministic=not args.stochastic,
            policy_kwargs=policy_kwargs,
            on_episode=writer.episode,
        )
    except EvaluationInterrupted as e:
        if not e.result.rows:
            writer.abort()
            print("shapeball evaluate: interrupted before any episode completed; nothing written", file=sys.stderr)
            return 130
        out = writer.commit(e.result, plots=False)
        print(
            f"shapeball evaluate: interrupted; kept {len(e.result.rows)} completed episode(s) in {out}", file=sys.stderr
        )
        return 130
    except (OSError, ValueError, TypeError, RuntimeError, ImportError, gym_error()) + LOAD_ERRORS as e:
        writer.abort()
        return fail(_load_error(e, args))
    except BaseException:
        writer.abort()
        raise
    out = writer.commit(result, plots=not args.no_plots)
    print(result.table_markdown())
    print(f"\nwrote {out}/results.md, results.csv, summary.csv, results.json")
    return 0


def run_grid(args, options, env_kwargs, fail) -> int:
    """``--physics-grid``: the grid's files into ``--out``, each point saved as it completes.

    A fresh ``--out`` is written in place; with ``--overwrite`` the grid is staged beside it and swapped
    in at the end (or at Ctrl-C, with the completed points); with ``--resume`` the points saved in
    ``--out`` by the same run are kept and the rest run into it."""
    import shutil
    import tempfile

    from .physics_grid import (
        MAX_GRID_POINTS,
        GridInterrupted,
        grid_size,
        load_points,
        parse_grid,
        physics_grid,
        save_point,
        save_run,
    )

    if args.max_grid_points is not None and args.max_grid_points < 1:
        return fail("--max-grid-points must be >= 1")
    if args.resume and args.overwrite:
        return fail("--resume keeps what --out holds and --overwrite replaces it: pass one of them")
    try:
        grid = parse_grid(json.loads(args.physics_grid), args.max_grid_points or MAX_GRID_POINTS)
    except (json.JSONDecodeError, ValueError, TypeError) as e:
        return fail(f"--physics-grid: {e}")
    run = {
        "env_id": args.task,
        "policies": list(args.policy),
        "episodes": args.episodes,
        "seed": args.seed,
        "grid": grid,
        "config": (env_kwargs or {}).get("config"),
        "options": options,
        "max_steps": args.max_steps,
        "deterministic": not args.stochastic,
    }
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        return fail(f"--out {out} is a file, not a folder; choose a folder")
    full = out.exists() and any(out.iterdir())
    done = {}
    if args.resume:
        problem = _resume_problem(out, run)
        if problem:
            return fail(f"--resume: {problem}")
        done = load_points(out)
    elif full and not args.overwrite:
        return fail(f"{out} is not empty; pass --overwrite to replace it or --resume to finish its grid")
    fresh = not full
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        target = Path(tempfile.mkdtemp(prefix=f".{out.name}.", dir=out.parent)) if full and not args.resume else out
        target.mkdir(parents=True, exist_ok=True)
        save_run(target, run)  # also proves --out writable before any point runs
    except OSError as e:
        return fail(f"cannot write into {out}: {e.strerror or e}")

    def swap_in() -> None:
        if target == out:
            return
        old = Path(tempfile.mkdtemp(prefix=f".{out.name}.old-", dir=out.parent))
        os.rename(out, old / "set")
        os.rename(target, out)
        shutil.rmtree(old, ignore_errors=True)

    try:
        result = physics_grid(
            args.policy,
            args.task,
            grid,
            args.episodes,
            args.seed,
            env_kwargs=env_kwargs,
            options=options,
            max_steps=args.max_steps,
            deterministic=not args.stochastic,
            policy_kwargs={
                k: v for k, v in (("vecnormalize", args.vecnormalize), ("allow_list", args.allow_list)) if v
            },
            max_points=args.max_grid_points or MAX_GRID_POINTS,
            on_point=lambda r, k: save_point(target, r, k),
            done=done,
            run=run,
        )
        result.save(target, plots=not args.no_plots)
        swap_in()
    except GridInterrupted as e:
        total = grid_size(grid)
        if not e.result.points:
            if target != out or fresh:
                shutil.rmtree(target if target != out else out / "points", ignore_errors=True)
            print("shapeball evaluate: interrupted before any grid point completed; nothing written", file=sys.stderr)
            return 130
        e.result.save(target, plots=False)
        swap_in()
        print(
            f"shapeball evaluate: interrupted; kept {len(e.result.points)} of {total} grid point(s) in {out}; "
            "rerun with --resume to run the rest",
            file=sys.stderr,
        )
        return 130
    except (OSError, ValueError, TypeError, RuntimeError, ImportError, gym_error()) + LOAD_ERRORS as e:
        if target != out:
            shutil.rmtree(target, ignore_errors=True)
        elif fresh and not load_points(out):  # nothing completed: leave --out as empty as it was
            shutil.rmtree(out / "points", ignore_errors=True)
        return fail(_load_error(e, args))
    print(result.table_markdown())
    print(f"\nwrote {out}/grid.md, grid.csv, grid.json" + ("" if args.no_plots else ", grid.png"))
    return 0


def _resume_problem(out: Path, run: dict) -> str | None:
    """Why ``out`` cannot be resumed by ``run`` (None: it can)."""
    try:
        saved = json.loads((out / "points" / "run.json").read_text())
    except (OSError, ValueError):
        return f"{out} holds no points/run.json of an earlier --physics-grid run; start one without --resume"
    if not isinstance(saved, dict):
        return f"{out}/points/run.json does not say which run wrote it; start afresh with --overwrite"
    differ = [k for k in run if json.loads(json.dumps(run[k])) != saved.get(k)]
    if differ:
        return f"{out} was written by a run with other {', '.join(differ)}; give the same arguments or use --overwrite"
    return None


LOAD_ERRORS = (pickle.UnpicklingError, EOFError)
"""What loading a broken pickle (``--vecnormalize``) raises besides ValueError and OSError."""


def _load_error(e: BaseException, args) -> str:
    """The one-line message of a failed run; a broken pickle is named as the --vecnormalize file."""
    if isinstance(e, LOAD_ERRORS) and args.vecnormalize:
        return f"--vecnormalize {args.vecnormalize}: not a readable VecNormalize pickle ({type(e).__name__}: {e})"
    return str(e)


def check_pickle(path: str) -> str | None:
    """Why ``path`` cannot be a VecNormalize pickle (None: it may be): missing, unreadable, or not
    starting with a pickle protocol header (``VecNormalize.save`` writes protocol 2 or later)."""
    p = Path(path)
    if not p.is_file():
        return "no such file" if not p.exists() else "not a file"
    try:
        with open(p, "rb") as f:
            head = f.read(2)
    except OSError as e:
        return f"cannot read it ({e.strerror or e})"
    if len(head) < 2 or head[0] != 0x80 or head[1] < 2:
        return "not a pickle (VecNormalize.save writes one); pass the statistics file saved with the model"
    return None


def gym_error() -> type[Exception]:
    """Gymnasium's base error (an unknown env id, ...)."""
    import gymnasium

    return gymnasium.error.Error
