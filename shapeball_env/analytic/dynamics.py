"""A hollow ball rolling without slipping on the moving skin: the equations of one substep.

SI inside (m, m/s, s). The ball's centre rides the offset surface H, the skin h raised by the ball
radius r along its normal; with g = grad h, K = Hess h (1/m), all at the ball's horizontal centre:

  grad H = g + r K g / sqrt(1 + |g|^2)                       (dimensionless)
  Hess H = K (I - r K)^-1                                    (1/m; valid while r |curvature| < 1)
  a      = -((3/5) G + v^T Hess H v) grad H / (1 + |grad H|^2)   (m/s^2, horizontal)

G = 9.81 m/s^2; 3/5 = 1 / (1 + I / (M r^2)) for a hollow sphere, I = (2/3) M r^2 (no 3/5 on the
centripetal term). On a static slope of angle theta this is exactly cos(theta) (3/5) G sin(theta).
Evaluating at the ball centre instead of the offset surface costs 0.23 pixel over an APF run.

Dissipation (``config.Dissipation``), after the velocity update of each substep dt, the formula of
``models.rolling_losses`` that PyBullet applies too:
  damping: v *= exp(-c dt) (c in 1/s);
  rolling resistance: |v| -= (3/5) (b / r) (N / M) dt, clamped at 0, b the rolling-resistance arm
  (m; it may vary with the speed: ``rolling_losses.SpeedLaw``), N / M = max(G + v^T Hess H v, 0) /
  sqrt(1 + |grad H|^2) the normal force per mass (m/s^2).
Integration: semi-implicit Euler, v first, then x += v dt.

Contact (``AnalyticConfig.contact``): the offset surface above, or the footprint contact
(``footprint``), which gives grad H and Hess H of the exact sphere-on-skin contact for any skin; with
it the velocity first goes through the rolling transfer from the last substep's contact plane to this
one (``footprint.transfer``: the ball keeps its spin where the contact jumps), which takes the place of
the centripetal term v^T Hess H v in a; the losses are as above.

Flight (``AnalyticConfig.flight``, on by default): a ball leaves a skin that falls away faster than it can
follow and lands again (``flight``).

Optional skin push (``AnalyticConfig.skin_velocity_push``): the skin's vertical velocity under the
ball over a skin update is w = (h_new - h_old) / dt_update; a change dw of it is a normal impulse
that keeps the ball on the skin and changes its horizontal velocity by -dw grad H / (1 + |grad H|^2)
(its velocity along the surface is unchanged).
"""

from __future__ import annotations

import numpy as np

from .. import units
from ..config import SimConfig
from ..models import rolling_losses
from ..models.rolling_losses import HOLLOW_FACTOR
from . import flight as air
from .surface import SurfaceSampler

__all__ = ["HOLLOW_FACTOR", "MIN_CONTACT_DET", "RollingBall"]
# Floor of det(I - r Hess h) in the offset surface's curvature: where the skin curves up more tightly than
# the ball (square pads' narrow edges), the ball bridges the hollow; the floor caps the curvature at 4x the
# skin's instead of dividing by zero. Never reached on the spline skins (APF bumps: det > 0.8).
MIN_CONTACT_DET = 0.25


