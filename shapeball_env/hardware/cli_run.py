"""``shapeball run --hardware CONFIG --policy apf|MODEL --task TASK``: run a policy on the display.

The env is the registered hardware env (the simulated env's class on a ``HardwareDisplay``);
``--n-balls`` picks the multi-ball env. ``--policy`` is anything ``evaluation.policies.load_policy``
accepts (``apf``, a ``shapeball train`` run folder, an SB3 zip). Each episode prints one JSON line
(steps, return, success, final distance, deadline misses, truncation reason); Ctrl-C stops the run,
flattening the surface first. ``--reset-mode`` overrides the config's (apf / wait / none); "apf"
drives the balls to their starts with the reset driver ``plugins.RESET_DRIVERS`` has as "apf"
(baselines' APF), which the display looks up when it is built.
``--view`` serves a live view on 127.0.0.1 (``--view-port``, default any free port; the URL is
logged): the camera image with the tracked balls, their velocities and the goal, the commanded
surface and the loop timing (``hardware.live_view``); it stops with the run. It answers only requests
naming it as 127.0.0.1, localhost or [::1] at its port, plus each ``--view-allow-host NAME[:PORT]``
(say, the name and port of an SSH tunnel's end).
Each episode is recorded (``--record DIR``, default ``runs/hardware/<time>``; ``--no-record`` to
skip) as the evaluation harness's trajectory ``.npz``: ball positions and velocities, commanded and
measured heights per step, ready for ``shapeball sysid --trajectories DIR``. Each file is written
atomically as its episode finishes; the folder is checked writable before the device is touched.
``--allow-list SHA256SUMS`` refuses any model file whose SHA-256 it does not list (as ``shapeball
evaluate --allow-list``: model files are code).
Exit status: 0 done, 1 a device, camera or reset failure (or a recording that could not be saved),
2 a bad argument (a missing or malformed config file or ``--task-params``, a missing policy file or
allow-list, a model the allow-list refuses, an unwritable ``--record``, ``--steps`` / ``--episodes``
below 1, a port outside 0..65535), 130 interrupted; each failure is one line on stderr.
"""

from __future__ import annotations

import argparse
import json
import logging
import signal
import sys
import time
from pathlib import Path

import numpy as np

from ..cli_types import PORT, POSITIVE_INT
from . import needs_hardware_extra


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "run",
        help="run a policy on a physical (or emulated) display",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--hardware", required=True, help="hardware config JSON (port, camera, calibration, colours)")
    p.add_argument(
        "--policy",
        default="apf",
        help="apf, apf-coast (sysid recordings), a shapeball train run folder, or an SB3 model zip",
    )
    p.add_argument(
        "--task", default="position", help="task name (position, obstacle, velocity_field, limit_cycle, ...)"
    )
    p.add_argument(
        "--n-balls", type=POSITIVE_INT, default=None, help="controlled balls (multi-ball env); default: single-ball env"
    )
    p.add_argument("--task-params", default="{}", help="task parameters as JSON, e.g. '{\"goal\": [[6, 4]]}'")
    p.add_argument("--episodes", type=POSITIVE_INT, default=1)
    p.add_argument("--steps", type=POSITIVE_INT, default=260, help="control periods per episode (26 Hz), >= 1")
    p.add_argument("--reset-mode", choices=("apf", "wait", "none"), default=None)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument(
        "--record",
        default=None,
        metavar="DIR",
        help="where to save each episode's trajectory .npz for `shapeball sysid` (default runs/hardware/<time>)",
    )
    p.add_argument("--no-record", action="store_true", help="do not save trajectories")
    p.add_argument(
        "--allow-list",
        default=None,
        metavar="SHA256SUMS",
        help="refuse any model file whose SHA-256 is not listed in this sha256sum-format file",
    )
    p.add_argument("--view", action="store_true", help="serve a live view on 127.0.0.1 while running")
    p.add_argument("--view-port", type=PORT, default=0, help="the live view's port, 1..65535 (0: any free port)")
    p.add_argument(
        "--view-allow-host",
        action="append",
        default=[],
        metavar="NAME[:PORT]",
        help="another Host the live view answers (repeatable; default only 127.0.0.1, localhost, [::1])",
    )
    p.set_defaults(func=run)
    return p


def _jsonable(x):
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, (np.floating, np.integer, np.bool_)):
        return x.item()
    return x


def _missing_policy_file(spec: str) -> str | None:
    """Why ``--policy`` names no policy (a missing file), or None: a policy name, or a path
    (``algo:path`` too; ``.zip`` optional) that exists. The loader reports anything else."""
    from ..evaluation.policies import BUILTIN
    from ..plugins import POLICIES

    if spec.partition(":")[0] in (*BUILTIN, *POLICIES.names()):
        return None
    paths = [Path(spec)] + ([Path(spec.split(":", 1)[1])] if ":" in spec else [])
    if any(p.exists() or p.with_suffix(".zip").exists() for p in paths):
        return None
    return (
        f"--policy {spec!r}: no such file (and not one of {', '.join((*BUILTIN, *POLICIES.names()))}); "
        "give a shapeball train run folder, an SB3 model zip or a policy name"
    )


