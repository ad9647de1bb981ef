"""Physics truth of the simulated display against closed-form answers."""

import math

import numpy as np
import pytest

from shapeball_env import units
from shapeball_env.config import NO_DISSIPATION, Dissipation, display_config
from shapeball_env.display import BallSpec
from shapeball_env.sim.sim_display import SimDisplay

G = units.G_M_S2


def slope_heights(deg: float, rows: int = 10, cols: int = 10, pitch_mm: float = 60.0) -> np.ndarray:
    """Actuator heights (mm) of a plane rising along x at ``deg`` degrees, 0 mm at the first column."""
    rise = np.tan(np.radians(deg)) * np.arange(rows) * pitch_mm
    return np.repeat(rise[:, None], cols, axis=1)


def _roll(display, steps):
    ts, xy = [], []
    for _ in range(steps):
        s = display.advance()
        ts.append(s.timestamp)
        xy.append(s.positions[0].copy())
    return np.array(ts), np.array(xy)


def _fit_acceleration_m_s2(ts, x_px, pitch_mm=60.0):
    a = np.stack([np.ones_like(ts), ts, 0.5 * ts**2], axis=1)
    return np.linalg.lstsq(a, units.px_to_m(x_px, pitch_mm), rcond=None)[0][2]


@pytest.mark.parametrize("deg,x0", [(1.0, 7.5), (1.0, 6.9), (0.5, 7.2)])
def test_ball_on_a_constant_slope_accelerates_at_three_fifths_g_sin_theta(frictionless_display, deg, x0):
    d = frictionless_display
    d.reset(np.array([[x0, 5.0]]), seed=0)
    d.set_actual_heights_mm(slope_heights(deg))
    ts, xy = _roll(d, 45)
    assert xy[:, 0].min() > 2.0, "the fit window must stay where the interpolated slope is exact"
    a = _fit_acceleration_m_s2(ts[5:], xy[5:, 0])
    expected = -(3 / 5) * G * math.sin(math.radians(deg))
    assert a / expected == pytest.approx(1.0, abs=0.02)
    assert abs(xy[-1, 1] - 5.0) < 0.05, "a slope along x must not push the ball along y"


def test_lift_and_roll_speed_matches_the_energy_balance(frictionless_display):
    d = frictionless_display
    d.reset(np.array([[3.4, 5.0]]), seed=0)
    cx = np.arange(10) + 0.5
    bump = 8.0 * np.exp(-((cx[:, None] - 2.5) ** 2 + (cx[None, :] - 5.0) ** 2) / (2 * 0.5625))
    d.command(bump)
    s1 = d.advance()  # the bump rises under the ball: it is lifted, then rolls down
    z1 = units.mm_to_m(d.ball_heights_mm()[0])
    v1 = units.px_to_m(np.linalg.norm(s1.velocities[0]), 60.0)
    assert z1 > units.mm_to_m(1.0), "the ball must have been lifted by the bump"
    for _ in range(40):
        s = d.advance()
        if s.positions[0, 0] > 6.0:
            break
    z_end = units.mm_to_m(d.ball_heights_mm()[0])
    v_end = units.px_to_m(np.linalg.norm(s.velocities[0]), 60.0)
    predicted = math.sqrt(v1**2 + 2 * G * (z1 - z_end) / (5 / 3))  # (1/2)(M + I/r^2) v^2 = M g dz
    assert v_end / predicted == pytest.approx(1.0, abs=0.03)
    assert s.positions[0, 0] > 6.0, "the ball must have rolled off the bump"


def test_ball_at_rest_on_a_flat_skin_stays_at_rest(frictionless_display):
    d = frictionless_display
    d.reset(np.array([[4.37, 6.21]]), seed=0)
    _, xy = _roll(d, 52)
    assert np.max(np.abs(xy - [4.37, 6.21])) < 1e-3


def test_rolling_resistance_decelerates_a_rolling_ball_at_three_fifths_g_b_over_r():
    b_mm = 0.2
    cfg = display_config(
        "default", dissipation=Dissipation(rolling_resistance_mm=b_mm, damping_per_s=0.0), actuator_tau_s=0.0
    )
    d = SimDisplay(cfg, [BallSpec()])
    d.reset(np.array([[1.5, 5.0]]), seed=0)
    cx = np.arange(10) + 0.5
    d.command(6.0 * np.exp(-((cx[:, None] - 0.5) ** 2) / (2 * 0.5625)) * np.ones((1, 10)))
    for _ in range(15):  # launch it along +x off a ridge, then flatten
        s = d.advance()
    d.flatten()
    speeds, ts = [], []
    for _ in range(20):
        s = d.advance()
        speeds.append(s.velocities[0, 0])
        ts.append(s.timestamp)
    d.close()
    decel = -np.polyfit(np.array(ts[3:]), units.px_to_m(np.array(speeds[3:]), 60.0), 1)[0]
    assert min(speeds) > 0.2, "ball must still be rolling during the fit"
    assert decel == pytest.approx((3 / 5) * G * units.mm_to_m(b_mm) / 0.02, rel=0.05)


