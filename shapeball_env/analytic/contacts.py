"""Events at the edges of the rolling: leaving the surface, the rim, and balls touching balls.

Positions in m, velocities in m/s, in place on the arrays (2, M), M = worlds x dynamic balls.
- Off the surface: a ball whose centre leaves [0, rows] x [0, cols] pixel (PyBullet: it falls) is
  frozen where it left, with its last velocity, and reported off the surface.
- Rim (``SimConfig.rim``): walls whose inner faces are the surface's edges stop the ball where
  it touches them (centre a radius r inside), inelastically: the velocity component into the wall
  is removed.
- Ball-ball, in 3-D: a dynamic ball's centre rides at Z = h + r sqrt(1 + |grad h|^2) above its horizontal
  point (the offset surface of ``dynamics``, to second order in the slope; ``centre_above``), a static
  ball's at Z = r (PyBullet holds it where it was placed, on the flat skin). Balls touch when their
  centres are less than 2r apart in 3-D. They are then pushed apart horizontally, along their horizontal
  offset, to 2r in 3-D, and an impulse along the 3-D normal n changes their in-plane velocities
  (``pair_response``): with c = dD/dx of each ball (D the 3-D distance, c = n_xy + n_z grad Z: the
  normal as seen by a ball tied to its surface) and the surface's inverse mass
  I - grad Z grad Z^T / (1 + |grad Z|^2), the approach rate dD/dt < 0 becomes -e_r dD/dt, shared
  between two dynamic balls (equal masses), all on the dynamic ball against a static one
  (``BallSpec(static=True)``). On a level skin at equal heights: the discs' contact, which
  ``AnalyticConfig(ball_contact="discs")`` keeps everywhere (every centre level at Z = r; the ``-v0``
  ids).
- Restitution (``SimConfig.ball_restitution`` e): the impact is over before the skin's friction acts, so
  the balls part at e times their approach speed and keep their spin; the skin's friction then turns
  spin and speed into rolling, keeping the angular momentum about the skin contact, which leaves the
  rolling velocities' approach rate times -e_r, e_r = max((3/5)(1 + e) - 1, 0) (``rolling_restitution``;
  I = (2/3) M r^2). Below e = 2/3 the balls meet again until they roll together (e_r = 0). A ball rolling
  at u head-on into one at rest: u (1 - e_r) / 2 and u (1 + e_r) / 2.
- Friction (``SimConfig.ball_ball_friction`` mu, 3-D contact only; 0 by default; the discs stay frictionless):
  Coulomb friction against the sliding of the balls' surfaces where they touch, each ball spinning as it rolls
  (omega = n_s x V / r, n_s its skin normal, V its 3-D velocity). The impact of free balls (the skin acts
  after it, as above) takes J1 = (1 + e) w / 2 per unit mass at the approach rate w (a static partner:
  (1 + e) w) and a friction impulse up to mu J1 against the sliding s, at most the |s| / 5 that stops it
  (static partner: 2 |s| / 5; I = (2/3) M r^2); where the balls stay pressed together (e < 2/3: the
  rolling impulse J = lambda / (3/5) > J1) the rest, mu (J - J1), slides. The skin then turns each ball's
  new spin and speed into rolling about its skin contact (``friction_response``): an impulse P at the
  point r m from the centre (m the unit vector to the other ball) changes the rolling velocity by
  (3/5) (P_t + P (m . n_s) - m (P . n_s)) / M, P_t its part along the skin. A ball rolling at u head-on into
  one at rest (mu small enough to slide): both lose (3/5) mu J of speed, J = (5/6) (1 + e_r) u.
"""

from __future__ import annotations

import numpy as np

from ..models.rolling_losses import HOLLOW_FACTOR


def rolling_restitution(restitution: float) -> float:
    """The restitution e_r of the rolling velocities after an impact of restitution e (module docstring)."""
    return max(HOLLOW_FACTOR * (1.0 + restitution) - 1.0, 0.0)


def centre_above(h, hx, hy, hxx, hxy, hyy, r):
    """(Z m, dZ/dx, dZ/dy) of a ball's centre above a horizontal point from the skin's h (m), grad h and
    Hess h (1/m) there: the offset surface (``dynamics``), Z = h + r sqrt(1 + |grad h|^2). Numbers or arrays."""
    s = (1.0 + hx * hx + hy * hy) ** 0.5
    q = r / s
    return h + r * s, hx + q * (hxx * hx + hxy * hy), hy + q * (hxy * hx + hyy * hy)


