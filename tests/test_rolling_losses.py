"""The rolling losses applied by the simulators: a coasting ball loses what the model says, on every backend;
the v0 ids keep the earlier PyBullet handling."""

import gymnasium as gym
import numpy as np
import pytest

import shapeball_env  # noqa: F401  (registers the ids)
from shapeball_env.config import Dissipation, display_config
from shapeball_env.evaluation.coasting import coast, loss_ratio
from shapeball_env.models import rolling_losses

HEAVY = Dissipation(rolling_resistance_mm=0.3, damping_per_s=0.5)


@pytest.mark.parametrize("preset", ["fast", "default", "precise"])
@pytest.mark.parametrize("slope_deg", [0.0, 1.0])
def test_a_coasting_ball_on_pybullet_loses_the_models_speed_at_every_preset(preset, slope_deg):
    for diss in (Dissipation(), HEAVY):
        ratio = loss_ratio("pybullet", preset, diss, slope_deg, speed_px_s=-3.0, duration_s=1.0)
        assert ratio == pytest.approx(1.0, abs=0.02), f"{diss}: measured / model speed loss {ratio:.3f}"


@pytest.mark.parametrize("backend", ["numpy", "numba"])
def test_a_coasting_ball_on_the_analytic_backend_loses_the_models_speed(backend):
    for slope_deg in (0.0, 1.0):
        ratio = loss_ratio(
            "analytic", "default", HEAVY, slope_deg, speed_px_s=-3.0, duration_s=1.0, analytic={"backend": backend}
        )
        assert ratio == pytest.approx(1.0, abs=0.005)


def test_pybullets_own_losses_grow_with_the_step_and_the_formula_does_not():
    """The v0 loss model (PyBullet's rolling friction and damping) overshoots at the v1 fast preset's step
    (2080 Hz, 3 skin vertices per pixel) and meets the model at 8320 Hz; the applied formula meets it at both."""
    for hz, native_off in ((2080.0, True), (8320.0, False)):
        kw = dict(speed_px_s=-3.0, duration_s=1.0, skin_vertices_per_pixel=3, physics_hz=hz)
        native = loss_ratio("pybullet", "fast", Dissipation(model="pybullet"), 1.0, **kw)
        applied = loss_ratio("pybullet", "fast", Dissipation(model="applied"), 1.0, **kw)
        assert (native > 1.05) == native_off and abs(applied - 1.0) < 0.02, hz


def test_the_scalar_and_array_formulas_agree():
    speed, normal = np.array([0.0, 1e-5, 0.05, 0.3]), np.array([9.81, 9.81, 12.0, 0.0])
    got = rolling_losses.speed_scale_array(speed, normal, 0.009, 1 / 2080)
    want = [rolling_losses.speed_scale(s, n, 0.009, 1 / 2080) for s, n in zip(speed, normal)]
    np.testing.assert_allclose(got[1:], want[1:], rtol=1e-15)
    assert got[1] == 0.0 and want[1] == 0.0, "a ball slower than one substep's loss stops"
    assert want[3] == 1.0, "no normal force (off the skin): no rolling resistance"


def test_the_v0_ids_keep_pybullets_own_losses_and_v1_applies_the_formula():
    with pytest.warns(DeprecationWarning):
        v0 = gym.make("ShapeBall-v0", config={"display": {"dissipation": {"damping_per_s": 0.2}}})
    v1 = gym.make("ShapeBall-v2")
    assert v0.unwrapped.display.config.dissipation == Dissipation(0.05, 0.2, "pybullet")
    assert v1.unwrapped.display.config.dissipation.model == "applied"
    assert v0.unwrapped.display.config.ball_ball_friction == pytest.approx(0.64), "v0: Bullet's 0.8 x 0.8"
    assert v1.unwrapped.display.config.ball_ball_friction == 0.0
    with pytest.warns(DeprecationWarning):
        named = gym.make("ShapeBallMulti-v0", config={"display": {"dissipation": {"model": "applied"}}})
    assert named.unwrapped.display.config.dissipation.model == "applied", "a model the config names is kept"
    for env in (v0, v1, named):
        env.close()