def _check_record(folder: Path) -> None:
    """OSError unless a file can be written into ``folder`` (created if missing)."""
    import tempfile

    folder.mkdir(parents=True, exist_ok=True)
    with tempfile.NamedTemporaryFile(dir=folder, prefix=".write-check."):
        pass


@needs_hardware_extra
def run(args) -> int:
    from .hardware_config import ConfigError, load_hardware_config

    def fail(message, status: int = 2) -> int:
        print(f"shapeball run: {message}", file=sys.stderr)
        return status

    logging.basicConfig(level=logging.INFO, format="shapeball run: %(message)s")
    try:
        hw = load_hardware_config(args.hardware)
    except ConfigError as e:
        return fail(e)
    if args.reset_mode:
        d = hw.to_dict()
        d["reset"]["mode"] = args.reset_mode
        hw = load_hardware_config(d)
    # everything the run needs besides the device is checked before the device is touched
    try:
        task_params = json.loads(args.task_params)
    except json.JSONDecodeError as e:
        return fail(f"--task-params is not valid JSON ({e}), e.g. '{{\"goal\": [[6, 4]]}}'")
    if not isinstance(task_params, dict):
        return fail(f"--task-params must be a JSON object, got {type(task_params).__name__}")
    why = _missing_policy_file(args.policy)
    if why is not None:
        return fail(why)
    if args.allow_list is not None and not Path(args.allow_list).is_file():
        return fail(f"--allow-list {args.allow_list}: no such file (a sha256sum-format list of model files)")
    record = None if args.no_record else Path(args.record or time.strftime("runs/hardware/%Y%m%d-%H%M%S"))
    made_record = record is not None and not record.exists()
    if record is not None:
        try:
            _check_record(record)
        except OSError as e:
            return fail(f"cannot record into {record} ({e}); choose another --record or pass --no-record")
    try:
        return _run(args, hw, task_params, record, fail)
    finally:
        if made_record and record is not None and record.is_dir() and not any(record.iterdir()):
            record.rmdir()  # nothing recorded: leave no empty folder behind


def _run(args, hw, task_params: dict, record: Path | None, fail) -> int:
    """The episodes on the device (after ``run`` checked the arguments); the exit status."""
    from ..evaluation.harness import record_episode
    from ..evaluation.policies import load_policy
    from .envs import make_hardware_env

    try:
        env = make_hardware_env(hw, args.task, {"task_params": task_params}, n_balls=args.n_balls)
    except (RuntimeError, ValueError) as e:  # no device, no camera, mismatching config
        return fail(f"{type(e).__name__}: {e}", 1)
    view = None
    if args.view:
        from .live_view import LiveView

        try:
            view = LiveView(env.unwrapped.display, args.view_port, allowed_hosts=args.view_allow_host)
        except OSError as e:  # the port is taken
            env.close()
            return fail(
                f"cannot serve the live view on 127.0.0.1:{args.view_port} ({e}); choose another --view-port or 0", 1
            )
    previous = signal.signal(signal.SIGTERM, lambda *_: (_ for _ in ()).throw(KeyboardInterrupt()))
    try:
        try:
            policy = load_policy(args.policy, env, allow_list=args.allow_list)
        except (OSError, ValueError, TypeError, ImportError) as e:  # not a model, not allowed, unknown algorithm
            return fail(e)
        env_id = getattr(env.spec, "id", None) or args.task
        for ep in range(args.episodes):
            info: dict = {}

            def on_step(step_info, info=info):
                info.clear(), info.update(step_info)
                if view is not None:
                    view.set_goals(step_info.get("goals"))

            meta = {"policy": args.policy, "env_id": env_id, "episode": ep, "hardware": str(args.hardware)}
            traj = record_episode(env, policy, args.seed + ep, max_steps=args.steps, on_step=on_step, meta=meta)
            path = None if record is None else record / f"episode_{ep:03d}.npz"
            if path is not None:
                try:
                    traj.save(path)  # atomically, as each episode finishes
                except OSError as e:
                    return fail(f"cannot save {path} ({e}); the episodes before it are in {record}", 1)
            steps, total = len(traj.actions), float(traj.rewards.sum())
            terminated, truncated = bool(traj.meta.get("terminated")), bool(traj.meta.get("truncated"))
            hwinfo = info.get("hardware", {})
            print(
                json.dumps(
                    {
                        "episode": ep,
                        "steps": steps,
                        "return": total,
                        "is_success": _jsonable(info.get("is_success")),
                        "distance_to_goal": _jsonable(info.get("distance_to_goal")),
                        "terminated": terminated,
                        "truncated": truncated,
                        "truncated_reason": info.get("truncated_reason"),
                        "deadline_misses": hwinfo.get("deadline_misses"),
                        "worst_lateness_s": hwinfo.get("worst_lateness_s"),
                        "device_faults": hwinfo.get("device_faults"),
                        "camera_fps": hwinfo.get("camera_fps"),
                        "recorded": None if path is None else str(path),
                    }
                ),
                flush=True,
            )
    except KeyboardInterrupt:
        print("shapeball run: interrupted; surface flattened", file=sys.stderr)
        return 130
    except RuntimeError as e:  # link, camera, device faults and failed resets carry their reason
        return fail(f"{type(e).__name__}: {e}", 1)
    finally:
        if view is not None:
            view.close()
        env.close()
        signal.signal(signal.SIGTERM, previous)
    return 0
