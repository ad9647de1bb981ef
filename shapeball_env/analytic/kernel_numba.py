"""The rolling substeps compiled with numba (``AnalyticConfig(backend="numba")``).

The same equations, in the same order, as the numpy path, one small function per step of it:
``surface_derivatives`` (``surface.SurfaceSampler.evaluate``), ``offset_contact``
(``dynamics.RollingBall.offset_surface``), ``roll_velocity`` and ``dissipate``
(``dynamics.RollingBall.substep``), ``edges`` (``contacts.Edges.apply``), ``ball_centre`` and
``resolve_pair`` (``contacts.BallContacts``, in 3-D); ``roll_worlds`` runs ``n_sub`` substeps of a range
of worlds with them (the balls' rolling or flight (``flight``), the edges, the ball contacts) and ``roll``
runs every world, worlds in parallel (``prange``; ``roll_serial`` the same on the calling thread, for
batches under ``PARALLEL_MIN_WORLDS``). Each world is computed alone, in the same order whatever the
batch size or the number of threads, so its numbers are bit for bit the same; it agrees with the numpy
path to rounding (tests: 1e-9 pixel). The constants travel in one ``Physics`` tuple. Units as there:
m, m/s, s.

The helpers take and return numbers (those reading ``padded`` do so without loops or branches), and
``roll_worlds`` indexes its own arrays: numba then keeps no reference counts inside the substep loop
(an atomic increment and decrement per array and call, which cost a third of a substep and made the
threads contend).
"""

from __future__ import annotations

import math
import types
from typing import NamedTuple

from numba import njit, prange

from ..models.rolling_losses import speed_scale
from . import flight
from .contacts import centre_above, friction_response, pair_response
from .flight import AIRBORNE, HEIGHT, LIFT, SLOPE, SPIN

MODES = {"catmull-rom": 0, "bilinear": 1, "square": 2, "domed": 3, "membrane": 4}
_speed_scale = njit(cache=True, inline="always")(speed_scale)  # the rolling-resistance formula PyBullet applies too
_centre_above = njit(cache=True, inline="always")(centre_above)  # the numpy path's formulas, compiled
_pair_response = njit(cache=True, inline="always")(pair_response)
_friction_response = njit(cache=True, inline="always")(friction_response)
_takeoff = njit(cache=True, inline="always")(flight.takeoff)
_landing = njit(cache=True, inline="always")(flight.landing)
PARALLEL_MIN_WORLDS = 64  # smaller batches run on the calling thread: a parallel launch costs more than it saves


class Physics(NamedTuple):
    """The constants of the compiled substep (SI)."""

    r: float  # ball radius, m
    g: float  # gravity, m/s^2
    inv_pitch: float  # 1 / actuator pitch, 1/m
    width: int  # padded row length (cols + 4)
    rows: int
    cols: int
    mode: int  # ``MODES`` of the skin interpolation
    rim: bool
    size_x: float  # surface extent, m
    size_y: float
    hollow: float  # dynamics.HOLLOW_FACTOR
    min_det: float  # dynamics.MIN_CONTACT_DET
    footprint_n: int  # > 0: the footprint contact's search grid (``AnalyticConfig.footprint_n``), 0: the offset surface
    shape: float  # the skin kernel's shape parameter (``surface.kernel_shape``)
    restitution: float  # the balls' rolling restitution e_r (``contacts.rolling_restitution``)
    contact_3d: bool  # False: ball-ball contacts as discs at one height (``AnalyticConfig.ball_contact``)
    # the rolling arm's speed law (``rolling_losses.SpeedLaw``; zeros: off)
    k_slow: float = 0.0
    inv_u_slow: float = 0.0
    k_rest: float = 0.0
    u_rest: float = 0.0
    # friction between the balls (``contacts.friction_response``; 3-D contact only) and their restitution e
    ball_friction: float = 0.0
    ball_restitution: float = 0.0
    flight: bool = False  # the ball leaves a skin that falls away (``flight``; ``AnalyticConfig.flight``)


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


from . import footprint  # noqa: E402  (imports _weights above: after it is defined)


