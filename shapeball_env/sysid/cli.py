"""``shapeball sysid``: fit the physical model to recorded episodes and write an env config.

Example: record the APF on a uniform velocity field at 5 pixel/s, and ``apf-coast`` (the APF for 1 s,
then a flat skin on which the ball coasts, decelerated by the losses alone) on fields at 2 and 8 pixel/s,
one episode each (speeds far apart tell the damping, which grows with the speed, from the rolling
resistance, which does not), then fit::

    mkdir rec
    for run in "apf 5" "apf-coast 2" "apf-coast 8"; do
        set -- $run
        shapeball evaluate --policy $1 --task ShapeBallVelocityField-v2 --episodes 1 \\
            --options '{"speed": '$2'}' --out ev_$1_$2
        cp ev_$1_$2/trajectories/$1_000.npz rec/$1_$2.npz
    done
    shapeball sysid --trajectories rec --out my.json
    python -c "import gymnasium as gym, json; gym.make('ShapeBall-v2', config=json.load(open('my.json')))"

On a display: ``shapeball run --hardware cal.json --policy apf --task velocity_field --task-params
'{"speed": 5}' --episodes 1 --record hw5``, likewise ``--policy apf-coast`` at 2 and 8, then the three
``episode_000.npz`` copied into one folder under distinct names.

Prints each fitted parameter with its 1-sigma uncertainty and the residuals; writes the config to
``--out`` and the fit (values, sigma, residuals) beside it as ``<out>.fit.json`` (each atomically).

Every recording is checked before the fit (``sysid/recordings.py``): a file that is not a readable
trajectory archive, of another display geometry, with no control step or with a non-finite value is
refused naming the file, the episode, the array and the step. Samples where the ball was not visible
are left out of the ball fit (with a warning giving their count). The recordings may hold at most
``--max-steps`` control steps and decompress to at most ``--max-mib`` MiB; ``--out`` is checked
before the fit.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import warnings
from pathlib import Path

from ..atomic_file import write_text_atomically
from .fit import LOSS_WINDOW_STEPS
from .recordings import MAX_BYTES, MAX_STEPS


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "sysid",
        help="fit the physical parameters to recorded episodes",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--trajectories", required=True, help="folder of recorded episodes (*.npz)")
    p.add_argument("--out", required=True, help="the env config to write (JSON)")
    p.add_argument("--config", default=None, help="JSON env config the recordings ran under (skin kernel, size)")
    p.add_argument(
        "--window-steps", type=int, default=13, help="replay window of the camera-latency scan (control steps)"
    )
    p.add_argument(
        "--loss-window-steps",
        type=int,
        default=LOSS_WINDOW_STEPS,
        help=f"replay window the losses are fitted on (control steps, default {LOSS_WINDOW_STEPS})",
    )
    p.add_argument(
        "--max-delay-steps", type=int, default=6, help="longest actuator delay tried (control periods, default 6)"
    )
    p.add_argument(
        "--max-shift-steps", type=int, default=8, help="longest camera latency tried (control periods, default 8)"
    )
    p.add_argument(
        "--evals",
        type=int,
        default=100,
        help="objective evaluations per search (default 100; fewer: a faster fit, a wider sigma)",
    )
    p.add_argument(
        "--max-steps",
        type=int,
        default=MAX_STEPS,
        help=f"most control steps the recordings may hold, all episodes together (default {MAX_STEPS})",
    )
    p.add_argument(
        "--max-mib",
        type=float,
        default=MAX_BYTES / 2**20,
        help=f"most MiB the recordings may decompress to (default {MAX_BYTES / 2**20:.0f})",
    )
    p.add_argument(
        "--start-velocity",
        choices=("auto", "fitted", "recorded"),
        default="fitted",
        help="each ball window's start velocity: fitted (default: a tracker's filtered velocities lag the ball, a "
        "simulator's true ones jitter on the skin's contacts), recorded, or auto: recorded only where the "
        "recordings say they are true (cheaper; for recordings of the analytic model itself)",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    p.set_defaults(func=run)
    return p


def run(args) -> int:
    def fail(message, code: int = 2) -> int:
        print(f"shapeball sysid: {message}", file=sys.stderr)
        return code

    for flag, steps in (("--window-steps", args.window_steps), ("--loss-window-steps", args.loss_window_steps)):
        if steps < 1:
            return fail(f"{flag} must be >= 1 control step, got {steps}")
    if args.max_steps < 1:
        return fail(f"--max-steps must be >= 1, got {args.max_steps}")
    for flag, value, low in (
        ("--max-delay-steps", args.max_delay_steps, 0),
        ("--max-shift-steps", args.max_shift_steps, 0),
        ("--evals", args.evals, 8),
    ):
        if value < low:
            return fail(f"{flag} must be >= {low}, got {value}")
    if not args.max_mib > 0:
        return fail(f"--max-mib must be > 0, got {args.max_mib}")
    try:
        import cma  # noqa: F401
    except ImportError:
        return fail("the fit needs the cma package: pip install 'shapeball[calib]'")
    from ..envs.env_config import env_config
    from .fit import fit
    from .recordings import RecordingError, load_recordings

    base = None
    if args.config:
        try:
            cfg = json.loads(args.config)
            if not isinstance(cfg, dict):
                raise ValueError(f"must be a JSON object, got {type(cfg).__name__}")
            base = env_config(cfg).display_config()
        except (ValueError, TypeError) as e:
            return fail(f"--config: {e}")
    out = Path(args.out)
    problem = _unwritable(out)
    if problem:
        return fail(f"--out {out}: {problem}")
    try:
        trajs = load_recordings(args.trajectories, args.max_steps, int(args.max_mib * 2**20))
    except RecordingError as e:
        return fail(e)
    except MemoryError:
        return fail(f"{args.trajectories}: the recordings do not fit in memory; lower --max-mib or fit fewer")
    if not trajs:
        return fail(f"no *.npz episodes in {args.trajectories}")
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            fit_v = {"auto": None, "fitted": True, "recorded": False}[args.start_velocity]
            result = fit(
                trajs,
                base,
                args.window_steps,
                args.max_delay_steps,
                args.max_shift_steps,
                args.evals,
                progress=not args.no_progress,
                fit_start_velocity=fit_v,
                loss_window_steps=args.loss_window_steps,
            )
    except KeyboardInterrupt:
        return fail("interrupted; nothing written", 130)
    except (ValueError, TypeError) as e:
        return fail(e)
    except MemoryError:
        return fail("the fit ran out of memory; fit fewer or shorter episodes")
    for w in caught:
        print(f"shapeball sysid: warning: {w.message}", file=sys.stderr)
    print(f"fitted to {len(trajs)} episode(s):\n{result.table()}")
    fit_json = {"values": result.values, "sigma": result.sigma, "residuals": result.residuals}
    try:
        write_text_atomically(out, json.dumps(result.config(), indent=1) + "\n")
        write_text_atomically(out.with_name(out.name + ".fit.json"), json.dumps(fit_json, indent=1) + "\n")
    except OSError as e:
        return fail(f"cannot write {out}: {e.strerror or e}")
    print(f"wrote {out}")
    return 0


def _unwritable(out: Path) -> str | None:
    """Why ``out`` (and ``<out>.fit.json`` beside it) cannot be written (None: they can; the folder is
    created)."""
    if out.is_dir():
        return "is a folder; give a file name (e.g. my.json)"
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        tempfile.TemporaryFile(dir=out.parent).close()
    except OSError as e:
        return f"cannot write there ({e.strerror or e})"
    return None
