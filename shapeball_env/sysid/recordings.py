"""Recorded episodes for ``sysid``, checked before any fit: a bad file is one ``RecordingError`` naming it.

``load_recordings(folder)`` reads every ``*.npz`` of ``folder`` (the format of ``evaluation.trajectory``)
after checking, from the zip headers alone, that each is an archive whose arrays fit in
``max_bytes`` once decompressed (all files together); then ``check_recording`` checks each episode:
the arrays sysid reads are there, of one display geometry (rows x cols actuators, one control
period), at least one control step, ``max_steps`` control steps in all, and finite values in the
commands and heights (mm), and in the ball positions (pixel) and velocities (pixel/s) wherever the
ball was visible. Samples where the ball was not visible (``visible`` false: the tracker holds its
last position) are masked out of the ball fit by ``fit``. ``meta["sensing"]`` (``Display.sensing_metadata``:
whether the velocities are true, filtered or estimated, the camera rate, latency and noise where known)
tells ``fit`` whether it may start its ball windows from the recorded velocities.
"""

from __future__ import annotations

import json
import math
import os
import zipfile
import zlib
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ..evaluation.trajectory import _ARRAYS, FORMAT, Trajectory

MAX_STEPS = 100_000
"""Most control steps (all episodes together) a fit takes without being told more (about 1 h at 26 Hz)."""
MAX_BYTES = 512 * 2**20
"""Most bytes the recordings may decompress to (all files together) without being told more."""
SYSID_ARRAYS = ("time_s", "positions", "velocities", "visible", "heights_mm", "commands_mm", "lost", "obstacles")


class RecordingError(ValueError):
    """A recording sysid cannot fit; the message names the file, episode, array and step."""


def load_recordings(
    folder: str | os.PathLike, max_steps: int = MAX_STEPS, max_bytes: int = MAX_BYTES
) -> list[Trajectory]:
    """Every ``*.npz`` episode in ``folder``, checked (module docstring); RecordingError if one is bad."""
    folder = Path(folder)
    if not folder.is_dir():
        raise RecordingError(f"{folder}: no such folder" if not folder.exists() else f"{folder}: not a folder")
    paths = sorted(p for p in folder.glob("*.npz"))
    total = 0
    for p in paths:
        total += _decompressed_bytes(p)
        if total > max_bytes:
            raise RecordingError(
                f"{p}: the recordings decompress to more than {max_bytes / 2**20:.0f} MiB; fit fewer episodes "
                f"or raise the limit (--max-mib)"
            )
    trajs = [_load(p) for p in paths]
    check_recordings(trajs, [str(p) for p in paths], max_steps)
    return trajs


def check_recordings(trajs: Sequence[Trajectory], names: Sequence[str] | None = None, max_steps: int = MAX_STEPS):
    """RecordingError unless every episode is one sysid can fit (one geometry, finite, long enough)."""
    names = list(names) if names is not None else [f"recording {i}" for i in range(len(trajs))]
    total = 0
    for i, (t, name) in enumerate(zip(trajs, names)):
        check_recording(t, name, trajs[0] if i else None)
        total += t.n_steps
        if total > max_steps:
            raise RecordingError(
                f"{name}: the recordings hold more than {max_steps} control steps; fit fewer episodes or raise "
                "the limit (--max-steps)"
            )