@njit(cache=True, inline="always")
def _row(g0, g1, g2, g3, wy):
    """One knot row's (h, dh/dy, d^2h/dy^2) sums with the y weights ``wy`` (``_weights``)."""
    return (
        g0 * wy[0] + g1 * wy[1] + g2 * wy[2] + g3 * wy[3],
        g0 * wy[4] + g1 * wy[5] + g2 * wy[6] + g3 * wy[7],
        g0 * wy[8] + g1 * wy[9] + g2 * wy[10] + g3 * wy[11],
    )


@njit(cache=True, inline="always")
def _add_row(acc, i, a, wx):
    """The sums (h, hx, hy, hxx, hxy, hyy) with row ``i``'s ``a`` (``_row``) weighted by ``wx`` added."""
    h, hx, hy, hxx, hxy, hyy = acc
    a0, a1, a2 = a
    return (
        h + wx[i] * a0,
        hx + wx[4 + i] * a0,
        hy + wx[i] * a1,
        hxx + wx[8 + i] * a0,
        hxy + wx[4 + i] * a1,
        hyy + wx[i] * a2,
    )


@njit(cache=True, inline="always")
def surface_derivatives(padded, offset, px, py, c, inv_w):
    """(h, hx, hy, hxx, hxy, hyy) at (px, py) m on the padded heights from ``offset``, as SurfaceSampler.evaluate.
    Without loops or branches around the reads of ``padded``: numba's reference counts on it cancel."""
    inv_pitch, width = c.inv_pitch, c.width
    sx, sy = px * inv_pitch - 0.5, py * inv_pitch - 0.5
    ix, iy = min(max(math.floor(sx), -1.0), c.rows - 1.0), min(max(math.floor(sy), -1.0), c.cols - 1.0)
    wx = _weights(sx - ix, c.mode, inv_w, c.shape)
    wy = _weights(sy - iy, c.mode, inv_w, c.shape)
    b0 = offset + (int(ix) + 1) * width + (int(iy) + 1)
    b1, b2, b3 = b0 + width, b0 + 2 * width, b0 + 3 * width
    a0, a1, a2 = _row(padded[b0], padded[b0 + 1], padded[b0 + 2], padded[b0 + 3], wy)
    acc = wx[0] * a0, wx[4] * a0, wx[0] * a1, wx[8] * a0, wx[4] * a1, wx[0] * a2
    acc = _add_row(acc, 1, _row(padded[b1], padded[b1 + 1], padded[b1 + 2], padded[b1 + 3], wy), wx)
    acc = _add_row(acc, 2, _row(padded[b2], padded[b2 + 1], padded[b2 + 2], padded[b2 + 3], wy), wx)
    h, hx, hy, hxx, hxy, hyy = _add_row(
        acc, 3, _row(padded[b3], padded[b3 + 1], padded[b3 + 2], padded[b3 + 3], wy), wx
    )
    k1 = inv_pitch
    k2 = inv_pitch * inv_pitch
    return h, hx * k1, hy * k1, hxx * k2, hxy * k2, hyy * k2


@njit(cache=True, inline="always")
def dissipate(vx, vy, damp, k_roll, vkv, s, dt, c):
    """Damping, then rolling resistance (``dynamics`` module docstring, the speed law of ``c``): the velocity
    after the losses."""
    vx, vy = vx * damp, vy * damp
    if k_roll > 0.0 or c.k_slow > 0.0 or c.u_rest > 0.0:
        speed, normal = math.sqrt(vx * vx + vy * vy), max(c.g + vkv, 0.0) / math.sqrt(s)
        scale = _speed_scale(speed, normal, k_roll, dt, c.k_slow, c.inv_u_slow, c.k_rest, c.u_rest)
        vx, vy = vx * scale, vy * scale
    return vx, vy


@njit(cache=True, inline="always")
def offset_contact(h, hx, hy, hxx, hxy, hyy, c):
    """(Z m; grad H x, y; Hess H xx, xy, yy) of the offset surface from the skin's h, grad h, Hess h
    (``dynamics.RollingBall.offset_surface``; Z: ``contacts.centre_above``)."""
    r = c.r
    s = math.sqrt(1.0 + hx * hx + hy * hy)
    q = r / s
    gx = hx + q * (hxx * hx + hxy * hy)
    gy = hy + q * (hxy * hx + hyy * hy)
    det_k = hxx * hyy - hxy * hxy
    inv_det = 1.0 / max(1.0 - r * (hxx + hyy) + r * r * det_k, c.min_det)
    return h + r * s, gx, gy, (hxx - r * det_k) * inv_det, hxy * inv_det, (hyy - r * det_k) * inv_det


