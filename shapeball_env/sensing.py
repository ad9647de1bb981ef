"""Camera-like sensing shared by the simulator and the hardware tracker.

``WeightedVelocityFilter`` is the paper's velocity estimate (Eqs. 26-28); ``CameraSensor`` turns
true ball states sampled at the camera rate into what a camera delivers (noise, latency, filtered
velocity). Units: pixel, pixel/s, s.
"""

from __future__ import annotations

from collections import deque

import numpy as np

from .config import SensingConfig

PAPER_WEIGHTS = np.array([1.0, 0.917, 0.833, 0.75, 0.667, 0.584, 0.5, 0.417, 0.334, 0.25])
"""Eq. (28): weights W[1..10], applied to the newest finite difference first (NOTES.md item 8)."""


class WeightedVelocityFilter:
    """Eq. (26)-(27): v[k] = (x[k] - x[k-1]) f_s, smoothed by a weighted mean of the last 10.

    Until 10 differences exist, the mean runs over those there are (weights renormalised); before
    the second sample it reports zero velocity.
    """

    def __init__(self, rate_hz: float, weights: np.ndarray = PAPER_WEIGHTS):
        if rate_hz <= 0:
            raise ValueError("rate_hz must be > 0")
        self.rate_hz = float(rate_hz)
        self.weights = np.asarray(weights, dtype=float)
        self._diffs: deque[np.ndarray] = deque(maxlen=len(self.weights))
        self._last: np.ndarray | None = None

    def reset(self) -> None:
        self._diffs.clear()
        self._last = None

    def update(self, positions: np.ndarray) -> np.ndarray:
        """Add one sample of positions (n, 2) pixel; return the smoothed velocities (n, 2) pixel/s."""
        positions = np.asarray(positions, dtype=float)
        if self._last is not None:
            self._diffs.appendleft((positions - self._last) * self.rate_hz)
        self._last = positions.copy()
        if not self._diffs:
            return np.zeros_like(positions)
        w = self.weights[: len(self._diffs)]
        return np.tensordot(w, np.stack(self._diffs), axes=1) / w.sum()


class CameraSensor:
    """What a camera sees of true ball states sampled at ``camera_hz``.

    Each sample gets Gaussian noise (``noise_px``); the sample delivered is ``latency_s`` old
    (rounded to whole samples); velocities are Eq. (26-28) estimates from the delivered samples
    when ``velocity_filter`` is on, else the true velocities at the delivered instant.
    """

    def __init__(self, config: SensingConfig):
        self.config = config
        self._delay = int(round(config.latency_s * config.camera_hz))
        self._queue: deque = deque(maxlen=self._delay + 1)
        self._filter = WeightedVelocityFilter(config.camera_hz)
        self._rng = np.random.default_rng()
        self._out: tuple[np.ndarray, np.ndarray, float] | None = None

    def reset(self, rng: np.random.Generator, t: float, positions: np.ndarray, velocities: np.ndarray):
        self._rng = rng
        self._queue.clear()
        self._filter.reset()
        self._out = None
        self.sample(t, positions, velocities)

    def sample(self, t: float, positions: np.ndarray, velocities: np.ndarray) -> None:
        """Record one camera frame of the true state at time t (s)."""
        noisy = (
            positions + self._rng.normal(0.0, self.config.noise_px, positions.shape)
            if self.config.noise_px
            else positions.copy()
        )
        self._queue.append((t, noisy, velocities.copy()))
        t_d, p_d, v_d = self._queue[0]
        v = self._filter.update(p_d) if self.config.velocity_filter else v_d
        self._out = (p_d, v, t_d)

    def read(self) -> tuple[np.ndarray, np.ndarray, float]:
        """(positions (n, 2) pixel, velocities (n, 2) pixel/s, timestamp s) of the delivered frame."""
        assert self._out is not None, "CameraSensor.read before reset"
        return self._out


def sensing_metadata(config: SensingConfig) -> dict:
    """``Display.sensing_metadata`` of a simulated display with camera-like sensing ``config``."""
    return {
        "velocities": "filtered" if config.velocity_filter else "true",
        "camera_hz": config.camera_hz,
        "latency_s": config.latency_s,
        "noise_px": config.noise_px,
    }