def check_recording(t: Trajectory, name: str, first: Trajectory | None = None) -> None:
    """RecordingError unless ``t`` is fit for sysid; ``first``: an episode it must share the geometry with."""
    where = f"{name} (episode {t.meta.get('episode', '?')})" if isinstance(t.meta, dict) else name
    if not isinstance(t.meta, dict):
        raise RecordingError(f"{name}: meta must be a JSON object, got {type(t.meta).__name__}")
    try:
        arrays = {k: np.asarray(getattr(t, k)) for k in SYSID_ARRAYS}
    except (TypeError, ValueError) as e:
        raise RecordingError(f"{where}: unreadable arrays ({e})") from None
    for k, a in arrays.items():
        if k in ("visible", "lost"):
            if a.dtype != bool:
                raise RecordingError(f"{where}: {k} must be bool, got {a.dtype}")
        elif not np.issubdtype(a.dtype, np.number) or np.issubdtype(a.dtype, np.complexfloating):
            raise RecordingError(f"{where}: {k} must hold numbers, got {a.dtype}")
    T = len(arrays["time_s"]) - 1 if arrays["time_s"].ndim == 1 else -1
    if T < 1:
        raise RecordingError(f"{where}: time_s has {T + 1} entries; an episode needs at least 1 control step")
    C, H, P = arrays["commands_mm"], arrays["heights_mm"], arrays["positions"]
    if C.ndim != 3 or C.shape[0] != T:
        raise RecordingError(f"{where}: commands_mm has shape {C.shape}, expected ({T}, rows, cols)")
    shape = C.shape[1:]
    rows, cols = t.meta.get("rows", shape[0]), t.meta.get("cols", shape[1])
    if (rows, cols) != shape:
        raise RecordingError(f"{where}: meta says {rows} x {cols} actuators, commands_mm has {shape[0]} x {shape[1]}")
    n = P.shape[1] if P.ndim == 3 else 0
    expected = {
        "heights_mm": (T + 1, *shape),
        "positions": (T + 1, n, 2),
        "velocities": (T + 1, n, 2),
        "visible": (T + 1, n),
    }
    if P.ndim != 3 or n < 1 or P.shape[2] != 2:
        raise RecordingError(f"{where}: positions has shape {P.shape}, expected ({T + 1}, balls >= 1, 2)")
    for k, s in expected.items():
        if arrays[k].shape != s:
            raise RecordingError(f"{where}: {k} has shape {arrays[k].shape}, expected {s}")
    L = arrays["lost"]
    if L.size and (L.ndim != 2 or L.shape[0] != T + 1):
        raise RecordingError(f"{where}: lost has shape {L.shape}, expected ({T + 1}, agents)")
    obst = arrays["obstacles"]
    if obst.ndim != 2 or obst.shape[1:] != (2,) or len(obst) > n - 1:
        raise RecordingError(f"{where}: obstacles has shape {obst.shape}, expected (k <= {n - 1}, 2)")
    period = t.meta.get("control_period_s", 1 / 26)
    if not isinstance(period, (int, float)) or isinstance(period, bool) or not (0 < period < math.inf):
        raise RecordingError(f"{where}: meta control_period_s must be a number of seconds > 0, got {period!r}")
    max_h = t.meta.get("max_height_mm", 20.0)
    if not isinstance(max_h, (int, float)) or isinstance(max_h, bool) or not (0 < max_h < math.inf):
        raise RecordingError(f"{where}: meta max_height_mm must be a number of mm > 0, got {max_h!r}")
    if first is not None:
        ref = (first.commands_mm.shape[1:], first.meta.get("control_period_s", 1 / 26))
        if shape != ref[0] or not math.isclose(period, ref[1]):
            raise RecordingError(
                f"{where}: {shape[0]} x {shape[1]} actuators at {period:g} s per step, the first episode "
                f"{ref[0][0]} x {ref[0][1]} at {ref[1]:g} s: fit one display at one control period at a time"
            )
    seen = arrays["visible"]
    for k, a, mask in (
        ("commands_mm", C, None),
        ("heights_mm", H, None),
        ("positions", P, seen),
        ("velocities", arrays["velocities"], seen),
        ("obstacles", obst, None),
        ("time_s", arrays["time_s"], None),
    ):
        bad = ~np.isfinite(a)
        if mask is not None:
            bad &= mask[..., None]
        if bad.any():
            idx = np.argwhere(bad)[0]
            step = f"step {idx[0]}" if k != "obstacles" else f"obstacle {idx[0]}"
            raise RecordingError(
                f"{where}: {k} holds {int(bad.sum())} non-finite value(s), the first {a[tuple(idx)]} at {step}"
            )


def _decompressed_bytes(path: Path) -> int:
    """What ``path``'s members decompress to, from the zip headers (nothing is decompressed)."""
    try:
        with zipfile.ZipFile(path) as z:
            return sum(i.file_size for i in z.infolist())
    except (zipfile.BadZipFile, OSError, EOFError, ValueError) as e:
        raise RecordingError(f"{path}: not a readable .npz archive ({e})") from None


def _load(path: Path) -> Trajectory:
    """One episode; RecordingError (naming the file) for anything but a readable trajectory archive."""
    try:
        with np.load(path, allow_pickle=False) as z:
            keys = set(z.files)
            fmt = str(z["format"]) if "format" in keys else None
            if fmt != FORMAT:
                raise RecordingError(f"{path}: not a {FORMAT} recording (format={fmt!r})")
            missing = [k for k in ("meta", *SYSID_ARRAYS) if k not in keys]
            if missing:
                raise RecordingError(f"{path}: missing array(s) {', '.join(missing)}")
            arrays = {k: z[k] if k in keys else np.zeros(0) for k in _ARRAYS}
            meta_text = str(z["meta"])
    except RecordingError:
        raise
    except (OSError, ValueError, EOFError, KeyError, zipfile.BadZipFile, zipfile.LargeZipFile, zlib.error) as e:
        raise RecordingError(f"{path}: not a readable .npz archive ({type(e).__name__}: {e})") from None
    try:
        meta = json.loads(meta_text)
    except ValueError as e:
        raise RecordingError(f"{path}: meta is not JSON ({e})") from None
    if not isinstance(meta, dict):
        raise RecordingError(f"{path}: meta must be a JSON object, got {type(meta).__name__}")
    return Trajectory(**arrays, meta=meta)
