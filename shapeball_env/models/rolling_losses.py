"""The ball's losses while it rolls: one formula for every simulator (``config.Dissipation``).

Per substep of dt (s), after the contacts have acted, on the ball's velocity along the surface u
(m/s) and its rolling spin together (scaling both keeps a ball that rolls without slipping rolling):

  damping:             u *= exp(-c dt)                                 c = damping_per_s (1/s)
  rolling resistance:  |u| -= (3/5) (b(|u|) / r) (N / M) dt, clamped at 0    r the radius,
                                                                       N / M the normal force per mass (m/s^2)

with the rolling arm b (mm) varying with the speed (both terms off by default):

  b(u) = b_inf + b_slow exp(-u / u_slow)            b_inf = rolling_resistance_mm, b_slow = low_speed_resistance_mm,
                                                    u_slow = low_speed_scale_px_s (large at low speed, b_inf fast)
  b(u) = max(b(u), r tan(theta_b))  while u < u_rest    theta_b = breakaway_slope_deg, u_rest = breakaway_speed_px_s

The second is the static sinkage of a ball at rest in the soft skin: it must climb a rim of slope
theta_b, so it stays on a skin sloped less than theta_b (a torque r M g sin(theta) against
b N = r tan(theta_b) M g cos(theta)) and above it rolls off with (3/5) g (sin(theta) - tan(theta_b) cos(theta)).

3/5 = 1 / (1 + I / (M r^2)) for a hollow sphere (I = (2/3) M r^2): a resisting torque b N on a ball
that rolls without slipping decelerates it by (3/5) (b / r) (N / M); on a flat skin at rest, N / M = g.
Damping also acts off the skin (air drag). The analytic backend (``analytic.dynamics``, its numba
kernel) and PyBullet with ``Dissipation(model="applied")`` (``sim.sim_display``) both call these
functions, so the losses do not depend on either's physics rate.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from .. import units

HOLLOW_FACTOR = 3.0 / 5.0  # 1 / (1 + I / (M r^2)), I = (2/3) M r^2


class SpeedLaw(NamedTuple):
    """The speed-dependent terms of the rolling arm as factors like ``rolling_factor``'s (SI; zeros: off)."""

    k_slow: float = 0.0  # (3/5) b_slow / r
    inv_u_slow: float = 0.0  # 1 / u_slow, s/m
    k_rest: float = 0.0  # (3/5) tan(theta_b)
    u_rest: float = 0.0  # m/s


NO_SPEED_LAW = SpeedLaw()


def damping_factor(damping_per_s: float, dt_s: float) -> float:
    """exp(-c dt): the factor on the velocity and spin per substep of ``dt_s`` (s)."""
    return math.exp(-damping_per_s * dt_s)


def rolling_factor(rolling_resistance_mm: float, ball_radius_mm: float) -> float:
    """(3/5) b / r (dimensionless): the rolling resistance's deceleration per unit normal force per mass."""
    return HOLLOW_FACTOR * rolling_resistance_mm / ball_radius_mm


def speed_law(dissipation, ball_radius_mm: float, pitch_mm: float) -> SpeedLaw:
    """The ``SpeedLaw`` of a ``config.Dissipation`` for a ball of ``ball_radius_mm`` on a ``pitch_mm`` grid."""
    d = dissipation
    return SpeedLaw(
        rolling_factor(d.low_speed_resistance_mm, ball_radius_mm),
        1.0 / units.px_to_m(d.low_speed_scale_px_s, pitch_mm),
        HOLLOW_FACTOR * math.tan(math.radians(d.breakaway_slope_deg)),
        units.px_to_m(d.breakaway_speed_px_s, pitch_mm) if d.breakaway_slope_deg > 0 else 0.0,
    )


def has_losses(k_roll: float, law: SpeedLaw) -> bool:
    """Whether any rolling resistance acts (a constant arm or a speed-dependent term)."""
    return k_roll > 0.0 or law.k_slow > 0.0 or law.u_rest > 0.0


def speed_scale(
    speed_m_s: float,
    normal_per_mass_m_s2: float,
    k_roll: float,
    dt_s: float,
    k_slow: float = 0.0,
    inv_u_slow: float = 0.0,
    k_rest: float = 0.0,
    u_rest: float = 0.0,
) -> float:
    """The factor max(|u| - k(|u|) (N / M) dt, 0) / |u| on the velocity along the surface (1 at rest), with
    k(u) = k_roll + k_slow exp(-u / u_slow), at least k_rest below u_rest (``SpeedLaw``'s fields).

    Plain arithmetic on floats, so numba compiles it for the analytic kernel."""
    if speed_m_s <= 0.0:
        return 1.0
    k = k_roll + k_slow * math.exp(-speed_m_s * inv_u_slow) if k_slow > 0.0 else k_roll
    if speed_m_s < u_rest:
        k = max(k, k_rest)
    return max(speed_m_s - k * normal_per_mass_m_s2 * dt_s, 0.0) / speed_m_s


def speed_scale_array(
    speed_m_s: np.ndarray, normal_per_mass_m_s2: np.ndarray, k_roll, dt_s, law: SpeedLaw = NO_SPEED_LAW
) -> np.ndarray:
    """``speed_scale`` element-wise over arrays (k_roll and dt_s arrays or floats; ``law`` the same for all)."""
    k = k_roll + law.k_slow * np.exp(-speed_m_s * law.inv_u_slow) if law.k_slow > 0.0 else k_roll
    if law.u_rest > 0.0:
        k = np.where(speed_m_s < law.u_rest, np.maximum(k, law.k_rest), k)
    loss = k * normal_per_mass_m_s2 * dt_s
    return np.maximum(speed_m_s - loss, 0.0) / np.where(speed_m_s > 0.0, speed_m_s, 1.0)
