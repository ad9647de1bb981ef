"""The emulator's control requests, checked field by field before anything is applied.

``fault_request(body)`` -> keyword arguments of ``DeviceEmulator.inject`` from a POST /fault body
``{"kind", "count", "duration_s", "index"}``; ``place_request(body)`` -> the ``positions`` of a
POST /place body ``{"positions": [[x, y], ...]}`` (pixel, one row per ball); both refuse anything but
a JSON object with those fields. ``inject`` and ``place`` check the values (``check_fault``,
``check_positions``), for HTTP and in-process callers alike. Counts are
non-negative integers (bytes), durations finite and non-negative (s), indices name a ball,
positions are finite and on the surface (0 <= x <= rows, 0 <= y <= cols). A bad field raises
``ValueError`` saying which and what is accepted.
"""

from __future__ import annotations

import math
from numbers import Integral, Real

import numpy as np

FAULT_KINDS = (
    "drop_bytes",
    "corrupt_bytes",
    "stall_reply",
    "disconnect",
    "replug",
    "camera_stall",
    "hide_ball",
    "clear",
)
FAULT_FIELDS = ("kind", "count", "duration_s", "index")


def check_fault(kind, count=0, duration_s=0.0, index=0, n_balls: int = 1) -> None:
    if kind not in FAULT_KINDS:
        raise ValueError(f"unknown fault {kind!r}; choose one of {', '.join(FAULT_KINDS)}")
    if isinstance(count, bool) or not isinstance(count, Integral) or count < 0:
        raise ValueError(f"count must be a non-negative integer (bytes), got {count!r}")
    if (
        isinstance(duration_s, bool)
        or not isinstance(duration_s, Real)
        or not math.isfinite(duration_s)
        or duration_s < 0
    ):
        raise ValueError(f"duration_s must be a finite number >= 0 (s), got {duration_s!r}")
    if isinstance(index, bool) or not isinstance(index, Integral) or not 0 <= int(index) < n_balls:
        raise ValueError(f"index must name a ball, an integer in [0, {n_balls - 1}], got {index!r}")


def check_positions(positions, rows: int, cols: int, n_balls: int) -> np.ndarray:
    try:
        p = np.asarray(positions, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"positions must be [[x, y], ...] in pixel, got {positions!r}") from None
    if p.shape != (n_balls, 2):
        raise ValueError(
            f"positions must be [[x, y], ...] for {n_balls} ball{'s' * (n_balls != 1)}, got shape {p.shape}"
        )
    if not np.all(np.isfinite(p)):
        raise ValueError(f"positions must be finite, got {p.tolist()}")
    if np.any(p < 0) or np.any(p[:, 0] > rows) or np.any(p[:, 1] > cols):
        raise ValueError(
            f"positions must be on the surface, 0 <= x <= {rows} and 0 <= y <= {cols} pixel, got {p.tolist()}"
        )
    return p


def _object(body, allowed: tuple[str, ...]) -> dict:
    if not isinstance(body, dict):
        raise ValueError(f"the body must be a JSON object with fields {', '.join(allowed)}")
    unknown = sorted(set(body) - set(allowed))
    if unknown:
        raise ValueError(f"unknown field(s) {', '.join(unknown)}; accepted: {', '.join(allowed)}")
    return body


def fault_request(body) -> dict:
    body = _object(body, FAULT_FIELDS)
    if "kind" not in body:
        raise ValueError(f"a fault needs a 'kind', one of {', '.join(FAULT_KINDS)}")
    return dict(body)


def place_request(body):
    body = _object(body, ("positions",))
    if "positions" not in body:
        raise ValueError("place needs 'positions': [[x, y], ...] in pixel")
    return body["positions"]
