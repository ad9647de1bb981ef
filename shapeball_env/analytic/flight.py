"""The ball in the air: it leaves a skin that falls away faster than it can follow, and lands again.

SI (m, m/s, s). Each dynamic ball carries a state of 8 rows (``STATE_ROWS``; ``AnalyticBatch``): 0-1 the
contact surface's slope grad Z at the last substep (the offset surface of ``dynamics``, or the footprint
contact's), 2 airborne (1.0) or rolling (0.0), 3 the centre's height Z_c (m; while rolling, the height it
reaches at the next substep, Z + grad Z . v dt), 4 its vertical velocity w (m/s, in the air), 5-7 the spin
r omega (m/s, in the air).

Takeoff: where the contact surface under a rolling ball's new position lies more than g dt^2 / 2 below
Z_c (the skin's update dropped it faster than the ball falls, or a crest curves away faster than g / v^2),
the ball leaves it with the velocity V = (v, grad Z . v) and the spin of rolling, r omega = n x V (n the
last contact normal; ``takeoff``).
In the air: v, w and the spin decay by the damping only; w -= g dt; Z_c += w dt; x += v dt.
Landing: once Z(x) >= Z_c the ball lands and rolls on at once, its angular momentum about the contact point
kept (impulses at the contact only; I = (2/3) M r^2; ``landing``):

  V' = (3/5) (V - n (V . n)) + (2/5) (r omega x n)

(``footprint.transfer`` for a ball that rolled on the old plane). PyBullet's ball does the same: a skin
updated once per control period that drops 7 mm under it leaves it in the air for the whole period.
"""

from __future__ import annotations

from ..models.rolling_losses import HOLLOW_FACTOR

STATE_ROWS = 8
SLOPE, AIRBORNE, HEIGHT, LIFT, SPIN = 0, 2, 3, 4, 5  # first rows of each part of the state


def takeoff(vx, vy, gx, gy):
    """(w, r omega x, y, z) of a ball rolling at horizontal velocity (vx, vy) m/s on a surface of slope
    (gx, gy) as it leaves it. Numbers or arrays."""
    k = (1.0 + gx * gx + gy * gy) ** -0.5
    nx, ny, nz = -gx * k, -gy * k, k
    vz = gx * vx + gy * vy
    return vz, ny * vz - nz * vy, nz * vx - nx * vz, nx * vy - ny * vx


def landing(vx, vy, vz, sx, sy, sz, gx, gy):
    """The horizontal velocity (m/s) of a ball landing at (vx, vy, vz) m/s with spin r omega = (sx, sy, sz)
    m/s on a surface of slope (gx, gy), rolling at once. Numbers or arrays."""
    k = (1.0 + gx * gx + gy * gy) ** -0.5
    nx, ny, nz = -gx * k, -gy * k, k
    vn = vx * nx + vy * ny + vz * nz
    h = HOLLOW_FACTOR
    return h * (vx - nx * vn) + (1.0 - h) * (sy * nz - sz * ny), h * (vy - ny * vn) + (1.0 - h) * (sz * nx - sx * nz)
