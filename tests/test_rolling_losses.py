"""The rolling losses applied by the simulators: a coasting ball loses what the model says, on every backend;
the v0 ids keep the earlier PyBullet handling."""

import gymnasium as gym
import numpy as np
import pytest

import shapeball_env  # noqa: F401  (registers the ids)
from shapeball_env.config import Dissipation
from shapeball_env.evaluation.coasting import loss_ratio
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
    """The v0 loss model (PyBullet's rolling friction and damping) overshoots at the fast preset's step."""
    native = loss_ratio("pybullet", "fast", Dissipation(model="pybullet"), 1.0, speed_px_s=-3.0, duration_s=1.0)
    applied = loss_ratio("pybullet", "fast", Dissipation(model="applied"), 1.0, speed_px_s=-3.0, duration_s=1.0)
    assert native > 1.05 and abs(applied - 1.0) < 0.02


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
    v1 = gym.make("ShapeBall-v1")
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
