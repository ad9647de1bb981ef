"""Two rolling hollow balls colliding: both backends against the closed form of an inelastic, frictionless contact.

A ball rolling at u into a ball at rest, restitution 0, no friction between the balls: the normal parts of
their rolling velocities end equal (u.n / 2 each), the tangential parts unchanged. On PyBullet the first
impulse leaves the striking ball's spin, which the skin's friction turns back into forward speed until the
balls touch again: the rolling velocities (angular momentum about each ball's skin contact) end as in
the one inelastic contact of the analytic model.
"""

import numpy as np
import pytest

from shapeball_env.analytic import AnalyticDisplay
from shapeball_env.config import NO_DISSIPATION, display_config
from shapeball_env.display import BallSpec
from shapeball_env.sim.sim_display import SimDisplay

SPEED_PX_S = 2.0
RADIUS_PX = 20.0 / 60.0


def collide(cls, offset_px: float, **fields) -> np.ndarray:
    """Both balls' velocities (2, 2) pixel/s 2 s after ball 0 was launched at ball 1, ``offset_px`` to its side."""
    cfg = display_config("default", actuator_tau_s=0.0, dissipation=NO_DISSIPATION, **fields)
    d = cls(cfg, [BallSpec(), BallSpec()])
    d.reset(np.array([[3.0, 5.0], [4.5, 5.0 + offset_px]]), seed=0)
    d.advance()  # at rest on the skin
    d.set_ball_velocities_px_s(np.array([[SPEED_PX_S, 0.0], [0.0, 0.0]]))
    for _ in range(52):
        s = d.advance()
    d.close()
    return s.velocities


def closed_form(offset_px: float) -> np.ndarray:
    n = np.array([np.sqrt((2 * RADIUS_PX) ** 2 - offset_px**2), offset_px]) / (2 * RADIUS_PX)  # from ball 0 to 1
    u = np.array([SPEED_PX_S, 0.0])
    shared = 0.5 * (u @ n) * n
    return np.stack([u - shared, shared])


@pytest.mark.parametrize("cls", [SimDisplay, AnalyticDisplay], ids=["pybullet", "analytic"])
@pytest.mark.parametrize("offset_px", [0.0, 0.4], ids=["head-on", "glancing"])
def test_a_collision_of_two_rolling_balls_ends_as_the_closed_form(cls, offset_px):
    np.testing.assert_allclose(collide(cls, offset_px), closed_form(offset_px), atol=0.03)


def test_friction_between_balls_brakes_a_head_on_collision_on_pybullet():
    """With the v0 ids' ball-ball friction (0.8^2) the spin rubs at the contact and both balls end slower."""
    v = collide(SimDisplay, 0.0, ball_ball_friction=0.64)
    assert v[0, 0] < 0.9 * 0.5 * SPEED_PX_S and abs(v[0, 0] - v[1, 0]) < 0.05