def test_an_unknown_loss_model_is_refused_with_the_choices():
    with pytest.raises(ValueError, match=r"dissipation.model must be one of \('applied', 'pybullet'\)"):
        Dissipation(model="bullet")


# the speed-dependent arm and the breakaway slope (models.rolling_losses), in motion against closed forms
SLOW = Dissipation(rolling_resistance_mm=0.05, damping_per_s=0.0, low_speed_resistance_mm=0.3, low_speed_scale_px_s=1.0)
BACKENDS = [("pybullet", None), ("analytic", {"backend": "numpy"}), ("analytic", {"backend": "numba"})]


def _px_s2(arm_mm: float) -> float:
    """(3/5) g b / r in pixel/s^2 for the default 40 mm ball on the 60 mm grid."""
    return rolling_losses.rolling_factor(arm_mm, 20.0) * 9.81 / 0.06


def _coasting_speed(u0: float, t: np.ndarray, d: Dissipation) -> np.ndarray:
    """Closed form of du/dt = -(A + B exp(-u / u_c)) (A, B the constant and low-speed arms' decelerations):
    with z = exp(u / u_c), z(t) + B / A = (z0 + B / A) exp(-A t / u_c)."""
    a, b, uc = _px_s2(d.rolling_resistance_mm), _px_s2(d.low_speed_resistance_mm), d.low_speed_scale_px_s
    return uc * np.log((np.exp(u0 / uc) + b / a) * np.exp(-a * t / uc) - b / a)


@pytest.mark.parametrize("backend,analytic", BACKENDS)
def test_a_coasting_ball_slows_as_the_speed_dependent_arm_says_at_a_fast_and_a_slow_speed(backend, analytic):
    cfg = display_config("default", actuator_tau_s=0.0, dissipation=SLOW)
    steps = int(round(0.5 / cfg.control_period_s))
    decel = {}
    for u0 in (3.0, 0.8):
        ts, us = coast(backend, cfg, (8.0, 5.0), -u0, 0.0, steps, analytic)
        want = _coasting_speed(u0, ts, SLOW)
        lost, lost_model = u0 - np.abs(us[1:]), u0 - want[1:]
        tolerance = 0.02 if backend == "pybullet" else 0.005
        assert lost @ lost_model / (lost_model @ lost_model) == pytest.approx(1.0, abs=tolerance)
        decel[u0] = lost[-1] / ts[-1]
    # the deceleration is 2.4x larger at 0.8 pixel/s than at 3 (a constant arm: the same at both)
    assert decel[0.8] / decel[3.0] == pytest.approx(
        (_coasting_speed(0.8, np.array([0.0]), SLOW)[0] - _coasting_speed(0.8, np.array([0.5]), SLOW)[0])
        / (3.0 - _coasting_speed(3.0, np.array([0.5]), SLOW)[0]),
        rel=0.03,
    )
    assert decel[0.8] / decel[3.0] > 2.0


