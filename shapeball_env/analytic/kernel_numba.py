"""The rolling substeps compiled with numba (optional: ``AnalyticConfig(backend="numba")``).

The same equations, in the same order, as ``surface.SurfaceSampler.evaluate``,
``dynamics.RollingBall.substep``, ``contacts.Edges.apply`` and ``contacts.BallContacts.apply``, as one
scalar loop: world by world, substep by substep, ball by ball, then the world's contacts. Each world
is computed alone, so batch size never changes its numbers; it agrees with the numpy path to
rounding (tests: 1e-9 pixel). Units as there: m, m/s, s.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

MODES = {"catmull-rom": 0, "bilinear": 1, "square": 2, "domed": 3, "membrane": 4}


@njit(cache=True, inline="always")
def _weights(t, mode, inv_w, shape):
    """w, dw/dt, d^2w/dt^2 on the 4 knots; ``shape``: the dome fraction (domed) or membrane length (pixel)."""
    if mode == 1:
        return 0.0, 1.0 - t, t, 0.0, 0.0, -1.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0
    if mode == 2 or mode == 3:  # models.skin.square_weights (times models.skin.dome_factor: domed)
        u = min(max((t - 0.5) * inv_w + 0.5, 0.0), 1.0)
        v = 1.0 - u
        sq, ds, dds = (
            u * u * u * (10.0 + u * (6.0 * u - 15.0)),
            30.0 * u * u * v * v * inv_w,
            60.0 * u * v * (v - u) * inv_w**2,
        )
        if mode == 2:
            return 0.0, 1.0 - sq, sq, 0.0, 0.0, -ds, ds, 0.0, 0.0, -dds, dds, 0.0
        q = 1.0 - shape * math.sin(math.pi * t) ** 2
        dq = -shape * math.pi * math.sin(2.0 * math.pi * t)
        ddq = -2.0 * shape * math.pi**2 * math.cos(2.0 * math.pi * t)
        return (
            0.0,
            (1.0 - sq) * q,
            sq * q,
            0.0,
            0.0,
            -ds * q + (1.0 - sq) * dq,
            ds * q + sq * dq,
            0.0,
            0.0,
            -dds * q - 2.0 * ds * dq + (1.0 - sq) * ddq,
            dds * q + 2.0 * ds * dq + sq * ddq,
            0.0,
        )
    if mode == 4:  # models.skin.membrane_weights
        lam = 1.0 / shape
        tau = t - 0.5
        ch, sh = math.cosh(0.5 * lam), math.sinh(0.5 * lam)
        c_t, s_t = math.cosh(lam * tau), math.sinh(lam * tau)
        den = 2.0 * sh - lam * ch
        a, da, dda = (c_t - ch) / (2.0 * lam * sh), s_t / (2.0 * sh), lam * c_t / (2.0 * sh)
        b, db, ddb = (s_t - lam * ch * tau) / den, lam * (c_t - ch) / den, lam * lam * s_t / den
        c, dc, ddc = 0.25 * (tau - b), 0.25 * (1.0 - db), -0.25 * ddb
        return (
            0.5 * a - c,
            0.5 - b - 0.5 * a - c,
            0.5 + b - 0.5 * a + c,
            0.5 * a + c,
            0.5 * da - dc,
            -db - 0.5 * da - dc,
            db - 0.5 * da + dc,
            0.5 * da + dc,
            0.5 * dda - ddc,
            -ddb - 0.5 * dda - ddc,
            ddb - 0.5 * dda + ddc,
            0.5 * dda + ddc,
        )
    u = 1.0 - t
    tu = t * u
    w0, w1, w3 = -0.5 * tu * u, 1.0 + t * t * (1.5 * t - 2.5), -0.5 * t * tu
    d0, d1, d3 = -0.5 * u * (1.0 - 3.0 * t), t * (4.5 * t - 5.0), -0.5 * t * (2.0 - 3.0 * t)
    return (
        w0,
        w1,
        1.0 - w0 - w1 - w3,
        w3,
        d0,
        d1,
        -(d0 + d1 + d3),
        d3,
        2.0 - 3.0 * t,
        9.0 * t - 5.0,
        4.0 - 9.0 * t,
        3.0 * t - 1.0,
    )


@njit(cache=True)
def _surface(padded, offset, px, py, inv_pitch, width, rows, cols, mode, inv_w, shape):
    """(hx, hy, hxx, hxy, hyy) at (px, py) m, as SurfaceSampler.evaluate."""
    sx, sy = px * inv_pitch - 0.5, py * inv_pitch - 0.5
    ix, iy = min(max(math.floor(sx), -1.0), rows - 1.0), min(max(math.floor(sy), -1.0), cols - 1.0)
    wx = _weights(sx - ix, mode, inv_w, shape)
    wy = _weights(sy - iy, mode, inv_w, shape)
    start = offset + (int(ix) + 1) * width + (int(iy) + 1)
    hx = hy = hxx = hxy = hyy = 0.0
    for i in range(4):
        b = start + i * width
        g0, g1, g2, g3 = padded[b], padded[b + 1], padded[b + 2], padded[b + 3]
        a0 = g0 * wy[0] + g1 * wy[1] + g2 * wy[2] + g3 * wy[3]
        a1 = g0 * wy[4] + g1 * wy[5] + g2 * wy[6] + g3 * wy[7]
        a2 = g0 * wy[8] + g1 * wy[9] + g2 * wy[10] + g3 * wy[11]
        if i == 0:
            hx, hy, hxx, hxy, hyy = wx[4] * a0, wx[0] * a1, wx[8] * a0, wx[4] * a1, wx[0] * a2
        else:
            hx += wx[4 + i] * a0
            hy += wx[i] * a1
            hxx += wx[8 + i] * a0
            hxy += wx[4 + i] * a1
            hyy += wx[i] * a2
    k1 = inv_pitch
    k2 = inv_pitch * inv_pitch
    return hx * k1, hy * k1, hxx * k2, hxy * k2, hyy * k2


from . import footprint  # noqa: E402  (imports _weights above: after it is defined)


@njit(cache=True)
def roll(
    p,
    v,
    moving,
    dt,
    damp,
    padded,
    offsets,
    n_dyn,
    static_p,
    n_sub,
    r,
    g,
    k_roll,
    inv_w,
    inv_pitch,
    width,
    rows,
    cols,
    mode,
    rim,
    size_x,
    size_y,
    hollow,
    min_det,
    footprint_n,
    shape,
    g_prev,
):
    """``n_sub`` substeps of every world in place: p, v (2, M); moving, dt, damp (M,) updated when a ball leaves;
    k_roll (M,) the rolling-resistance factor and inv_w (M,) 1 / the square pads' edge width (pixel) per ball;
    footprint_n > 0: the footprint contact with that search grid (``AnalyticConfig.footprint_n``); shape: the
    skin kernel's shape parameter (``surface.kernel_shape``); g_prev (2, M) the footprint contact's slope at the
    last substep (NaN: none yet), updated in place."""
    n_worlds = p.shape[1] // n_dyn
    n_static = static_p.shape[1]
    d2min, dmin = (2.0 * r) ** 2, 2.0 * r
    hx_half, hy_half = 0.5 * size_x, 0.5 * size_y
    for w in range(n_worlds):
        for _ in range(n_sub):
            for j in range(n_dyn):
                m = w * n_dyn + j
                # -- contact: footprint (analytic.footprint) or the offset surface --
                if footprint_n > 0:
                    gx, gy, kxx, kxy, kyy = footprint.contact(
                        padded,
                        offsets[m],
                        p[0, m],
                        p[1, m],
                        r,
                        footprint_n,
                        inv_pitch,
                        width,
                        rows,
                        cols,
                        mode,
                        inv_w[m],
                        shape,
                        min_det,
                    )
                else:
                    hx, hy, hxx, hxy, hyy = _surface(
                        padded, offsets[m], p[0, m], p[1, m], inv_pitch, width, rows, cols, mode, inv_w[m], shape
                    )
                    q = r / math.sqrt(1.0 + hx * hx + hy * hy)
                    gx = hx + q * (hxx * hx + hxy * hy)
                    gy = hy + q * (hxy * hx + hyy * hy)
                    det_k = hxx * hyy - hxy * hxy
                    inv_det = 1.0 / max(1.0 - r * (hxx + hyy) + r * r * det_k, min_det)
                    kxx, kxy, kyy = (hxx - r * det_k) * inv_det, hxy * inv_det, (hyy - r * det_k) * inv_det
                # -- end contact --
                vx, vy, dtm = v[0, m], v[1, m], dt[m]
                vkv = kxx * vx * vx + 2.0 * kxy * vx * vy + kyy * vy * vy
                s = 1.0 + gx * gx + gy * gy
                if footprint_n > 0:  # -- the rolling transfer (analytic.footprint) --
                    if dtm > 0.0:
                        vx, vy = footprint.transfer(vx, vy, g_prev[0, m], g_prev[1, m], gx, gy)
                    g_prev[0, m], g_prev[1, m] = gx, gy
                    f = hollow * g / s * dtm
                else:
                    f = (hollow * g + vkv) / s * dtm
                vx = (vx - f * gx) * damp[m]
                vy = (vy - f * gy) * damp[m]
                if k_roll[m] > 0.0:
                    speed = math.sqrt(vx * vx + vy * vy)
                    loss = k_roll[m] * max(g + vkv, 0.0) / math.sqrt(s) * dtm
                    scale = max(speed - loss, 0.0) / (speed if speed > 0.0 else 1.0)
                    vx, vy = vx * scale, vy * scale
                x, y = p[0, m] + vx * dtm, p[1, m] + vy * dtm
                if rim:
                    cx, cy = min(max(x, r), size_x - r), min(max(y, r), size_y - r)
                    if moving[m]:
                        if cx != x:
                            x, vx = cx, 0.0
                        if cy != y:
                            y, vy = cy, 0.0
                elif moving[m] and (abs(x - hx_half) > hx_half or abs(y - hy_half) > hy_half):
                    moving[m], dt[m], damp[m] = False, 0.0, 1.0
                p[0, m], p[1, m], v[0, m], v[1, m] = x, y, vx, vy
            for i in range(n_dyn):  # ball-ball contacts, in contacts.BallContacts' order
                a = w * n_dyn + i
                for j in range(i + 1, n_dyn):
                    b = w * n_dyn + j
                    dx, dy = p[0, a] - p[0, b], p[1, a] - p[1, b]
                    if dx * dx + dy * dy < d2min and moving[a] and moving[b]:
                        dist = math.sqrt(dx * dx + dy * dy)
                        nx, ny = (dx / dist, dy / dist) if dist > 0 else (1.0, 0.0)
                        ov = dmin - dist
                        p[0, a] += 0.5 * ov * nx
                        p[1, a] += 0.5 * ov * ny
                        p[0, b] -= 0.5 * ov * nx
                        p[1, b] -= 0.5 * ov * ny
                        vn = min((v[0, a] - v[0, b]) * nx + (v[1, a] - v[1, b]) * ny, 0.0)
                        v[0, a] -= 0.5 * vn * nx
                        v[1, a] -= 0.5 * vn * ny
                        v[0, b] += 0.5 * vn * nx
                        v[1, b] += 0.5 * vn * ny
            for i in range(n_dyn):
                a = w * n_dyn + i
                for k in range(n_static):
                    dx, dy = p[0, a] - static_p[w, k, 0], p[1, a] - static_p[w, k, 1]
                    if dx * dx + dy * dy < d2min and moving[a]:
                        dist = math.sqrt(dx * dx + dy * dy)
                        nx, ny = (dx / dist, dy / dist) if dist > 0 else (1.0, 0.0)
                        ov = dmin - dist
                        p[0, a] += ov * nx
                        p[1, a] += ov * ny
                        vn = min(v[0, a] * nx + v[1, a] * ny, 0.0)
                        v[0, a] -= vn * nx
                        v[1, a] -= vn * ny


def warm_up() -> None:
    """Compile (or load from cache) once."""
    p, v = np.full((2, 1), 0.3), np.zeros((2, 1))
    roll(
        p,
        v,
        np.ones(1, bool),
        np.full(1, 1e-3),
        np.ones(1),
        np.zeros(196),
        np.zeros(1, np.intp),
        1,
        np.zeros((1, 0, 2)),
        1,
        0.02,
        9.81,
        np.zeros(1),
        np.full(1, 2.0),
        1 / 0.06,
        14,
        10,
        10,
        0,
        False,
        0.6,
        0.6,
        0.6,
        0.25,
        0,
        0.0,
        np.full((2, 1), np.nan),
    )
