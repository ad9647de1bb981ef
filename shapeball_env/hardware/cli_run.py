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
measured heights per step, ready for ``shapeball sysid --trajectories DIR``.
Exit status: 0 done, 1 a device, camera or reset failure, 2 a missing or malformed config file,
130 interrupted; each failure is one line on stderr.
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

from . import needs_hardware_extra


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "run",
        help="run a policy on a physical (or emulated) display",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--hardware", required=True, help="hardware config JSON (port, camera, calibration, colours)")
    p.add_argument("--policy", default="apf", help="apf, a shapeball train run folder, or an SB3 model zip")
    p.add_argument(
        "--task", default="position", help="task name (position, obstacle, velocity_field, limit_cycle, ...)"
    )
    p.add_argument(
        "--n-balls", type=int, default=None, help="controlled balls (multi-ball env); default: single-ball env"
    )
    p.add_argument("--task-params", default="{}", help="task parameters as JSON, e.g. '{\"goal\": [[6, 4]]}'")
    p.add_argument("--episodes", type=int, default=1)
    p.add_argument("--steps", type=int, default=260, help="control periods per episode (26 Hz)")
    p.add_argument("--reset-mode", choices=("apf", "wait", "none"), default=None)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument(
        "--record",
        default=None,
        metavar="DIR",
        help="where to save each episode's trajectory .npz for `shapeball sysid` (default runs/hardware/<time>)",
    )
    p.add_argument("--no-record", action="store_true", help="do not save trajectories")
    p.add_argument("--view", action="store_true", help="serve a live view on 127.0.0.1 while running")
    p.add_argument("--view-port", type=int, default=0, help="the live view's port (0: any free port)")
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


@needs_hardware_extra
def run(args) -> int:
    from ..evaluation.harness import record_episode
    from ..evaluation.policies import load_policy
    from .envs import make_hardware_env
    from .hardware_config import ConfigError, load_hardware_config

    logging.basicConfig(level=logging.INFO, format="shapeball run: %(message)s")
    try:
        hw = load_hardware_config(args.hardware)
    except ConfigError as e:
        print(f"shapeball run: {e}", file=sys.stderr)
        return 2
    if args.reset_mode:
        d = hw.to_dict()
        d["reset"]["mode"] = args.reset_mode
        hw = load_hardware_config(d)
    try:
        env = make_hardware_env(hw, args.task, {"task_params": json.loads(args.task_params)}, n_balls=args.n_balls)
    except (RuntimeError, ValueError) as e:  # no device, no camera, mismatching config
        print(f"shapeball run: {type(e).__name__}: {e}", file=sys.stderr)
        return 1
    view = None
    if args.view:
        from .live_view import LiveView

        try:
            view = LiveView(env.unwrapped.display, args.view_port, allowed_hosts=args.view_allow_host)
        except OSError as e:  # the port is taken
            env.close()
            print(
                f"shapeball run: cannot serve the live view on 127.0.0.1:{args.view_port} ({e}); "
                "choose another --view-port or 0",
                file=sys.stderr,
            )
            return 1
    previous = signal.signal(signal.SIGTERM, lambda *_: (_ for _ in ()).throw(KeyboardInterrupt()))
    try:
        policy = load_policy(args.policy, env)
        record = None if args.no_record else Path(args.record or time.strftime("runs/hardware/%Y%m%d-%H%M%S"))
        env_id = getattr(env.spec, "id", None) or args.task
        for ep in range(args.episodes):
            info: dict = {}

            def on_step(step_info, info=info):
                info.clear(), info.update(step_info)
                if view is not None:
                    view.set_goals(step_info.get("goals"))

            meta = {"policy": args.policy, "env_id": env_id, "episode": ep, "hardware": str(args.hardware)}
            traj = record_episode(env, policy, args.seed + ep, max_steps=args.steps, on_step=on_step, meta=meta)
            if record is not None:
                traj.save(record / f"episode_{ep:03d}.npz")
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
                        "recorded": None if record is None else str(record / f"episode_{ep:03d}.npz"),
                    }
                ),
                flush=True,
            )
    except KeyboardInterrupt:
        print("shapeball run: interrupted; surface flattened", file=sys.stderr)
        return 130
    except RuntimeError as e:  # link, camera, device faults and failed resets carry their reason
        print(f"shapeball run: {type(e).__name__}: {e}", file=sys.stderr)
        return 1
    finally:
        if view is not None:
            view.close()
        env.close()
        signal.signal(signal.SIGTERM, previous)
    return 0