class RollingBall:
    """Constants and the substep for M balls at once (each on its own world's skin)."""

    def __init__(self, config: SimConfig, dt_s: float, footprint_n: int = 0, flight: bool = False):
        self.r = units.mm_to_m(config.ball_diameter_mm / 2)
        self.dt = dt_s
        self.footprint_n = footprint_n  # > 0: the footprint contact's search grid (``footprint``)
        self.flight = flight  # the ball may leave the skin (``flight``)
        self.g = units.G_M_S2
        self.damp, self.k_roll = self.losses(config)
        self.law = rolling_losses.speed_law(config.dissipation, config.ball_diameter_mm / 2, config.pitch_mm)

    def losses(self, config: SimConfig) -> tuple[float, float]:
        """(exp(-c dt), (3/5) b / r) of ``config``'s dissipation: the per-substep damping factor and the
        rolling-resistance factor."""
        d = config.dissipation
        return rolling_losses.damping_factor(d.damping_per_s, self.dt), rolling_losses.rolling_factor(
            d.rolling_resistance_mm, config.ball_diameter_mm / 2
        )

    def offset_surface(self, hx, hy, hxx, hxy, hyy):
        """(grad H x, y; Hess H xx, xy, yy) of the offset surface from h's derivatives."""
        r = self.r
        q = r / np.sqrt(1.0 + hx * hx + hy * hy)
        gx = hx + q * (hxx * hx + hxy * hy)
        gy = hy + q * (hxy * hx + hyy * hy)
        det_k = hxx * hyy - hxy * hxy
        inv_det = 1.0 / np.maximum(1.0 - r * (hxx + hyy) + r * r * det_k, MIN_CONTACT_DET)
        return gx, gy, (hxx - r * det_k) * inv_det, hxy * inv_det, (hyy - r * det_k) * inv_det

    def contact_surface(self, p, sampler: SurfaceSampler, padded_flat, offsets):
        """(Z m; grad H x, y; Hess H xx, xy, yy) of the surface the centres at p (2, M) m ride; Z the offset
        surface's height (``contacts.centre_above``; 0 with the footprint contact unless the ball may fly)."""
        if self.footprint_n:
            from .footprint import contact_reference  # needs numba (the compiled twin lives beside it)

            out = contact_reference(sampler, padded_flat, offsets, p, self.r, self.footprint_n, MIN_CONTACT_DET)
            z = np.zeros(p.shape[1])
            if self.flight:
                h, hx, hy = sampler.evaluate(padded_flat, offsets, p)[:3]
                z = h + self.r * np.sqrt(1.0 + hx * hx + hy * hy)
            return (z, *out)
        h, hx, hy, hxx, hxy, hyy = sampler.evaluate(padded_flat, offsets, p)
        return (h + self.r * np.sqrt(1.0 + hx * hx + hy * hy), *self.offset_surface(hx, hy, hxx, hxy, hyy))

    def substep(self, p, v, sampler: SurfaceSampler, padded_flat, offsets, dt_col, damp_col, k_roll_col, state) -> None:
        """Advance positions p (2, M) m and velocities v (2, M) m/s in place by one substep.

        dt_col (M,) is dt for moving balls and 0 for frozen ones; damp_col (M,) exp(-c dt) or 1;
        k_roll_col (M,) the rolling-resistance factor (3/5) b / r of each ball's world; state
        (``flight.STATE_ROWS``, M) the contact's slope at the last substep (NaN: none yet) and the flight,
        updated in place."""
        z, gx, gy, kxx, kxy, kyy = self.contact_surface(p, sampler, padded_flat, offsets)
        flying = self.airborne(state, v, z, gx, gy, dt_col) if self.flight else None
        damp_air = damp_col
        if flying is not None:
            dt_col, damp_col = np.where(flying, 0.0, dt_col), np.where(flying, 1.0, damp_col)
        vx, vy = v[0], v[1]
        vkv = kxx * vx * vx + 2.0 * kxy * vx * vy + kyy * vy * vy
        s = 1.0 + gx * gx + gy * gy
        if self.footprint_n:  # the rolling transfer carries the constraint's curvature (``footprint``)
            from .footprint import transfer_reference

            tx, ty = transfer_reference(vx, vy, state[air.SLOPE], state[air.SLOPE + 1], gx, gy)
            moving = dt_col > 0.0
            vx[:], vy[:] = np.where(moving, tx, vx), np.where(moving, ty, vy)
            keep = flying if flying is not None else False
            state[air.SLOPE], state[air.SLOPE + 1] = (
                np.where(keep, state[air.SLOPE], gx),
                np.where(keep, state[air.SLOPE + 1], gy),
            )
            f = HOLLOW_FACTOR * self.g / s * dt_col
        else:
            f = (HOLLOW_FACTOR * self.g + vkv) / s * dt_col
        vx -= f * gx
        vy -= f * gy
        v *= damp_col
        law = self.law
        rolling = (k_roll_col > 0.0) | rolling_losses.has_losses(0.0, law)
        if rolling.any():
            speed = np.sqrt(vx * vx + vy * vy)
            normal = np.maximum(self.g + vkv, 0.0) / np.sqrt(s)
            v *= np.where(rolling, rolling_losses.speed_scale_array(speed, normal, k_roll_col, dt_col, law), 1.0)
        p += v * dt_col
        if flying is not None:
            self.fly(p, v, state, flying, z, gx, gy, dt_col, damp_air)

    def airborne(self, state, v, z, gx, gy, dt_col) -> np.ndarray:
        """(M,) bool: the balls in the air this substep (``flight``); lands those whose contact surface's
        height z (M,) m reached their centre and takes off the rolling ones it fell more than g dt^2 / 2
        below, in place (``kernel_numba.airborne``)."""
        live = dt_col > 0.0
        up = live & (state[air.AIRBORNE] > 0.0)
        land = up & (z >= state[air.HEIGHT])
        if land.any():
            i = np.flatnonzero(land)
            s = state[:, i]
            v[0, i], v[1, i] = air.landing(
                v[0, i], v[1, i], s[air.LIFT], s[air.SPIN], s[air.SPIN + 1], s[air.SPIN + 2], gx[i], gy[i]
            )
            state[air.AIRBORNE, i], state[air.SLOPE, i], state[air.SLOPE + 1, i] = 0.0, gx[i], gy[i]
        with np.errstate(invalid="ignore"):  # NaN height: no substep yet
            off = live & ~up & (z < state[air.HEIGHT] - 0.5 * self.g * dt_col * dt_col)
        if off.any():
            i = np.flatnonzero(off)
            lift = air.takeoff(v[0, i], v[1, i], state[air.SLOPE, i], state[air.SLOPE + 1, i])
            state[air.AIRBORNE, i] = 1.0
            state[air.LIFT : air.SPIN + 3, i] = np.stack(lift)
        return up & ~land | off

    def fly(self, p, v, state, flying, z, gx, gy, dt_col, damp_col) -> None:
        """The rolling balls' next centre heights (the takeoff test) and one substep in the air for the
        ``flying`` ones (``kernel_numba.fly``): damping only, gravity on the vertical velocity."""
        roll = ~flying
        state[air.HEIGHT, roll] = z[roll] + (gx[roll] * v[0, roll] + gy[roll] * v[1, roll]) * dt_col[roll]
        state[air.SLOPE, roll], state[air.SLOPE + 1, roll] = gx[roll], gy[roll]
        if flying.any():
            i = np.flatnonzero(flying)
            d, t = damp_col[i], self.dt
            v[:, i] *= d
            state[air.LIFT, i] = state[air.LIFT, i] * d - self.g * t
            state[air.SPIN : air.SPIN + 3, i] *= d
            state[air.HEIGHT, i] += state[air.LIFT, i] * t
            p[:, i] += v[:, i] * t

    def skin_push(self, p, v, sampler, padded_old, padded_new, offsets, dt_update, w_prev, moving) -> np.ndarray:
        """Apply the optional skin push in place; returns the skin's vertical velocity w (M,) m/s."""
        h_old = sampler.evaluate(padded_old, offsets, p)[0]
        h_new, hx, hy, hxx, hxy, hyy = sampler.evaluate(padded_new, offsets, p)
        w = (h_new - h_old) / dt_update
        gx, gy = self.offset_surface(hx, hy, hxx, hxy, hyy)[:2]
        dv = -(w - w_prev) * moving / (1.0 + gx * gx + gy * gy)
        v[0] += dv * gx
        v[1] += dv * gy
        return w
