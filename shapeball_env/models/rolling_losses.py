"""The ball's losses while it rolls: one formula for every simulator (``config.Dissipation``).

Per substep of dt (s), after the contacts have acted, on the ball's velocity along the surface u
(m/s) and its rolling spin together (scaling both keeps a ball that rolls without slipping rolling):

  damping:             u *= exp(-c dt)                                 c = damping_per_s (1/s)
  rolling resistance:  |u| -= (3/5) (b / r) (N / M) dt, clamped at 0    b = rolling_resistance_mm, r the radius,
                                                                       N / M the normal force per mass (m/s^2)

3/5 = 1 / (1 + I / (M r^2)) for a hollow sphere (I = (2/3) M r^2): a resisting torque b N on a ball
that rolls without slipping decelerates it by (3/5) (b / r) (N / M); on a flat skin at rest, N / M = g.
Damping also acts off the skin (air drag). The analytic backend (``analytic.dynamics``, its numba
kernel) and PyBullet with ``Dissipation(model="applied")`` (``sim.sim_display``) both call these
functions, so the losses do not depend on either's physics rate.
"""

from __future__ import annotations

import math

import numpy as np

HOLLOW_FACTOR = 3.0 / 5.0  # 1 / (1 + I / (M r^2)), I = (2/3) M r^2


def damping_factor(damping_per_s: float, dt_s: float) -> float:
    """exp(-c dt): the factor on the velocity and spin per substep of ``dt_s`` (s)."""
    return math.exp(-damping_per_s * dt_s)


def rolling_factor(rolling_resistance_mm: float, ball_radius_mm: float) -> float:
    """(3/5) b / r (dimensionless): the rolling resistance's deceleration per unit normal force per mass."""
    return HOLLOW_FACTOR * rolling_resistance_mm / ball_radius_mm


def speed_scale(speed_m_s: float, normal_per_mass_m_s2: float, k_roll: float, dt_s: float) -> float:
    """The factor max(|u| - k_roll (N / M) dt, 0) / |u| on the velocity along the surface (1 at rest).

    Plain arithmetic on floats, so numba compiles it for the analytic kernel."""
    if speed_m_s <= 0.0:
        return 1.0
    return max(speed_m_s - k_roll * normal_per_mass_m_s2 * dt_s, 0.0) / speed_m_s


def speed_scale_array(speed_m_s: np.ndarray, normal_per_mass_m_s2: np.ndarray, k_roll, dt_s) -> np.ndarray:
    """``speed_scale`` element-wise over arrays (k_roll and dt_s arrays or floats)."""
    loss = k_roll * normal_per_mass_m_s2 * dt_s
    return np.maximum(speed_m_s - loss, 0.0) / np.where(speed_m_s > 0.0, speed_m_s, 1.0)