@njit(cache=True, inline="always")
def roll_velocity(vx, vy, gx, gy, kxx, kxy, kyy, dt, damp, k_roll, slope_x, slope_y, c):
    """One substep's velocity on the contact surface (RollingBall.substep): gravity and the centripetal
    term along grad H (with the footprint contact, the rolling transfer from the last substep's plane
    ``slope`` instead of the centripetal term; the slope then this one's), then ``dissipate``: (vx, vy,
    slope_x, slope_y)."""
    vkv = kxx * vx * vx + 2.0 * kxy * vx * vy + kyy * vy * vy
    s = 1.0 + gx * gx + gy * gy
    if c.footprint_n > 0:
        if dt > 0.0:
            vx, vy = footprint.transfer(vx, vy, slope_x, slope_y, gx, gy)
        slope_x, slope_y = gx, gy
        f = c.hollow * c.g / s * dt
    else:
        f = (c.hollow * c.g + vkv) / s * dt
    vx, vy = dissipate(vx - f * gx, vy - f * gy, damp, k_roll, vkv, s, dt, c)
    return vx, vy, slope_x, slope_y


@njit(cache=True, inline="always")
def edges(x, y, vx, vy, moving, c):
    """A ball moved to (x, y) at (vx, vy): stopped at the rim (Edges.apply); (x, y, vx, vy, whether it
    leaves the surface now)."""
    r, leaves = c.r, False
    if c.rim:
        cx, cy = min(max(x, r), c.size_x - r), min(max(y, r), c.size_y - r)
        if moving:
            if cx != x:
                x, vx = cx, 0.0
            if cy != y:
                y, vy = cy, 0.0
    elif moving and (abs(x - 0.5 * c.size_x) > 0.5 * c.size_x or abs(y - 0.5 * c.size_y) > 0.5 * c.size_y):
        leaves = True
    return x, y, vx, vy, leaves


@njit(cache=True)
def ball_centre(padded, offset, px, py, inv_w, c):
    """(Z m, dZ/dx, dZ/dy) of a dynamic ball's centre at (px, py) m on the 3-D contact (``contacts.centre_above``
    of ``footprint.skin_point``). Compiled on its own (not inlined): its reference count on ``padded`` is its own."""
    h, hx, hy, hxx, hxy, hyy = footprint.skin_point(
        padded, offset, px, py, c.inv_pitch, c.width, c.rows, c.cols, c.mode, inv_w, c.shape
    )
    return _centre_above(h, hx, hy, hxx, hxy, hyy, c.r)


@njit(cache=True, inline="always")
def resolve_pair(vax, vay, vbx, vby, dynamic, dx, dy, dz, gax, gay, gbx, gby, c):
    """Ball a at velocity (vax, vay) m/s against ball b (``dynamic``; else a static one, (vbx, vby) 0) if
    their centres, (dx, dy, dz) m apart, are nearer than 2r in 3-D (``contacts.BallContacts._resolve``):
    (whether they touch, a's push (m; b's is minus it where dynamic), the velocities after)."""
    dist = math.sqrt(dx * dx + dy * dy + dz * dz)
    hit = dist < 2.0 * c.r
    pushx = pushy = 0.0
    if hit:
        flat = math.sqrt(dx * dx + dy * dy)
        ex, ey = (dx / flat, dy / flat) if flat > 0 else (1.0, 0.0)
        nx, ny, nz = (dx / dist, dy / dist, dz / dist) if dist > 0 else (1.0, 0.0, 0.0)
        ov = math.sqrt(max(4.0 * c.r * c.r - dz * dz, 0.0)) - flat
        cax, cay, cbx, cby, uax, uay, ubx, uby, k = _pair_response(
            nx, ny, nz, gax, gay, gbx, gby, 1.0 if dynamic else 0.0
        )
        rate = cax * vax + cay * vay
        share = 0.5 if dynamic else 1.0
        pushx, pushy = share * ov * ex, share * ov * ey
        if dynamic:
            rate = rate - (cbx * vbx + cby * vby)
        lam = -(1.0 + c.restitution) * min(rate, 0.0) / k if k > 0 else 0.0
        dvax = dvay = dvbx = dvby = 0.0
        if c.ball_friction > 0.0:
            dvax, dvay, dvbx, dvby = _friction_response(
                nx, ny, nz, gax, gay, gbx, gby, vax, vay, vbx, vby, 1.0 if dynamic else 0.0, lam, min(rate, 0.0),
                c.ball_restitution, c.ball_friction,
            )  # fmt: skip
        vax, vay = vax + lam * uax, vay + lam * uay
        if dynamic:
            vbx, vby = vbx - lam * ubx, vby - lam * uby
        if c.ball_friction > 0.0:
            vax, vay = vax + dvax, vay + dvay
            if dynamic:
                vbx, vby = vbx + dvbx, vby + dvby
    return hit, pushx, pushy, vax, vay, vbx, vby


