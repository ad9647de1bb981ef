"""The ball in the air on the analytic backend (``AnalyticConfig.flight``): it leaves a skin that drops faster
than it can follow, falls freely and lands rolling, against the closed form (dissipation and lag off).

Free fall: dropped at rest from a flat skin at height H, the centre is H - g t^2 / 2 above the flat skin's
zero t after the drop (both backends; their semi-implicit Euler falls g dt t / 2 further). Landing on a plane
of angle theta: the impact at the contact keeps the angular momentum about it, so a ball falling at w rolls on
at (3/5) w sin(theta) along the plane, and then speeds up at (3/5) g sin(theta): t after the drop its horizontal
velocity is (3/5) g sin(theta) cos(theta) t whatever the height it fell.
"""

import math

import numpy as np
import pytest

from shapeball_env import units
from shapeball_env.analytic import AnalyticBatch, AnalyticDisplay
from shapeball_env.config import NO_DISSIPATION, display_config
from shapeball_env.display import BallSpec
from shapeball_env.sim.sim_display import SimDisplay

G = units.G_M_S2
CX = np.arange(10) + 0.5  # actuator centres, pixel


def dropped(cls, below: np.ndarray, steps: int, **analytic):
    """A ball at rest at (5, 5) on a flat skin 20 mm high, the skin dropped at once to ``below`` (mm):
    (the display, the state ``steps`` control periods after the drop)."""
    cfg = display_config("default", dissipation=NO_DISSIPATION, actuator_tau_s=0.0)
    d = cls(cfg, [BallSpec()], **({"analytic": analytic} if analytic else {}))
    d.reset(np.array([[5.0, 5.0]]), seed=0)
    d.set_actual_heights_mm(np.full((10, 10), 20.0))
    d.advance()
    d.command(below)
    for _ in range(steps):
        s = d.advance()
    return d, s


@pytest.mark.parametrize("cls", [SimDisplay, AnalyticDisplay], ids=["pybullet", "analytic"])
def test_a_ball_falls_freely_where_the_skin_drops_faster_than_it_can_follow(cls):
    """20 mm down at once: one control period later the ball is still 12.7 mm up, in the air."""
    d, s = dropped(cls, np.zeros((10, 10)), 1)
    t = d.config.control_period_s
    dt = 1.0 / (d.config.physics_hz if cls is SimDisplay else d.batch.analytic.physics_hz)
    fall_mm = units.m_to_mm(0.5 * G * t * t)
    assert d.ball_heights_mm()[0] == pytest.approx(20.0 - fall_mm, abs=units.m_to_mm(0.5 * G * dt * t) + 0.05)
    np.testing.assert_allclose(s.positions[0], [5.0, 5.0], atol=1e-6)
    d.close()


def test_without_flight_the_ball_rides_the_dropping_skin_down():
    d, _ = dropped(AnalyticDisplay, np.zeros((10, 10)), 1, flight=False)
    assert d.ball_heights_mm()[0] == pytest.approx(0.0, abs=1e-9)


@pytest.mark.parametrize("backend", ["numpy", "numba"])
def test_a_ball_dropped_onto_a_plane_lands_rolling_as_the_closed_form(backend):
    """Dropped 9.9 mm onto a 5-degree plane: it lands after 45 ms and 3 control periods (115 ms) after the drop
    rolls at (3/5) g sin(theta) cos(theta) t = 0.98 pixel/s down the plane."""
    if backend == "numba":
        pytest.importorskip("numba")
    deg = 5.0
    plane = np.repeat((10.0 + math.tan(math.radians(deg)) * (CX - 5.0) * 60.0)[:, None], 10, axis=1)
    d, s = dropped(AnalyticDisplay, plane, 3, backend=backend)
    t = 3 * d.config.control_period_s
    rolling = 0.6 * G * math.sin(math.radians(deg)) * math.cos(math.radians(deg)) * t / units.mm_to_m(60.0)
    np.testing.assert_allclose(s.velocities[0], [-rolling, 0.0], atol=0.03)


def test_flight_agrees_on_numpy_and_numba():
    """Random commands every step drop the skin under the balls again and again."""
    pytest.importorskip("numba")
    cfg = display_config("default")
    paths, airborne = [], []
    for backend in ("numpy", "numba"):
        b = AnalyticBatch(3, cfg, [BallSpec(), BallSpec("blue")], analytic={"backend": backend, "fused": False})
        b.reset(np.arange(3), np.array([[3.0, 3.0], [6.0, 6.5]])[None] + 0.2 * np.arange(3)[:, None, None])
        rng = np.random.default_rng(5)
        steps, up = [], 0
        for _ in range(30):
            steps.append(b.step(rng.uniform(0, 30, (3, 10, 10))).positions)
            up += int((b._ball_state[2] > 0).sum())
        paths.append(np.array(steps))
        airborne.append(up)
    np.testing.assert_allclose(paths[0], paths[1], rtol=0, atol=1e-9)
    assert airborne[0] > 0  # some balls flew
