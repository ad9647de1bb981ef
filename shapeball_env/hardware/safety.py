"""Host-side safety, applied to every height command before any byte is written.

``SafetyLimiter.limit``: reject non-finite values, clamp to [0, max_height_mm], then limit each
actuator's change to ``max_slew_mm`` per control period relative to the previous command sent, and
round to the protocol's 0.01 mm resolution (on the grid, so the device's own check sees exactly
these values). ``flat_ramp`` yields the commands that bring the surface to 0 mm at the slew limit
(at most ceil(max_height / max_slew) periods).
"""

from __future__ import annotations

import math

import numpy as np

from .protocol import HEIGHT_LSB_MM, quantize_mm


class SafetyLimiter:
    """Clamp + slew limit. ``last_mm`` is the command the device last received (starts flat)."""

    def __init__(self, shape: tuple[int, int], max_height_mm: float, max_slew_mm: float):
        if max_height_mm <= 0 or max_slew_mm <= 0:
            raise ValueError("max_height_mm and max_slew_mm must be > 0")
        # limits on the protocol grid, rounded inwards
        self.max_height_mm = math.floor(max_height_mm / HEIGHT_LSB_MM + 1e-9) * HEIGHT_LSB_MM
        self.max_slew_mm = max(math.floor(max_slew_mm / HEIGHT_LSB_MM + 1e-9), 1) * HEIGHT_LSB_MM
        self.shape = tuple(shape)
        self.last_mm = np.zeros(self.shape)
        self.clamped_total = 0
        self.slew_limited_total = 0

    def limit(self, heights_mm: np.ndarray) -> tuple[np.ndarray, int, int]:
        """(safe command mm, entries clamped to range, entries slew-limited); ValueError on bad input."""
        h = np.asarray(heights_mm, dtype=float)
        if h.shape != self.shape:
            raise ValueError(f"height command must have shape {self.shape}, got {h.shape}")
        if not np.all(np.isfinite(h)):
            raise ValueError("height command contains NaN or inf; nothing was sent")
        clamped = np.clip(h, 0.0, self.max_height_mm)
        n_clamped = int(np.count_nonzero(clamped != h))
        lo, hi = self.last_mm - self.max_slew_mm, self.last_mm + self.max_slew_mm
        slewed = np.clip(clamped, lo, hi)
        n_slew = int(np.count_nonzero(slewed != clamped))
        safe = np.clip(quantize_mm(slewed), np.maximum(quantize_mm(lo), 0.0), np.minimum(quantize_mm(hi), self.max_height_mm))
        self.clamped_total += n_clamped
        self.slew_limited_total += n_slew
        return safe, n_clamped, n_slew

    def accept(self, sent_mm: np.ndarray) -> None:
        """Record what the device received (call after a successful write)."""
        self.last_mm = np.array(sent_mm, dtype=float)

    def reset(self, current_mm: np.ndarray | None = None) -> None:
        """Forget history: the device's command is ``current_mm`` (default flat, e.g. after its watchdog fired)."""
        self.last_mm = np.zeros(self.shape) if current_mm is None else quantize_mm(current_mm)

    def flat_ramp(self):
        """Commands from ``last_mm`` down to flat at the slew limit (empty if already flat).
        Each is computed from the last accepted command, so call ``accept`` between them."""
        for _ in range(self.periods_to_flat() + 1):
            if not np.any(self.last_mm > 0):
                return
            yield self.limit(np.zeros(self.shape))[0]

    def periods_to_flat(self) -> int:
        return int(math.ceil(float(self.last_mm.max(initial=0.0)) / self.max_slew_mm - 1e-9))