@njit(cache=True, inline="always")
def roll_worlds(p, v, moving, dt, damp, k_roll, inv_w, padded, offsets, static_p, state, lo, hi, n_dyn, n_sub, c):
    """``n_sub`` substeps of worlds lo .. hi - 1, the worlds' substeps interleaved (each world's own numbers
    in the same order whatever lo and hi). Per substep and world: each dynamic ball rolls (contact,
    velocity, edges) or flies (damping only, gravity on its vertical velocity, then the edges), then the
    contacts (in BallContacts.apply's order: dynamic pairs, then each dynamic ball against the static
    ones). The arrays are this function's own and the helpers take numbers (or only read an array without
    branching): numba then keeps no reference counts inside the loops, which cost most of a substep."""
    d2min = (2.0 * c.r) ** 2
    for _ in range(n_sub):
        for w in range(lo, hi):
            for j in range(n_dyn):
                m = w * n_dyn + j
                x, y, vx, vy, t, d = p[0, m], p[1, m], v[0, m], v[1, m], dt[m], damp[m]
                h, hx, hy, hxx, hxy, hyy = surface_derivatives(padded, offsets[m], x, y, c, inv_w[m])
                if c.footprint_n > 0:  # RollingBall.contact_surface: the footprint contact, Z where it may fly
                    gx, gy, kxx, kxy, kyy = footprint.contact(
                        padded, offsets[m], x, y, c.r, c.footprint_n, c.inv_pitch, c.width, c.rows, c.cols, c.mode,
                        inv_w[m], c.shape, c.min_det,
                    )  # fmt: skip
                    z = h + c.r * math.sqrt(1.0 + hx * hx + hy * hy) if c.flight else 0.0
                else:
                    z, gx, gy, kxx, kxy, kyy = offset_contact(h, hx, hy, hxx, hxy, hyy, c)
                # ``flight``: an airborne ball lands where the contact surface's height z reaches its centre
                # (``flight.landing``); a rolling one takes off where the surface fell more than g dt^2 / 2
                # below it (``flight.takeoff``). The state rows are read and written only where they change.
                flying = False
                if c.flight and t > 0.0:
                    if state[AIRBORNE, m] > 0.0:
                        if z < state[HEIGHT, m]:
                            flying = True
                        else:
                            vx, vy = _landing(
                                vx, vy, state[LIFT, m], state[SPIN, m], state[SPIN + 1, m], state[SPIN + 2, m], gx, gy
                            )
                            state[AIRBORNE, m], state[SLOPE, m], state[SLOPE + 1, m] = 0.0, gx, gy
                    elif z < state[HEIGHT, m] - 0.5 * c.g * t * t:
                        lift, sx, sy, sz = _takeoff(vx, vy, state[SLOPE, m], state[SLOPE + 1, m])
                        state[AIRBORNE, m], state[LIFT, m] = 1.0, lift
                        state[SPIN, m], state[SPIN + 1, m], state[SPIN + 2, m] = sx, sy, sz
                        flying = True
                if flying:  # damping only, gravity on the vertical velocity
                    vx, vy = vx * d, vy * d
                    state[LIFT, m] = state[LIFT, m] * d - c.g * t
                    for k in range(SPIN, SPIN + 3):
                        state[k, m] *= d
                    state[HEIGHT, m] += state[LIFT, m] * t
                else:
                    last_x, last_y = (state[SLOPE, m], state[SLOPE + 1, m]) if c.footprint_n > 0 else (0.0, 0.0)
                    vx, vy, slope_x, slope_y = roll_velocity(
                        vx, vy, gx, gy, kxx, kxy, kyy, t, d, k_roll[m], last_x, last_y, c
                    )
                    if c.footprint_n > 0:
                        state[SLOPE, m], state[SLOPE + 1, m] = slope_x, slope_y
                    if c.flight:  # where the centre will be: the next substep's takeoff test
                        state[HEIGHT, m], state[SLOPE, m], state[SLOPE + 1, m] = z + (gx * vx + gy * vy) * t, gx, gy
                x, y, vx, vy, leaves = edges(x + vx * t, y + vy * t, vx, vy, moving[m], c)
                if leaves:
                    moving[m], dt[m], damp[m] = False, 0.0, 1.0
                p[0, m], p[1, m], v[0, m], v[1, m] = x, y, vx, vy
            for i in range(n_dyn):
                a = w * n_dyn + i
                for j in range(i + 1, n_dyn):
                    b = w * n_dyn + j
                    dx, dy = p[0, a] - p[0, b], p[1, a] - p[1, b]
                    if dx * dx + dy * dy < d2min and moving[a] and moving[b]:
                        za, gax, gay = zb, gbx, gby = c.r, 0.0, 0.0  # discs: level, at a static ball's height
                        if c.contact_3d:
                            za, gax, gay = ball_centre(padded, offsets[a], p[0, a], p[1, a], inv_w[a], c)
                            zb, gbx, gby = ball_centre(padded, offsets[b], p[0, b], p[1, b], inv_w[b], c)
                        hit, pushx, pushy, vax, vay, vbx, vby = resolve_pair(
                            v[0, a], v[1, a], v[0, b], v[1, b], True, dx, dy, za - zb, gax, gay, gbx, gby, c
                        )
                        if hit:
                            p[0, a], p[1, a], p[0, b], p[1, b] = (
                                p[0, a] + pushx,
                                p[1, a] + pushy,
                                p[0, b] - pushx,
                                p[1, b] - pushy,
                            )
                            v[0, a], v[1, a], v[0, b], v[1, b] = vax, vay, vbx, vby
            for i in range(n_dyn):
                a = w * n_dyn + i
                for k in range(static_p.shape[1]):
                    dx, dy = p[0, a] - static_p[w, k, 0], p[1, a] - static_p[w, k, 1]
                    if dx * dx + dy * dy < d2min and moving[a]:
                        za, gax, gay = c.r, 0.0, 0.0
                        if c.contact_3d:
                            za, gax, gay = ball_centre(padded, offsets[a], p[0, a], p[1, a], inv_w[a], c)
                        hit, pushx, pushy, vax, vay, _, _ = resolve_pair(
                            v[0, a], v[1, a], 0.0, 0.0, False, dx, dy, za - c.r, gax, gay, 0.0, 0.0, c
                        )
                        if hit:
                            p[0, a], p[1, a], v[0, a], v[1, a] = p[0, a] + pushx, p[1, a] + pushy, vax, vay


