"""Physics truth while the skin moves under the ball, at every fidelity preset.

A static slope says nothing about a skin that the controller moves every control step: these checks
raise, lower and tilt the skin under a rolling ball and pass a bump under a resting one, and compare
with closed-form answers (dissipation and actuator lag off).
"""

import math

import numpy as np
import pytest

from shapeball_env import units
from shapeball_env.config import NO_DISSIPATION, PRESETS, display_config
from shapeball_env.display import BallSpec
from shapeball_env.sim.sim_display import SimDisplay

G = units.G_M_S2
PITCH_MM = 60.0
CX = np.arange(10) + 0.5  # actuator centres, pixel


def plane_mm(deg: float, offset_mm: float, pivot_px: float = 0.5) -> np.ndarray:
    """Actuator heights (mm) of a plane rising along x at ``deg``, ``offset_mm`` high at x = pivot_px."""
    rise = offset_mm + np.tan(np.radians(deg)) * (CX - pivot_px) * PITCH_MM
    return np.repeat(rise[:, None], 10, axis=1)


@pytest.fixture(params=sorted(PRESETS))
def display(request):
    d = SimDisplay(display_config(request.param, dissipation=NO_DISSIPATION, actuator_tau_s=0.0), [BallSpec()])
    yield d
    d.close()


def _roll_on(d: SimDisplay, surfaces: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """Command one surface per control step; (timestamps s, ball velocities along x m/s)."""
    ts, vs = [], []
    for h in surfaces:
        d.command(h)
        s = d.advance()
        ts.append(s.timestamp)
        vs.append(units.px_to_m(s.velocities[0, 0], PITCH_MM))
        assert 1.5 < s.positions[0, 0] < 8.5, "the ball must stay where the interpolated plane is exact"
    return np.array(ts), np.array(vs)


@pytest.mark.parametrize(
    "deg,mm_per_step",
    [(1.0, 0.05), (1.0, -0.05), (1.0, 0.1), (1.0, -0.1), (1.0, 0.25), (1.0, -0.25), (0.5, 0.4), (0.5, -0.4)],
)
def test_a_slope_raised_or_lowered_every_step_still_accelerates_at_three_fifths_g_sin_theta(display, deg, mm_per_step):
    d, steps = display, 36
    start = 0.5 if mm_per_step > 0 else 0.5 - mm_per_step * steps
    d.reset(np.array([[7.5, 5.0]]), seed=0)
    d.set_actual_heights_mm(plane_mm(deg, start))
    ts, vs = _roll_on(d, [plane_mm(deg, start + mm_per_step * (k + 1)) for k in range(steps)])
    assert d.heights_mm().max() < d.config.max_height_mm, "the test surface must not clip"
    a = np.polyfit(ts[4:], vs[4:], 1)[0]
    assert a / (-(3 / 5) * G * math.sin(math.radians(deg))) == pytest.approx(1.0, abs=0.03)


def test_a_slope_tilting_over_time_accelerates_the_ball_at_each_instant_s_slope(display):
    d, steps = display, 40
    degs = np.linspace(0.5, 1.5, steps)  # tilted about x = 5 pixel, 10 mm high there
    d.reset(np.array([[7.5, 5.0]]), seed=0)
    d.set_actual_heights_mm(plane_mm(0.5, 10.0, pivot_px=5.0))
    ts, vs = _roll_on(d, [plane_mm(deg, 10.0, pivot_px=5.0) for deg in degs])
    dv = np.cumsum(-(3 / 5) * G * np.sin(np.radians(degs)) / 26.0)  # each step rolls on that step's slope
    gained, predicted = vs[4:] - vs[4], dv[4:] - dv[4]
    assert gained[-1] / predicted[-1] == pytest.approx(1.0, abs=0.03)
    assert np.max(np.abs(gained - predicted)) < 0.03 * abs(predicted[-1])


@pytest.mark.parametrize("height_mm,speed_px_s", [(3.0, 4.0), (5.0, 6.0)])
def test_a_bump_passing_under_a_resting_ball_gives_it_only_the_work_the_skin_does(display, height_mm, speed_px_s):
    """Ball energy (translation + rotation + potential) against the skin's work on it.

    The skin does work M g dh each time it moves by dh under the ball (the ball rides the skin, its
    velocity unchanged); between skin updates the surface is still and energy is conserved. A contact
    left on the previous surface adds energy that no skin motion paid for (the ball rolled on with
    ~76 uJ after a 3 mm bump where the bookkeeping allows ~0)."""
    d = display
    mass_kg = d.config.ball_mass_g * 1e-3
    d.reset(np.array([[5.0, 5.0]]), seed=0)
    e0 = d.ball_energies_j()[0]
    work, prev, rows = 0.0, d.heights_mm(), []
    for k in range(1, 200):
        centre = 1.5 + speed_px_s * k / 26.0
        if centre > 9.0:
            break
        ridge = np.repeat((height_mm * np.exp(-((CX - centre) ** 2) / (2 * 0.75**2)))[:, None], 10, axis=1)
        x, y = d.state().positions[0]
        work += mass_kg * G * units.mm_to_m(d.skin.height_at_mm(ridge, x, y) - d.skin.height_at_mm(prev, x, y))
        prev = ridge
        d.command(ridge)
        d.advance()
        rows.append((d.ball_energies_j()[0] - e0, work))
    gained, work_done = np.array(rows).T
    assert np.max(np.abs(work_done)) > 50e-6, "the bump must lift the ball"
    assert np.max(np.abs(gained - work_done)) < 0.03 * np.max(np.abs(work_done))


def test_the_first_skin_update_after_a_reset_carries_the_ball_up_without_a_sideways_push(display):
    """A 5-degree slope rises 10 mm under a ball at rest at the first control step after the reset: the ball
    rides it up and rolls (1/2) (3/5) g sin(theta) cos(theta) T^2 = 0.0063 pixel down it in that step. Were the
    skin to rise through it (no contact found yet), the solver would push it out sideways, 0.019 pixel."""
    deg, t = 5.0, display.config.control_period_s
    display.reset(np.array([[5.0, 5.0]]), seed=0)
    display.command(plane_mm(deg, 10.0, pivot_px=5.0))
    moved = display.advance().positions[0] - 5.0
    rolled = 0.5 * 0.6 * G * math.sin(math.radians(deg)) * math.cos(math.radians(deg)) * t**2 / units.mm_to_m(PITCH_MM)
    np.testing.assert_allclose(moved, [-rolled, 0.0], atol=5e-4)
    assert display.ball_heights_mm()[0] == pytest.approx(10.0 + 20.0 * (1 / math.cos(math.radians(deg)) - 1), abs=0.1)
