"""The footprint contact: a rigid sphere of radius r on the skin h, for any skin (``AnalyticConfig.contact``).

SI inside (m). The ball's centre above the horizontal point x sits at

  Z(x) = max over |y - x| < r of f(y; x),   f = h(y) + s,   s = sqrt(r^2 - |y - x|^2)

and touches the skin at the maximiser y* (the exact rigid sphere-on-heightfield contact; the contact
normal is (x - y*, Z - h(y*)) / r). By the envelope theorem, with d = y* - x, K = Hess h(y*) (1/m) and
A = I / s + d d^T / s^3 (1/m, the sphere cap's curvature about y*):

  grad Z = d / s                                   (dimensionless)
  Hess Z = -A + A (A - K)^-1 A                      (1/m)

For a smooth skin y* is where the skin's normal through the centre meets it, so Z is the offset surface
of ``dynamics`` (equal to second order in the slope; at zero slope Hess Z = K (I - r K)^-1 exactly); on
steep or narrow features (a square pad's edge up to r away, a ridge narrower than the ball) the
maximiser jumps to the feature and the ball rolls about it. det(A - K) is floored at ``min_det`` det A
(the offset surface's ``MIN_CONTACT_DET`` floor at zero slope), where the skin curves up as tightly
as the ball.

Rolling transfer: a rigid ball that rolls keeps its spin. When the contact normal turns from n1 to n2
(the contact point jumps from a wall to the floor, or moves along a curved skin), the angular momentum
about the new contact point is conserved and the ball rolls on at once (impulses at the contact only):
with v the centre's velocity (3-D, tangent to the old plane) and omega = n1 x v / r,

  v' = (3/5) (v - n2 (v . n2)) + (2/5) (v (n1 . n2) - n1 (v . n2))      (I = (2/3) M r^2)

(``transfer``), tangent to the new plane; for a small turn it is the projection onto the new plane, so
on a smooth skin it carries the constraint's curvature (the offset surface's v^T Hess H v term, which
the footprint contact leaves out), and at a jump it keeps the spin (a ball rolling off a 45-degree wall
onto a floor keeps 0.82 of its speed, where keeping the horizontal velocity would give 0.71).

Search: the maximum of f over a square grid of spacing r / n inside the disc (n =
``footprint_samples_per_radius``, (2n - 1)^2 points, those with |y - x| < r), then ``NEWTON_STEPS``
Newton steps on f from the best point (steps of at most r / n, |y - x| kept below r (1 - 1e-6);
where A - K is not positive definite, a step along A^-1 grad f; a step that lowers f is halved up to
3 times, else the point stays, so the search never leaves the best point found). ``contact`` (numba, one ball) and
``contact_reference`` (numpy, M balls) do the same operations in the same order and agree to rounding.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .kernel_numba import _weights
from .surface import SurfaceSampler

NEWTON_STEPS = 3
HALVINGS = 4  # a Newton step that lowers f is halved up to 3 times, else the point stays
RIM = 1.0 - 1e-6  # the contact point stays within RIM r of the centre (s > 0)


@njit(cache=True)
def skin_point(padded, offset, px, py, inv_pitch, width, rows, cols, mode, inv_w, shape):
    """(h, hx, hy, hxx, hxy, hyy) at (px, py) m: ``surface.SurfaceSampler.evaluate`` for one point."""
    sx, sy = px * inv_pitch - 0.5, py * inv_pitch - 0.5
    ix, iy = min(max(math.floor(sx), -1.0), rows - 1.0), min(max(math.floor(sy), -1.0), cols - 1.0)
    wx = _weights(sx - ix, mode, inv_w, shape)
    wy = _weights(sy - iy, mode, inv_w, shape)
    start = offset + (int(ix) + 1) * width + (int(iy) + 1)
    h = hx = hy = hxx = hxy = hyy = 0.0
    for i in range(4):
        b = start + i * width
        g0, g1, g2, g3 = padded[b], padded[b + 1], padded[b + 2], padded[b + 3]
        a0 = g0 * wy[0] + g1 * wy[1] + g2 * wy[2] + g3 * wy[3]
        a1 = g0 * wy[4] + g1 * wy[5] + g2 * wy[6] + g3 * wy[7]
        a2 = g0 * wy[8] + g1 * wy[9] + g2 * wy[10] + g3 * wy[11]
        h += wx[i] * a0
        hx += wx[4 + i] * a0
        hy += wx[i] * a1
        hxx += wx[8 + i] * a0
        hxy += wx[4 + i] * a1
        hyy += wx[i] * a2
    k1, k2 = inv_pitch, inv_pitch * inv_pitch
    return h, hx * k1, hy * k1, hxx * k2, hxy * k2, hyy * k2


@njit(cache=True, inline="always")
def _cap(dx, dy, r):
    """(s, A xx, A xy, A yy) of the sphere's cap at offset (dx, dy) m from the centre."""
    s = math.sqrt(max(r * r - dx * dx - dy * dy, 0.0))
    s3 = s * s * s
    return s, 1.0 / s + dx * dx / s3, dx * dy / s3, 1.0 / s + dy * dy / s3