@pytest.mark.parametrize("backend,analytic", BACKENDS)
def test_a_ball_at_rest_stays_below_the_breakaway_slope_and_rolls_off_above_it(backend, analytic):
    """theta_b = 2 deg, at rest below 0.2 pixel/s: on 1.6 deg the ball stays; on 2.5 deg it accelerates at
    (3/5) g (sin theta - tan theta_b cos theta) up to 0.2 pixel/s, then at (3/5) g sin theta (no other losses)."""
    d = Dissipation(rolling_resistance_mm=0.0, damping_per_s=0.0, breakaway_slope_deg=2.0, breakaway_speed_px_s=0.2)
    cfg = display_config("default", actuator_tau_s=0.0, dissipation=d)
    steps = int(round(1.0 / cfg.control_period_s))
    _, us = coast(backend, cfg, (5.0, 5.0), 0.0, 1.6, steps, analytic)
    assert np.abs(us).max() < 1e-3, "below the breakaway slope the ball stays put"
    ts, us = coast(backend, cfg, (5.0, 5.0), 0.0, 2.5, steps, analytic)
    th, tb, g_px = np.radians(2.5), np.radians(2.0), 9.81 / 0.06
    a_rest = 0.6 * g_px * (np.sin(th) - np.tan(tb) * np.cos(th))
    a_roll = 0.6 * g_px * np.sin(th)
    t_off = 0.2 / a_rest  # at rest (slower than 0.2 pixel/s) until then
    want = np.cos(th) * np.where(ts < t_off, a_rest * ts, 0.2 + a_roll * (ts - t_off))
    np.testing.assert_allclose(-us[-1], want[-1], rtol=0.02)
    assert -us[-1] < 0.9 * np.cos(th) * a_roll * ts[-1], "slower than without the breakaway"


def test_the_speed_law_is_off_by_default_and_its_fields_are_checked():
    assert rolling_losses.speed_law(Dissipation(), 20.0, 60.0) == (0.0, 1.0 / 0.06, 0.0, 0.0)
    assert not rolling_losses.has_losses(0.0, rolling_losses.speed_law(Dissipation(), 20.0, 60.0))
    with pytest.raises(ValueError, match=r"breakaway_slope_deg must be in \[0, 45\) \(0 = off"):
        Dissipation(breakaway_slope_deg=50.0)
    with pytest.raises(ValueError, match="low_speed_scale_px_s must be > 0"):
        Dissipation(low_speed_scale_px_s=0.0)
    with pytest.raises(ValueError, match="low_speed_resistance_mm must be >= 0"):
        Dissipation(low_speed_resistance_mm=-0.1)
    with pytest.raises(ValueError, match="breakaway_speed_px_s must be > 0"):
        Dissipation(breakaway_speed_px_s=0.0)
    with pytest.raises(ValueError, match="need model='applied'"):
        Dissipation(breakaway_slope_deg=1.0, model="pybullet")


def test_the_scalar_and_array_formulas_agree_with_the_speed_law():
    law = rolling_losses.SpeedLaw(k_slow=0.02, inv_u_slow=1 / 0.06, k_rest=0.03, u_rest=0.012)
    speed, normal = np.array([3e-4, 0.011, 0.05, 0.3]), np.full(4, 9.81)
    got = rolling_losses.speed_scale_array(speed, normal, 0.009, 1 / 520, law)
    want = [rolling_losses.speed_scale(s, n, 0.009, 1 / 520, *law) for s, n in zip(speed, normal)]
    np.testing.assert_allclose(got, want, rtol=1e-14)
    assert got[0] == 0.0, "at rest below the breakaway: stopped"
    loss = (1.0 - got[3]) * speed[3] / (9.81 / 520)
    assert loss == pytest.approx(0.009 + 0.02 * np.exp(-0.3 / 0.06), rel=1e-12), "k(u) = k_roll + k_slow exp(-u / u_c)"


def test_the_compiled_and_numpy_speed_laws_agree_to_rounding():
    d = Dissipation(
        rolling_resistance_mm=0.02, damping_per_s=0.1, low_speed_resistance_mm=0.3, breakaway_slope_deg=2.0,
        breakaway_speed_px_s=0.2,
    )  # fmt: skip
    cfg = display_config("default", actuator_tau_s=0.0, dissipation=d)
    for slope_deg, u0 in ((2.5, 0.0), (1.0, -0.5), (0.0, -2.0)):
        runs = [coast("analytic", cfg, (5.0, 5.0), u0, slope_deg, 40, {"backend": b}) for b in ("numpy", "numba")]
        np.testing.assert_allclose(runs[1][1], runs[0][1], rtol=0, atol=1e-9)
        assert np.abs(runs[0][1]).max() > 0.05, "the ball moved"