def _roll(p, v, moving, dt, damp, k_roll, inv_w, padded, offsets, static_p, state, n_dyn, n_sub, c):
    """``n_sub`` substeps of every world in place: p, v (2, M) m, m/s (M = worlds x n_dyn, world-major);
    moving, dt, damp (M,) updated when a ball leaves; k_roll (M,) the rolling-resistance factor and
    inv_w (M,) 1 / the square pads' edge width (1/pixel) per ball; static_p (N, n_static, 2) m; state
    (``flight.STATE_ROWS``, M) the contact's slope at the last substep (NaN: none yet) and the flight."""
    for w in prange(p.shape[1] // n_dyn):
        roll_worlds(p, v, moving, dt, damp, k_roll, inv_w, padded, offsets, static_p, state, w, w + 1, n_dyn, n_sub, c)


def serial_twin(func):
    """A copy of ``func`` named ``<name>_serial``, to compile without ``parallel``: numba's cache files are
    named after the function (not its flags), so two compilations of one function share a cache entry
    and the one compiled first (often the serial one) is then loaded for both."""
    twin = types.FunctionType(func.__code__, func.__globals__, func.__name__ + "_serial", func.__defaults__)
    twin.__qualname__ = func.__qualname__ + "_serial"
    return twin


roll = njit(cache=True, parallel=True)(_roll)
roll_serial = njit(cache=True)(serial_twin(_roll))  # the same substeps on this thread (prange as range): small batches