@njit(cache=True, inline="always")
def _newton_step(dx, dy, hx, hy, hxx, hxy, hyy, r, max_step):
    """The Newton step (m) on f from offset (dx, dy), at most ``max_step`` long."""
    s, axx, axy, ayy = _cap(dx, dy, r)
    fx, fy = hx - dx / s, hy - dy / s
    mxx, mxy, myy = axx - hxx, axy - hxy, ayy - hyy
    det = mxx * myy - mxy * mxy
    if not (det > 0.0 and mxx > 0.0):  # not concave here: ascend along A^-1 grad f
        mxx, mxy, myy = axx, axy, ayy
        det = mxx * myy - mxy * mxy
    ux, uy = (myy * fx - mxy * fy) / det, (mxx * fy - mxy * fx) / det
    n = math.sqrt(ux * ux + uy * uy)
    if n > max_step:
        ux, uy = ux * max_step / n, uy * max_step / n
    return ux, uy


@njit(cache=True, inline="always")
def _onto_disc(dx, dy, r):
    n = math.sqrt(dx * dx + dy * dy)
    if n > RIM * r:
        return dx * RIM * r / n, dy * RIM * r / n
    return dx, dy


@njit(cache=True, inline="always")
def _slopes(dx, dy, hxx, hxy, hyy, r, min_det):
    """(grad Z x, y; Hess Z xx, xy, yy) at the contact offset (dx, dy) with skin curvature K there."""
    s, axx, axy, ayy = _cap(dx, dy, r)
    mxx, mxy, myy = axx - hxx, axy - hxy, ayy - hyy
    inv = 1.0 / max(mxx * myy - mxy * mxy, min_det * (axx * ayy - axy * axy))
    ixx, ixy, iyy = myy * inv, -mxy * inv, mxx * inv  # (A - K)^-1
    bxx, bxy = axx * ixx + axy * ixy, axx * ixy + axy * iyy  # A (A - K)^-1
    byx, byy = axy * ixx + ayy * ixy, axy * ixy + ayy * iyy
    kxx = -axx + bxx * axx + bxy * axy
    kxy = -axy + bxx * axy + bxy * ayy
    kyy = -ayy + byx * axy + byy * ayy
    return dx / s, dy / s, kxx, kxy, kyy


