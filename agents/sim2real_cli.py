"""``shapeball sim2real --hardware CONFIG --out DIR``: the sim-to-real loop on a display, in one run folder.

Records the APF on the display, fits the physics with sysid, trains PPO on the analytic backend with
domain randomisation centred on the fit and +- ``--sigmas`` x its uncertainty wide (from scratch, or
from ``--init``, a policy trained in simulation before), then scores the trained policy and the APF
on the display and in simulation over the paper's position trials (``agents.sim2real``). DIR holds every artefact::

    record/episode_*.npz   fit/config.json, fit/fit.json   train/ (the run, env_config.json)
    scores/{display,sim}_{apf,trained}/ (harness results, score.json)   summary.json   loop.json

An interrupted loop continues with ``--resume`` (every stage whose files are there is skipped; a
training continues from its last checkpoint); without it a DIR that holds files is refused. On the
emulator (``shapeball emulate --lockstep --write-config hw.json``), ``--place-url`` (its printed
``place_url``) puts the ball at each episode's start. Exit status: 0 done, 1 a device, camera or
reset failure, 2 a bad argument (a missing hardware config or ``--init`` model, a non-empty DIR
without ``--resume``, a budget below 1), 130 interrupted; each failure one line on stderr.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from shapeball_env.cli_types import NONNEGATIVE, POSITIVE, POSITIVE_INT


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "sim2real",
        help="record, identify, train and deploy on a display, in one run folder",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--hardware", required=True, help="hardware config JSON of the display")
    p.add_argument("--out", required=True, help="the run folder")
    p.add_argument("--resume", action="store_true", help="continue the loop in a run folder that holds files")
    p.add_argument("--place-url", default=None, help="an emulator's /place URL: place the ball at each start")
    p.add_argument(
        "--record-episodes",
        type=POSITIVE_INT,
        default=1,
        help="episodes of each kind recorded for the fit (the APF on a field at 5 pixel/s, apf-coast at 2 and 8)",
    )
    p.add_argument("--record-s", type=POSITIVE, default=4.0, help="longest recorded episode, s")
    p.add_argument("--fit-evals", type=POSITIVE_INT, default=100, help="sysid objective evaluations per stage")
    p.add_argument("--timesteps", type=POSITIVE_INT, default=1_500_000, help="PPO env steps (after --init's)")
    p.add_argument(
        "--init", default=None, metavar="MODEL.zip", help="warm-start PPO from this SB3 zip (e.g. a simulation run's)"
    )
    p.add_argument("--n-envs", type=POSITIVE_INT, default=256, help="analytic worlds PPO trains in")
    p.add_argument("--sigmas", type=NONNEGATIVE, default=2.0, help="randomisation width, x sysid's sigma (0: none)")
    p.add_argument("--trials", type=POSITIVE_INT, default=10, help="paper position trials per policy and place")
    p.add_argument("--trial-s", type=POSITIVE, default=10.0, help="length of each scored trial, s")
    p.add_argument("--seed", type=int, default=0)
    p.set_defaults(func=run)
    return p


def run(args) -> int:
    def fail(message, status: int = 2) -> int:
        print(f"shapeball sim2real: {message}", file=sys.stderr)
        return status

    from shapeball_env.hardware.hardware_config import ConfigError, load_hardware_config

    from .sim2real import LoopConfig, run_loop

    try:
        hw = load_hardware_config(args.hardware)
    except ConfigError as e:
        return fail(e)
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        return fail(f"--out {out} is a file; give a folder")
    if out.is_dir() and any(out.iterdir()) and not args.resume:
        return fail(f"--out {out} holds files; pass --resume to continue that loop, or choose an empty folder")
    if args.init is not None and not Path(args.init).is_file():
        return fail(f"--init {args.init}: no such file (an SB3 model zip, e.g. a shapeball train run's model.zip)")
    try:
        cfg = LoopConfig(
            record_episodes=args.record_episodes,
            record_s=args.record_s,
            fit_evals=args.fit_evals,
            train_timesteps=args.timesteps,
            n_envs=args.n_envs,
            sigmas=args.sigmas,
            eval_trials=args.trials,
            eval_s=args.trial_s,
            seed=args.seed,
        )
    except ValueError as e:
        return fail(e)
    try:
        summary = run_loop(
            hw, out, cfg, args.place_url, log=lambda m: print(f"sim2real: {m}", flush=True), init=args.init
        )
    except KeyboardInterrupt:
        return fail(f"interrupted; continue with --resume --out {out}", 130)
    except (RuntimeError, OSError) as e:  # device, camera, reset failures carry their reason
        return fail(f"{type(e).__name__}: {e}", 1)
    scores = summary["scores"]
    print(json.dumps({where: {p: s["success_rate"] for p, s in by.items()} for where, by in scores.items()}))
    print(f"wrote {out / 'summary.json'}")
    return 0
