"""``shapeball emulate``: run the device emulator until Ctrl-C / SIGTERM (or ``--seconds``).

Prints one JSON line on stdout: the pty path (``port``), the camera stream URL, and the control
URLs (GET ``status``; POST JSON to ``fault`` {"kind", "count", "duration_s", "index"} or ``place``
{"positions"}). ``--write-config PATH`` saves a host hardware config for it with the emulator's true
camera calibration (``shapeball calibrate`` recovers it from the markers). ``--lockstep``: the
host's commands drive the simulation (one control period per command; the written config makes the
host wait for each command's frames), for tests that must not depend on the machine's load.
``--physics FILE.json``: the display's physical model, which the host is not told: the ``display`` /
``sensing`` sections an env config takes (actuator delay, lag, top speed, gain spread, dissipation,
skin kernel; camera latency and position noise; ``emulator/physics.py``), simulated on PyBullet;
neither the stdout line, the status endpoint nor the written config mentions it. A bad argument
(a count below 1, ``--obstacles`` or ``--noise`` below 0, a period or slew limit not above 0, NaN or inf,
an unknown preset, a ``--start`` off the rows x cols surface, a ``--physics`` file that is unreadable or
not a valid model) or an unwritable ``--write-config`` is one
line on stderr and exit status 2, before the emulator starts.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import threading
from pathlib import Path

import numpy as np

from ..cli_types import FINITE, NONNEGATIVE, NONNEGATIVE_INT, POSITIVE, POSITIVE_INT
from ..config import PRESETS
from ..display import on_surface
from . import needs_hardware_extra


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "emulate",
        help="run a device emulator: serial protocol on a pty + MJPEG camera on 127.0.0.1",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "--balls", type=POSITIVE_INT, default=1, help="controlled balls (colours in config.BALL_COLOURS order)"
    )
    p.add_argument("--obstacles", type=NONNEGATIVE_INT, default=0, help="static white obstacle balls after them")
    p.add_argument(
        "--start", type=str, default=None, help="ball positions in pixel, 'x,y;x,y' (default: on the diagonal)"
    )
    p.add_argument("--preset", choices=sorted(PRESETS), default="fast", help="simulator fidelity preset")
    p.add_argument(
        "--frames-per-control", type=POSITIVE_INT, default=2, help="camera frames per control period (26 Hz)"
    )
    p.add_argument("--max-slew-mm", type=POSITIVE, default=8.0, help="device slew limit per control period, mm")
    p.add_argument("--watchdog-s", type=POSITIVE, default=0.25, help="device watchdog period, s (> 0)")
    p.add_argument("--noise", type=NONNEGATIVE, default=0.0, help="camera pixel noise std (0-255 scale, >= 0)")
    p.add_argument("--k1", type=FINITE, default=0.0, help="radial lens distortion k1")
    p.add_argument("--tilt", type=FINITE, default=0.04, help="camera keystone (0: straight down)")
    p.add_argument("--size", type=str, default="480x400", help="camera frame WIDTHxHEIGHT")
    p.add_argument(
        "--lockstep",
        action="store_true",
        help="the host's commands drive the simulation, one control period each (for tests)",
    )
    p.add_argument(
        "--physics",
        type=str,
        default=None,
        metavar="FILE.json",
        help='the display\'s physical model, hidden from the host: {"display": {...}, "sensing": {...}}',
    )
    p.add_argument("--seed", type=int, default=0, help="seed of the device's actuator gains and camera noise")
    p.add_argument("--seconds", type=NONNEGATIVE, default=None, help="stop after this long, s")
    p.add_argument("--write-config", type=str, default=None, help="save a host hardware config (JSON) here")
    p.set_defaults(func=run)
    return p


def _size(text: str) -> tuple[int, int]:
    try:
        width, height = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise ValueError(f"--size must be WIDTHxHEIGHT in pixels, e.g. 480x400, got {text!r}") from None
    if width < 16 or height < 16:
        raise ValueError(f"--size must be at least 16x16 pixels, got {text!r}")
    return width, height


def _start(text: str | None, n_balls: int, rows: int, cols: int) -> list | None:
    """Ball positions (pixel) from 'x,y;x,y': one finite point on the rows x cols surface per ball."""
    if text is None:
        return None
    try:
        start = [[float(v) for v in pt.split(",")] for pt in text.split(";")]
    except ValueError:
        start = []
    if len(start) != n_balls or any(len(p) != 2 for p in start) or not np.isfinite(start).all():
        raise ValueError(
            f"--start must be 'x,y' in pixel for each of the {n_balls} balls, separated by ';', got {text!r}"
        )
    off = np.flatnonzero(~on_surface(np.asarray(start), rows, cols))
    if len(off):
        raise ValueError(
            f"--start puts ball(s) {off.tolist()} off the surface: each x must be in [0, {rows}] "
            f"and y in [0, {cols}] pixel, got {text!r}"
        )
    return start


def _check_writable(path: str | None) -> None:
    parent = Path(path).resolve().parent if path else None
    if parent is not None and not (parent.is_dir() and os.access(parent, os.W_OK)):
        raise ValueError(f"cannot write {path}: {parent} is not a writable folder")


@needs_hardware_extra
def run(args) -> int:
    from .emulator.device import DeviceEmulator, EmulatorConfig, host_config
    from .emulator.physics import load_physics
    from .hardware_config import load_hardware_config, save_hardware_config

    try:
        width, height = _size(args.size)
        start = _start(args.start, args.balls + args.obstacles, EmulatorConfig.rows, EmulatorConfig.cols)
        _check_writable(args.write_config)
        physics = load_physics(args.physics)
        physics.sim_config(
            args.preset,
            EmulatorConfig.control_period_s / args.frames_per_control,
            rows=EmulatorConfig.rows,
            cols=EmulatorConfig.cols,
            max_height_mm=EmulatorConfig.max_height_mm,
        )
    except ValueError as e:
        print(f"shapeball emulate: {e}", file=sys.stderr)
        return 2
    emu = DeviceEmulator(
        EmulatorConfig(
            n_balls=args.balls,
            n_obstacles=args.obstacles,
            start_px=start,
            preset=args.preset,
            frames_per_control=args.frames_per_control,
            max_slew_mm=args.max_slew_mm,
            watchdog_s=args.watchdog_s,
            noise_std=args.noise,
            k1=args.k1,
            tilt=args.tilt,
            width=width,
            height=height,
            lockstep=args.lockstep,
            physics=physics,
            seed=args.seed,
        )
    )
    stop = threading.Event()
    previous = {s: signal.signal(s, lambda *_: stop.set()) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        if args.write_config:
            save_hardware_config(load_hardware_config(host_config(emu)), args.write_config)
        base = emu.server.url
        print(
            json.dumps(
                {
                    "port": emu.port,
                    "stream_url": emu.stream_url,
                    "status_url": f"{base}/status",
                    "fault_url": f"{base}/fault",
                    "place_url": f"{base}/place",
                    "config": args.write_config,
                }
            ),
            flush=True,
        )
        stop.wait(args.seconds)
    finally:
        emu.close()
        for s, handler in previous.items():
            signal.signal(s, handler)
    print(
        json.dumps({"stopped": True, **{k: v for k, v in emu.status().items() if not isinstance(v, list)}}),
        file=sys.stderr,
    )
    return 0