@njit(cache=True)
def contact(padded, offset, px, py, r, n, inv_pitch, width, rows, cols, mode, inv_w, shape, min_det):
    """(grad Z x, y; Hess Z xx, xy, yy) of the ball centred above (px, py) m on the world at ``offset``."""
    step = r / n
    best, bx, by = -1e300, 0.0, 0.0
    for i in range(1 - n, n):
        for j in range(1 - n, n):
            if i * i + j * j >= n * n:
                continue
            dx, dy = i * step, j * step
            h = skin_point(padded, offset, px + dx, py + dy, inv_pitch, width, rows, cols, mode, inv_w, shape)[0]
            f = h + math.sqrt(r * r - dx * dx - dy * dy)
            if f > best:
                best, bx, by = f, dx, dy
    for _ in range(NEWTON_STEPS):
        _, hx, hy, hxx, hxy, hyy = skin_point(
            padded, offset, px + bx, py + by, inv_pitch, width, rows, cols, mode, inv_w, shape
        )
        ux, uy = _newton_step(bx, by, hx, hy, hxx, hxy, hyy, r, step)
        for _ in range(HALVINGS):  # accept the first of u, u / 2, ... that does not lower f
            cx, cy = _onto_disc(bx + ux, by + uy, r)
            h = skin_point(padded, offset, px + cx, py + cy, inv_pitch, width, rows, cols, mode, inv_w, shape)[0]
            f = h + math.sqrt(max(r * r - cx * cx - cy * cy, 0.0))
            if f >= best:
                best, bx, by = f, cx, cy
                break
            ux, uy = 0.5 * ux, 0.5 * uy
    _, _, _, hxx, hxy, hyy = skin_point(
        padded, offset, px + bx, py + by, inv_pitch, width, rows, cols, mode, inv_w, shape
    )
    return _slopes(bx, by, hxx, hxy, hyy, r, min_det)


def grid_offsets(n: int) -> np.ndarray:
    """(2, S) offsets of the search grid in units of r / n, in ``contact``'s order."""
    return np.array([(i, j) for i in range(1 - n, n) for j in range(1 - n, n) if i * i + j * j < n * n], float).T


def contact_reference(sampler: SurfaceSampler, padded_flat, offsets, p, r: float, n: int, min_det: float):
    """``contact`` for M balls at p (2, M) m with numpy: (gx, gy, kxx, kxy, kyy), each (M,)."""
    m = p.shape[1]
    grid = grid_offsets(n) * (r / n)  # (2, S)
    tp = np.asarray(sampler.transition_px)
    tp_rep = np.repeat(tp, grid.shape[1]) if tp.ndim else tp
    pts = (p[:, :, None] + grid[:, None, :]).reshape(2, -1)
    h = sampler.evaluate(padded_flat, np.repeat(offsets, grid.shape[1]), pts, tp_rep)[0].reshape(m, -1)
    f = h + np.sqrt(r * r - (grid * grid).sum(0))[None, :]
    k = np.argmax(f, axis=1)  # first maximum, as the scalar loop's strict ">"
    d = grid[:, k].copy()
    step = r / n
    best = f[np.arange(m), k]
    for _ in range(NEWTON_STEPS):
        _, hx, hy, hxx, hxy, hyy = sampler.evaluate(padded_flat, offsets, p + d, tp)
        s, axx, axy, ayy = _cap_np(d, r)
        fx, fy = hx - d[0] / s, hy - d[1] / s
        mxx, mxy, myy = axx - hxx, axy - hxy, ayy - hyy
        det = mxx * myy - mxy * mxy
        concave = (det > 0.0) & (mxx > 0.0)
        mxx, mxy, myy = np.where(concave, mxx, axx), np.where(concave, mxy, axy), np.where(concave, myy, ayy)
        det = mxx * myy - mxy * mxy
        ux, uy = (myy * fx - mxy * fy) / det, (mxx * fy - mxy * fx) / det
        ln = np.sqrt(ux * ux + uy * uy)
        scale = np.where(ln > step, step / np.where(ln > 0, ln, 1.0), 1.0)
        u = np.stack([ux * scale, uy * scale])
        done = np.zeros(m, bool)
        for _ in range(HALVINGS):
            c = d + u
            ln = np.sqrt((c * c).sum(0))
            c = c * np.where(ln > RIM * r, RIM * r / np.where(ln > 0, ln, 1.0), 1.0)
            fc = sampler.evaluate(padded_flat, offsets, p + c, tp)[0] + np.sqrt(np.maximum(r * r - (c * c).sum(0), 0.0))
            ok = ~done & (fc >= best)
            d[:, ok], best[ok] = c[:, ok], fc[ok]
            done |= ok
            u = 0.5 * u
    _, _, _, hxx, hxy, hyy = sampler.evaluate(padded_flat, offsets, p + d, tp)
    s, axx, axy, ayy = _cap_np(d, r)
    mxx, mxy, myy = axx - hxx, axy - hxy, ayy - hyy
    inv = 1.0 / np.maximum(mxx * myy - mxy * mxy, min_det * (axx * ayy - axy * axy))
    ixx, ixy, iyy = myy * inv, -mxy * inv, mxx * inv
    bxx, bxy = axx * ixx + axy * ixy, axx * ixy + axy * iyy
    byx, byy = axy * ixx + ayy * ixy, axy * ixy + ayy * iyy
    return (
        d[0] / s,
        d[1] / s,
        -axx + bxx * axx + bxy * axy,
        -axy + bxx * axy + bxy * ayy,
        -ayy + byx * axy + byy * ayy,
    )