def pair_response(nx, ny, nz, gax, gay, gbx, gby, dynamic_b):
    """For the 3-D unit normal n from ball b to ball a and the balls' surface slopes grad Z: the in-plane
    normals c_a, c_b (dD/dt = c_a . v_a - c_b . v_b), the velocity changes per unit impulse u_a, u_b (the
    surface's inverse mass times c) and k = c_a . u_a + c_b . u_b (the second term only where b is dynamic:
    ``dynamic_b`` 1, else 0). Numbers or arrays."""
    cax, cay, cbx, cby = nx + nz * gax, ny + nz * gay, nx + nz * gbx, ny + nz * gby
    ta = (gax * cax + gay * cay) / (1.0 + gax * gax + gay * gay)
    tb = (gbx * cbx + gby * cby) / (1.0 + gbx * gbx + gby * gby)
    uax, uay, ubx, uby = cax - ta * gax, cay - ta * gay, cbx - tb * gbx, cby - tb * gby
    return cax, cay, cbx, cby, uax, uay, ubx, uby, cax * uax + cay * uay + dynamic_b * (cbx * ubx + cby * uby)


def friction_response(nx, ny, nz, gax, gay, gbx, gby, vax, vay, vbx, vby, dynamic_b, lam, rate, restitution, mu):
    """The in-plane velocity changes (dvax, dvay, dvbx, dvby) that Coulomb friction ``mu`` gives balls a and b
    (module docstring) at the 3-D unit normal n from b to a, for their surface slopes grad Z, their velocities
    before the contact's impulse (b's 0 where static: ``dynamic_b`` 0), the rolling normal impulse ``lam``
    (``BallContacts._resolve``), the approach rate ``rate`` (< 0) and the balls' restitution e. Numbers or
    arrays (one formula for numpy and numba: min and max written with abs)."""
    ka, kb = (1.0 + gax * gax + gay * gay) ** -0.5, (1.0 + gbx * gbx + gby * gby) ** -0.5
    sax, say, saz = -gax * ka, -gay * ka, ka  # skin normals
    sbx, sby, sbz = -gbx * kb, -gby * kb, kb
    vaz, vbz = gax * vax + gay * vay, gbx * vbx + gby * vby  # 3-D velocities along the surfaces
    # each ball's surface velocity where they touch (r m from its centre, m = -n for a, +n for b): V + (n_s x V) x m
    van, vbn = vax * nx + vay * ny + vaz * nz, vbx * nx + vby * ny + vbz * nz
    qa, qb = sax * nx + say * ny + saz * nz, sbx * nx + sby * ny + sbz * nz  # n . n_s
    sx = vax * (1.0 - qa) + sax * van - (vbx * (1.0 + qb) - sbx * vbn) * dynamic_b
    sy = vay * (1.0 - qa) + say * van - (vby * (1.0 + qb) - sby * vbn) * dynamic_b
    sz = vaz * (1.0 - qa) + saz * van - (vbz * (1.0 + qb) - sbz * vbn) * dynamic_b
    sn = sx * nx + sy * ny + sz * nz
    sx, sy, sz = sx - sn * nx, sy - sn * ny, sz - sn * nz  # the sliding, across n
    slide = (sx * sx + sy * sy + sz * sz) ** 0.5
    total = lam / HOLLOW_FACTOR  # J per unit mass
    impact = (1.0 + restitution) * abs(rate) / (1.0 + dynamic_b)
    impact = 0.5 * (impact + total - abs(impact - total))  # min(J1, J)
    stop = (1.0 - HOLLOW_FACTOR) * (1.0 - 0.5 * dynamic_b) * slide  # |s| / 5 (pair), 2 |s| / 5 (static)
    friction = 0.5 * (mu * impact + stop - abs(mu * impact - stop)) + mu * (total - impact)
    scale = friction / (0.5 * (slide + 1e-300 + abs(slide - 1e-300)))  # F / max(|s|, tiny)
    fx, fy, fz = -scale * sx, -scale * sy, -scale * sz  # the impulse on a per unit mass
    fa, fb = fx * sax + fy * say + fz * saz, fx * sbx + fy * sby + fz * sbz  # f . n_s
    h = HOLLOW_FACTOR
    return (
        h * (fx - sax * fa - fx * qa + nx * fa),
        h * (fy - say * fa - fy * qa + ny * fa),
        h * (-fx + sbx * fb - fx * qb + nx * fb) * dynamic_b,
        h * (-fy + sby * fb - fy * qb + ny * fb) * dynamic_b,
    )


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
    """Contacts between the balls of each world (pairs fixed by the ball specs), in 3-D."""

    def __init__(
        self,
        n_dynamic: int,
        n_static: int,
        radius_m: float,
        restitution: float = 0.0,
        in_3d: bool = True,
        friction: float = 0.0,
    ):
        """``restitution``: the balls' ``ball_restitution`` e (the rolling one, e_r, acts); ``in_3d`` False:
        discs at one height (``AnalyticConfig.ball_contact = "discs"``), always frictionless; ``friction``: the
        balls' ``ball_ball_friction`` mu in 3-D."""
        self.dyn_pairs = [(i, j) for i in range(n_dynamic) for j in range(i + 1, n_dynamic)]
        self.static_pairs = [(i, k) for i in range(n_dynamic) for k in range(n_static)]
        self.r, self.n_dynamic = radius_m, n_dynamic
        self.d2 = (2.0 * radius_m) ** 2
        self.e, self.e_r = restitution, rolling_restitution(restitution)
        self.in_3d = in_3d
        self.mu = friction if in_3d else 0.0

    @property
    def any(self) -> bool:
        return bool(self.dyn_pairs or self.static_pairs)

    def apply(self, p3: np.ndarray, v3: np.ndarray, moving3: np.ndarray, static_p: np.ndarray, centres) -> None:
        """p3, v3 (N, n_dynamic, 2) views, written in place; moving3 (N, n_dynamic) bool; static_p
        (N, n_static, 2); ``centres(balls, xy)``: (Z, dZ/dx, dZ/dy), each (k,), of the dynamic balls
        ``balls`` (k,) (flat index world * n_dynamic + ball) at xy (k, 2) m (``centre_above``)."""
        nd = self.n_dynamic
        if not self.in_3d:
            centres = self._level
        for i, j in self.dyn_pairs:
            d = p3[:, i] - p3[:, j]
            near = ((d * d).sum(axis=1) < self.d2) & moving3[:, i] & moving3[:, j]
            if near.any():  # horizontally within 2r: maybe within 2r in 3-D
                w = np.flatnonzero(near)
                za, gax, gay = centres(w * nd + i, p3[w, i])
                zb, gbx, gby = centres(w * nd + j, p3[w, j])
                self._resolve(p3, v3, w, i, j, d[w], za - zb, (gax, gay, gbx, gby))
        for i, k in self.static_pairs:
            d = p3[:, i] - static_p[:, k]
            near = ((d * d).sum(axis=1) < self.d2) & moving3[:, i]
            if near.any():
                w = np.flatnonzero(near)
                za, gax, gay = centres(w * nd + i, p3[w, i])
                zero = np.zeros(len(w))
                self._resolve(p3, v3, w, i, None, d[w], za - self.r, (gax, gay, zero, zero))

    def _level(self, balls: np.ndarray, xy_m: np.ndarray):
        """Discs: every centre at a static ball's height, level."""
        zero = np.zeros(len(balls))
        return zero + self.r, zero, zero

    def _resolve(self, p3, v3, w, i, j, d, dz, slopes) -> None:
        """Ball i against ball j (None: a static ball) in the worlds w where their centres are nearer than 2r
        in 3-D; d (k, 2) m and dz (k,) m from j to i; ``slopes`` (dZ/dx, dZ/dy of i, of j)."""
        dist = np.sqrt((d * d).sum(axis=1) + dz * dz)
        hit = dist < 2.0 * self.r
        if not hit.any():
            return
        w, d, dz, dist = w[hit], d[hit], dz[hit], dist[hit]
        gax, gay, gbx, gby = (g[hit] for g in slopes)
        flat = np.sqrt((d * d).sum(axis=1))
        ex, ey = _unit(d[:, 0], d[:, 1], flat)
        nx, ny = _unit(d[:, 0], d[:, 1], dist)
        nz = np.where(dist > 0, dz / np.where(dist > 0, dist, 1.0), 0.0)
        ov = np.sqrt(np.maximum(self.d2 - dz * dz, 0.0)) - flat
        dynamic = j is not None
        cax, cay, cbx, cby, uax, uay, ubx, uby, k = pair_response(nx, ny, nz, gax, gay, gbx, gby, float(dynamic))
        rate = cax * v3[w, i, 0] + cay * v3[w, i, 1]
        share = 0.5 if dynamic else 1.0
        p3[w, i, 0] += share * ov * ex
        p3[w, i, 1] += share * ov * ey
        if dynamic:
            rate = rate - (cbx * v3[w, j, 0] + cby * v3[w, j, 1])
            p3[w, j, 0] -= share * ov * ex
            p3[w, j, 1] -= share * ov * ey
        lam = np.where(k > 0, -(1.0 + self.e_r) * np.minimum(rate, 0.0) / np.where(k > 0, k, 1.0), 0.0)
        if self.mu > 0:
            vb = v3[w, j] if dynamic else np.zeros((len(w), 2))
            dvax, dvay, dvbx, dvby = friction_response(
                nx, ny, nz, gax, gay, gbx, gby, v3[w, i, 0], v3[w, i, 1], vb[:, 0], vb[:, 1], float(dynamic),
                lam, np.minimum(rate, 0.0), self.e, self.mu,
            )  # fmt: skip
        v3[w, i, 0] += lam * uax
        v3[w, i, 1] += lam * uay
        if dynamic:
            v3[w, j, 0] -= lam * ubx
            v3[w, j, 1] -= lam * uby
        if self.mu > 0:
            v3[w, i, 0] += dvax
            v3[w, i, 1] += dvay
            if dynamic:
                v3[w, j, 0] += dvbx
                v3[w, j, 1] += dvby


def _unit(x: np.ndarray, y: np.ndarray, norm: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(x, y) / norm, (1, 0) where norm is 0 (coincident centres)."""
    ok = norm > 0
    safe = np.where(ok, norm, 1.0)
    return np.where(ok, x / safe, 1.0), np.where(ok, y / safe, 0.0)
