"""Unit conventions and the one place where they become SI.

Across the package: surface positions are in **pixels** (1 pixel = one actuator pitch), velocities in
pixel/s, heights in **mm**, time in seconds. Only the physics backend and the PPF's Eq. (7) need SI;
they convert here.
"""

G_M_S2 = 9.81
"""Gravitational acceleration, m/s^2."""


def px_to_m(value_px, pitch_mm: float):
    """Pixels (or pixel/s) to metres (or m/s) for an actuator pitch in mm."""
    return value_px * (pitch_mm * 1e-3)


def m_to_px(value_m, pitch_mm: float):
    """Metres (or m/s) to pixels (or pixel/s) for an actuator pitch in mm."""
    return value_m / (pitch_mm * 1e-3)


def mm_to_m(value_mm):
    """Millimetres to metres."""
    return value_mm * 1e-3


def m_to_mm(value_m):
    """Metres to millimetres."""
    return value_m * 1e3