def _cap_np(d, r):
    s = np.sqrt(np.maximum(r * r - (d * d).sum(0), 0.0))
    s3 = s * s * s
    return s, 1.0 / s + d[0] * d[0] / s3, d[0] * d[1] / s3, 1.0 / s + d[1] * d[1] / s3


@njit(cache=True, inline="always")
def transfer(vx, vy, g1x, g1y, g2x, g2y):
    """The horizontal velocity (m/s) after the contact plane of slope (g1x, g1y) turns to (g2x, g2y);
    unchanged while the old slope is unknown (NaN: the first substep after a reset)."""
    if g1x != g1x:
        return vx, vy
    vz = g1x * vx + g1y * vy
    k1, k2 = 1.0 / math.sqrt(1.0 + g1x * g1x + g1y * g1y), 1.0 / math.sqrt(1.0 + g2x * g2x + g2y * g2y)
    n1x, n1y, n1z = -g1x * k1, -g1y * k1, k1
    n2x, n2y, n2z = -g2x * k2, -g2y * k2, k2
    vn2 = vx * n2x + vy * n2y + vz * n2z
    c12 = n1x * n2x + n1y * n2y + n1z * n2z
    return (
        0.6 * (vx - n2x * vn2) + 0.4 * (vx * c12 - n1x * vn2),
        0.6 * (vy - n2y * vn2) + 0.4 * (vy * c12 - n1y * vn2),
    )


def transfer_reference(vx, vy, g1x, g1y, g2x, g2y):
    """``transfer`` for arrays (M,)."""
    known = np.isfinite(g1x)
    g1x, g1y = np.where(known, g1x, 0.0), np.where(known, g1y, 0.0)
    vz = g1x * vx + g1y * vy
    k1, k2 = 1.0 / np.sqrt(1.0 + g1x * g1x + g1y * g1y), 1.0 / np.sqrt(1.0 + g2x * g2x + g2y * g2y)
    n1x, n1y, n1z = -g1x * k1, -g1y * k1, k1
    n2x, n2y, n2z = -g2x * k2, -g2y * k2, k2
    vn2 = vx * n2x + vy * n2y + vz * n2z
    c12 = n1x * n2x + n1y * n2y + n1z * n2z
    return (
        np.where(known, 0.6 * (vx - n2x * vn2) + 0.4 * (vx * c12 - n1x * vn2), vx),
        np.where(known, 0.6 * (vy - n2y * vn2) + 0.4 * (vy * c12 - n1y * vn2), vy),
    )
