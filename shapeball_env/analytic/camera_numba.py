"""``camera.BatchCamera``'s frame compiled with numba, for the fused step (``fused.step_block``).

``sample_block`` takes one frame of worlds lo .. hi - 1 from their true ball state as ``BatchCamera.sample``
does, on the camera's own arrays (so a reset by the numpy camera and a step by the kernel share one
state): the counter-based noise (``camera.counter_normal``: SplitMix64 of the world's key, frame, ball
and axis, then Box-Muller), the latency ring of frames, and the delivered velocities from the paper's
filter (Eqs. 26-28) or the true ones. Same operations in the same order as the numpy camera, so they
agree to rounding. Units: pixel, pixel/s, s.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_M1, _M2 = np.uint64(0xBF58476D1CE4E5B9), np.uint64(0x94D049BB133111EB)
_S11, _S27, _S30, _S31 = np.uint64(11), np.uint64(27), np.uint64(30), np.uint64(31)
_TWO_53 = 2.0**-53


@njit(cache=True, inline="always")
def splitmix64(x):
    """``camera._splitmix64`` of one uint64."""
    z = x + _GOLDEN
    z = (z ^ (z >> _S30)) * _M1
    z = (z ^ (z >> _S27)) * _M2
    return z ^ (z >> _S31)


@njit(cache=True, inline="always")
def counter_normal(key, frame, lane, lanes):
    """Lane ``lane`` of ``lanes`` (ball * 2 + axis) of ``camera.counter_normal`` for a world's ``key``, ``frame``."""
    x = np.uint64(frame) * np.uint64(2 * lanes) + np.uint64(2 * lane)
    base = splitmix64(key ^ splitmix64(x))
    u1 = (np.float64(splitmix64(base) >> _S11) + 1.0) * _TWO_53  # (0, 1]
    u2 = np.float64(splitmix64(base ^ _GOLDEN) >> _S11) * _TWO_53
    return math.sqrt(-2.0 * math.log(u1)) * math.cos(2.0 * math.pi * u2)


@njit(cache=True)  # called once per frame and block, not inlined: the fused step compiles faster
def sample_block(lo, hi, t, p, v, static_p, n_dyn, pitch_m, cam):
    """One frame of worlds lo .. hi - 1 at their times ``t`` (N,) s, from the true state: ``p``, ``v``
    (2, M) m and m/s of the dynamic balls, ``static_p`` (N, k, 2) m. ``cam``: (keys, count, delay, qp, qv,
    qt, diffs, n_diffs, last, weights, positions, velocities, timestamps, rate Hz, noise_px, velocity_filter),
    ``BatchCamera``'s arrays, updated in place."""
    keys, count, delay, qp, qv, qt, diffs, n_diffs, last, weights, cpos, cvel, ctime, rate, noise, vfilter = cam
    q, m, n = qp.shape[1], weights.shape[0], qp.shape[2]
    for w in range(lo, hi):
        slot = count[w] % q
        for i in range(n):
            for a in range(2):
                if i < n_dyn:
                    x, u = p[a, w * n_dyn + i] / pitch_m, v[a, w * n_dyn + i] / pitch_m
                else:
                    x, u = static_p[w, i - n_dyn, a] / pitch_m, 0.0
                if noise != 0.0:
                    x = x + noise * counter_normal(keys[w], count[w], i * 2 + a, n * 2)
                qp[w, slot, i, a], qv[w, slot, i, a] = x, u
        qt[w, slot] = t[w]
        count[w] += 1
        old = max(count[w] - 1 - delay[w], 0) % q
        ctime[w] = qt[w, old]
        for i in range(n):
            for a in range(2):
                cpos[w, i, a] = qp[w, old, i, a]
        if not vfilter:
            for i in range(n):
                for a in range(2):
                    cvel[w, i, a] = qv[w, old, i, a]
            continue
        if count[w] > 1:  # Eqs. (26)-(28): the newest difference of the delivered samples
            k = n_diffs[w] % m
            for i in range(n):
                for a in range(2):
                    diffs[w, k, i, a] = (cpos[w, i, a] - last[w, i, a]) * rate
            n_diffs[w] += 1
        for i in range(n):
            for a in range(2):
                last[w, i, a] = cpos[w, i, a]
        nd = n_diffs[w]
        used = min(nd, m)
        total = 0.0
        for j in range(used):
            total += weights[j]
        if total <= 0.0:
            total = 1.0
        for i in range(n):
            for a in range(2):
                s = 0.0
                for j in range(used):
                    s += weights[j] * diffs[w, (nd - 1 - j) % m, i, a]
                cvel[w, i, a] = s / total
