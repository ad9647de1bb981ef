"""Events at the edges of the rolling: leaving the surface, the rim, and balls touching balls.

Positions in m, velocities in m/s, in place on the arrays (2, M), M = worlds x dynamic balls.
- Off the surface: a ball whose centre leaves [0, rows] x [0, cols] pixel (PyBullet: it falls) is
  frozen where it left, with its last velocity, and reported off the surface.
- Rim (``SimConfig.rim``): walls whose inner faces are the surface's edges stop the ball where
  it touches them (centre a radius r inside), inelastically: the velocity component into the wall
  is removed.
- Ball-ball: balls are discs of radius r in the horizontal plane (their height difference is
  neglected). Touching balls are pushed apart to distance 2r and the approaching part of their
  relative normal velocity removed (restitution 0, no friction between the balls: PyBullet's contact
  with the default ``ball_ball_friction`` 0, whose rolling velocities end the same, tests/test_ball_contacts.py):
  shared equally between two dynamic balls (equal masses), all on the dynamic ball against a static one
  (``BallSpec(static=True)``).
"""

from __future__ import annotations

import numpy as np


class Edges:
    """Off-surface detection and the optional rim for M balls."""

    def __init__(self, size_m: tuple[float, float], radius_m: float, rim: bool):
        self.half = 0.5 * np.asarray(size_m, float)[:, None]
        self.rim = rim
        self.lo, self.hi = np.full((2, 1), radius_m), self.half * 2.0 - radius_m

    def apply(self, p: np.ndarray, v: np.ndarray, moving: np.ndarray) -> np.ndarray | None:
        """Stop balls at the rim; return the indices of balls that just left the surface (or None)."""
        if self.rim:
            inside = np.clip(p, self.lo, self.hi)
            hit = inside != p
            if hit.any():
                hit &= moving
                p[hit] = inside[hit]
                v[hit] = 0.0
            return None
        out = (np.abs(p - self.half) > self.half).any(axis=0)
        if not out.any():
            return None
        left = np.flatnonzero(out & moving)
        return left if len(left) else None


class BallContacts:
    """Inelastic contacts between the balls of each world (pairs fixed by the ball specs)."""

    def __init__(self, n_dynamic: int, n_static: int, radius_m: float):
        self.dyn_pairs = [(i, j) for i in range(n_dynamic) for j in range(i + 1, n_dynamic)]
        self.static_pairs = [(i, k) for i in range(n_dynamic) for k in range(n_static)]
        self.d2 = (2.0 * radius_m) ** 2
        self.dist = 2.0 * radius_m

    @property
    def any(self) -> bool:
        return bool(self.dyn_pairs or self.static_pairs)

    def apply(self, p3: np.ndarray, v3: np.ndarray, moving3: np.ndarray, static_p: np.ndarray) -> None:
        """p3, v3 (N, n_dynamic, 2) views, written in place; moving3 (N, n_dynamic) bool;
        static_p (N, n_static, 2)."""
        for i, j in self.dyn_pairs:
            d = p3[:, i] - p3[:, j]
            hit = ((d * d).sum(axis=1) < self.d2) & moving3[:, i] & moving3[:, j]
            if hit.any():
                w = np.flatnonzero(hit)
                n, overlap = self._normal(d[w])
                p3[w, i] += 0.5 * overlap * n
                p3[w, j] -= 0.5 * overlap * n
                vn = np.minimum(((v3[w, i] - v3[w, j]) * n).sum(axis=1, keepdims=True), 0.0)
                v3[w, i] -= 0.5 * vn * n
                v3[w, j] += 0.5 * vn * n
        for i, k in self.static_pairs:
            d = p3[:, i] - static_p[:, k]
            hit = ((d * d).sum(axis=1) < self.d2) & moving3[:, i]
            if hit.any():
                w = np.flatnonzero(hit)
                n, overlap = self._normal(d[w])
                p3[w, i] += overlap * n
                vn = np.minimum((v3[w, i] * n).sum(axis=1, keepdims=True), 0.0)
                v3[w, i] -= vn * n

    def _normal(self, d: np.ndarray):
        dist = np.sqrt((d * d).sum(axis=1, keepdims=True))
        n = np.where(dist > 0, d / np.where(dist > 0, dist, 1.0), np.array([1.0, 0.0]))
        return n, self.dist - dist