def test_actuators_follow_the_command_with_a_first_order_lag():
    tau = 0.03
    d = SimDisplay(display_config("default", actuator_tau_s=tau), [BallSpec()])
    d.reset(np.array([[5.0, 5.0]]), seed=0)
    d.command(np.full((10, 10), 10.0))
    d.advance()
    expected = 10.0 * (1 - math.exp(-(1 / 26) / tau))
    np.testing.assert_allclose(d.heights_mm(), expected, rtol=1e-9)
    d.close()


def test_commands_beyond_the_range_are_clipped_by_the_actuators():
    d = SimDisplay(display_config("default", actuator_tau_s=0.0), [BallSpec()])
    d.reset(np.array([[5.0, 5.0]]), seed=0)
    cmd = np.full((10, 10), 500.0)
    cmd[0, 0] = -3.0
    d.command(cmd)
    d.advance()
    assert d.heights_mm().max() == d.config.max_height_mm and d.heights_mm().min() == 0.0
    d.close()


def test_gain_spread_is_drawn_from_the_seed():
    d = SimDisplay(display_config("default", actuator_tau_s=0.0, gain_spread=0.1), [BallSpec()])
    out = []
    for seed in (1, 1, 2):
        d.reset(np.array([[5.0, 5.0]]), seed=seed)
        d.command(np.full((10, 10), 5.0))
        d.advance()
        out.append(d.heights_mm())
    d.close()
    np.testing.assert_array_equal(out[0], out[1])
    assert not np.array_equal(out[0], out[2])
    assert 0.02 < np.std(out[0] / 5.0) < 0.2


def test_a_rim_keeps_the_ball_on_the_surface():
    cfg = display_config("default", rim=True, actuator_tau_s=0.0, dissipation=NO_DISSIPATION)
    d = SimDisplay(cfg, [BallSpec()])
    d.reset(np.array([[2.0, 5.0]]), seed=0)
    d.set_actual_heights_mm(slope_heights(1.5))
    for _ in range(80):
        s = d.advance()
    d.close()
    assert 0.0 < s.positions[0, 0] < 1.0, "ball rolled to the low edge and was stopped by the rim"


def test_displays_with_different_contact_thresholds_do_not_affect_each_other():
    """contactBreakingThreshold is process-global in PyBullet; each display re-applies its own."""

    def make(cbt):
        cfg = display_config(
            "default", contact_breaking_threshold_m=cbt, actuator_tau_s=0.0, dissipation=NO_DISSIPATION
        )
        d = SimDisplay(cfg, [BallSpec()])
        d.reset(np.array([[7.3, 5.3]]), seed=0)
        d.set_actual_heights_mm(slope_heights(1.0))
        return d

    alone = {}
    for cbt in (0.002, 0.02):
        d = make(cbt)
        alone[cbt] = _roll(d, 30)[1]
        d.close()
    a, b = make(0.002), make(0.02)
    mixed = {0.002: [], 0.02: []}
    for _ in range(30):
        mixed[0.002].append(a.advance().positions[0].copy())
        mixed[0.02].append(b.advance().positions[0].copy())
    a.close(), b.close()
    for cbt in alone:
        np.testing.assert_array_equal(np.array(mixed[cbt]), alone[cbt])
    assert not np.array_equal(alone[0.002], alone[0.02])


def test_a_display_dropped_without_close_frees_its_pybullet_client():
    import gc

    import gymnasium as gym
    import pybullet as p

    envs = [gym.make("ShapeBall-v2", config={"preset": "fast"}) for _ in range(5)]
    clients = [e.unwrapped.display.client_id for e in envs]
    assert all(p.isConnected(physicsClientId=c) for c in clients)
    del envs
    gc.collect()
    assert not any(p.isConnected(physicsClientId=c) for c in clients), (
        "an env that was never closed still holds PyBullet"
    )
