"""The APF with a learned residual in its own parameters: each ball's bump (Eqs. 9-11) moved and
raised by an action, so that an action of 0 is the APF itself.

Per ball, from the action a = (dx, dy, dh) in [-1, 1]^3: the bump's centre x_rep (Eq. 11) moves by
``radius_px`` * (dx, dy) pixel and its peak h_rep (Eq. 10) changes by ``scale_mm`` * dh mm, clipped to
[0, ``peak_max_mm``]. A ball whose APF bump is off (on the surface with nothing to correct, h_req = 0)
gets a bump centred on itself plus the offset, of peak max(0, ``scale_mm`` * dh). Surfaces in mm.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .batched import BatchedAPF


@dataclass(frozen=True)
class BumpResidual:
    """How far an action of +-1 moves the bump (``radius_px``, pixel) and changes its peak
    (``scale_mm``, mm); ``peak_max_mm`` caps the peak (None: the display's max height)."""

    radius_px: float = 1.0
    scale_mm: float = 5.0
    peak_max_mm: float | None = None

    def __post_init__(self):
        if not self.radius_px > 0 or not self.scale_mm > 0:
            raise ValueError(
                f"radius_px and scale_mm must be > 0 (pixel, mm), got {self.radius_px!r}, {self.scale_mm!r}"
            )
        if self.peak_max_mm is not None and not self.peak_max_mm > 0:
            raise ValueError(f"peak_max_mm must be > 0 mm or None, got {self.peak_max_mm!r}")

    def bumps(
        self, apf: BatchedAPF, positions: np.ndarray, velocities: np.ndarray, desired: np.ndarray, actions: np.ndarray
    ) -> np.ndarray:
        """(B, n, rows, cols) mm: each ball's APF bump with the residual ``actions`` (B, n, 3) applied;
        positions, velocities, desired velocities (B, n, 2) pixel, pixel/s."""
        pos = np.asarray(positions, float).reshape(len(positions), -1, 2)
        a = np.clip(np.asarray(actions, float).reshape(len(pos), pos.shape[1], 3), -1.0, 1.0)
        rep = apf.repulsors(pos, velocities, desired)
        centres = np.where(rep.active[..., None], rep.centres, pos) + self.radius_px * a[..., :2]
        cap = apf.geometry.max_height_mm if self.peak_max_mm is None else self.peak_max_mm
        peaks = np.clip(rep.peaks_mm + self.scale_mm * a[..., 2], 0.0, cap)
        return apf.bumps(centres, peaks)
