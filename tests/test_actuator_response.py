"""The actuators' second-order response and dead band (``config.ActuatorResponse``) against closed forms,
on both backends (one actuator model)."""

import math

import numpy as np
import pytest

from shapeball_env.config import ActuatorResponse, display_config
from shapeball_env.models.actuators import Actuators, second_order_step

T = 1.0 / 26.0


def step_heights(periods: int = 40, target_mm: float = 10.0, **config) -> np.ndarray:
    """Height of actuator (0, 0) at the end of each control period after a step command at t = 0."""
    a = Actuators(1, display_config(**config))
    a.reset([0], [np.random.default_rng(0)])
    a.command[:] = target_mm
    out = []
    for _ in range(periods):
        a.begin_period()
        for _ in range(a.config.skin_updates_per_step):
            a.update()
        out.append(a.actual[0, 0, 0])
    return np.array(out)


@pytest.mark.parametrize("zeta", [0.3, 1.0, 1.5])
def test_second_order_step_response_is_the_closed_form_at_every_update(zeta):
    f_n = 3.0
    h = step_heights(actuator_tau_s=0.0, actuator_response={"natural_frequency_hz": f_n, "damping_ratio": zeta})
    w, t = 2 * math.pi * f_n, np.arange(1, 41) * T
    if zeta < 1:
        wd = w * math.sqrt(1 - zeta * zeta)
        ref = 1 - np.exp(-zeta * w * t) * (np.cos(wd * t) + zeta / math.sqrt(1 - zeta * zeta) * np.sin(wd * t))
    elif zeta == 1:
        ref = 1 - np.exp(-w * t) * (1 + w * t)
    else:
        q = math.sqrt(zeta * zeta - 1)
        s1, s2 = -w * (zeta - q), -w * (zeta + q)
        ref = 1 + (s2 * np.exp(s1 * t) - s1 * np.exp(s2 * t)) / (s1 - s2)
    np.testing.assert_allclose(h, 10.0 * ref, rtol=0, atol=1e-9)
    if zeta < 1:  # it overshoots, and no more than the continuous peak exp(-pi zeta / sqrt(1 - zeta^2))
        assert 10.0 < h.max() <= 10.0 * (1 + math.exp(-math.pi * zeta / math.sqrt(1 - zeta * zeta))) + 1e-9


def test_second_order_follows_the_lag_and_the_top_speed_clips_it():
    lagged = step_heights(actuator_tau_s=0.05, actuator_response={"natural_frequency_hz": 8.0, "damping_ratio": 0.5})
    direct = step_heights(actuator_tau_s=0.0, actuator_response={"natural_frequency_hz": 8.0, "damping_ratio": 0.5})
    assert lagged[0] < direct[0] and abs(lagged[-1] - 10.0) < 1e-3
    clipped = step_heights(
        actuator_tau_s=0.0,
        actuator_max_rate_mm_s=52.0,
        actuator_response={"natural_frequency_hz": 8.0, "damping_ratio": 0.5},
    )
    assert np.abs(np.diff(np.concatenate([[0.0], clipped]))).max() <= 52.0 * T + 1e-12


def test_expm_of_the_undamped_oscillator_is_a_rotation():
    w, dt = 2 * math.pi * 5.0, 0.01
    phi = second_order_step(5.0, 1e-12, dt)
    np.testing.assert_allclose(
        phi, [[math.cos(w * dt), math.sin(w * dt) / w], [-w * math.sin(w * dt), math.cos(w * dt)]], atol=1e-9
    )


def test_dead_band_settles_within_the_band_and_ignores_small_commands():
    tau, band = 0.05, 0.5
    h = step_heights(actuator_tau_s=tau, actuator_response={"dead_band_mm": band})
    lag = 1 - math.exp(-T / tau)
    np.testing.assert_allclose(h, (10.0 - band) * (1 - (1 - lag) ** np.arange(1, 41)), rtol=0, atol=1e-12)
    assert np.all(step_heights(target_mm=0.4, actuator_tau_s=0.0, actuator_response={"dead_band_mm": band}) == 0.0)


def test_dead_band_spread_is_drawn_per_actuator_after_the_gains():
    cfg = display_config(gain_spread=0.1, actuator_response={"dead_band_mm": 0.5, "dead_band_spread": 0.3})
    a, b = Actuators(1, cfg), Actuators(1, display_config(gain_spread=0.1))
    a.reset([0], [np.random.default_rng(3)])
    b.reset([0], [np.random.default_rng(3)])
    np.testing.assert_array_equal(a.gains, b.gains)  # the gains' draws unchanged
    assert a.dead_band.std() > 0.05 and a.dead_band.min() >= 0.0


def test_off_by_default_and_validated():
    a = Actuators(1, display_config())
    assert not (a._second_order or a._banded)
    with pytest.raises(ValueError, match="damping_ratio"):
        ActuatorResponse(natural_frequency_hz=2.0, damping_ratio=0.0)
    with pytest.raises(ValueError, match="unknown ActuatorResponse"):
        display_config(actuator_response={"overshoot": 0.1})


def test_both_backends_move_the_skin_alike():
    from shapeball_env.analytic import AnalyticDisplay
    from shapeball_env.display import BallSpec
    from shapeball_env.sim.sim_display import SimDisplay

    cfg = display_config(actuator_response={"natural_frequency_hz": 4.0, "damping_ratio": 0.4, "dead_band_mm": 0.2})
    heights = []
    for d in (SimDisplay(cfg, [BallSpec()]), AnalyticDisplay(cfg, [BallSpec()])):
        d.reset(np.array([[5.0, 5.0]]), seed=1)
        cmd = np.full((10, 10), 6.0)
        out = []
        for _ in range(13):
            d.command(cmd)
            d.advance()
            out.append(d.heights_mm())
        heights.append(np.array(out))
        d.close()
    np.testing.assert_allclose(heights[0], heights[1], rtol=0, atol=1e-12)
    assert heights[0].max() > 6.0  # it overshoots
