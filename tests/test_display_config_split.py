"""DisplayConfig holds what every backend shares; SimConfig adds what only a simulator has."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest

from baselines.apf.controller import Geometry
from shapeball_env.analytic import AnalyticBatch, AnalyticDisplay
from shapeball_env.config import (
    SIMULATOR_FIELDS,
    DisplayConfig,
    Randomization,
    SensingConfig,
    SimConfig,
    display_config,
)
from shapeball_env.display import BallSpec
from shapeball_env.hardware.hardware_config import ConfigError, HardwareConfig, load_hardware_config
from shapeball_env.models.actuators import Actuators
from shapeball_env.sim.sim_display import SimDisplay

SHARED = {
    "rows",
    "cols",
    "pitch_mm",
    "max_height_mm",
    "control_period_s",
    "ball_diameter_mm",
    "skin_interpolation",
    "skin_transition_px",
    "skin_dome_fraction",
    "skin_membrane_length_px",
}


def test_a_plain_display_config_has_only_the_shared_fields():
    d = DisplayConfig()
    assert {f.name for f in dataclasses.fields(d)} == SHARED
    for name in ("physics_hz", "substeps", "actuator_tau_s", "dissipation", "skin_vertices_per_pixel"):
        assert not hasattr(d, name)
    assert (d.control_hz, d.shape, d.ball_radius_px) == (26.0, (10, 10), pytest.approx(1 / 3))


def test_a_sim_config_is_a_display_config_with_every_simulator_field():
    s = display_config("precise")
    assert isinstance(s, SimConfig) and isinstance(s, DisplayConfig)
    assert {f.name for f in dataclasses.fields(s)} == SHARED | SIMULATOR_FIELDS
    assert (s.physics_hz, s.substeps, s.skin_updates_per_step, s.skin_vertices_per_pixel) == (4160.0, 160, 1, 16)
    assert s.actuator_delay_steps == 0
    assert Geometry.of(DisplayConfig(rows=12, pitch_mm=50.0)) == Geometry(12, 10, 50.0, 20.0)


def test_randomisation_keeps_a_sim_config():
    s = display_config(randomization={"damping_per_s": [0.0, 1.0]})
    out, _ = Randomization.apply(s, SensingConfig(), s.randomization.sample(3))
    assert type(out) is SimConfig and not out.randomization


@pytest.mark.parametrize(
    "make,error,match",
    [
        (lambda: DisplayConfig(pitch_mm=-1), ValueError, r"display.pitch_mm must be in \(0, inf\]"),
        (lambda: DisplayConfig(rows="10"), TypeError, "display.rows must be an integer"),
        (lambda: DisplayConfig(skin_interpolation="cubic"), ValueError, "display.skin_interpolation must be one of"),
        (lambda: DisplayConfig(skin_transition_px=2.0), ValueError, "display.skin_transition_px"),
        (lambda: DisplayConfig(control_period_s=math.inf), ValueError, "display.control_period_s must be a finite"),
        (lambda: SimConfig(pitch_mm=0), ValueError, "display.pitch_mm"),
        (lambda: SimConfig(physics_hz=1000), ValueError, "display.physics_hz \\* control_period_s must be a whole"),
        (lambda: SimConfig(actuator_tau_s=math.nan), ValueError, "display.actuator_tau_s"),
        (lambda: SimConfig(rim="no"), TypeError, "display.rim must be true or false"),
        (lambda: SimConfig(dissipation={"damping_per_s": -1}), ValueError, "display.dissipation.damping_per_s"),
        (lambda: display_config(no_such_field=1), ValueError, "unknown SimConfig field"),
    ],
)
def test_validation_messages_name_the_display_field(make, error, match):
    with pytest.raises(error, match=match):
        make()


def test_a_hardware_config_gives_a_plain_display_config_with_the_files_values(tmp_path):
    path = tmp_path / "hw.json"
    display = {"rows": 12, "cols": 8, "pitch_mm": 50.0, "control_period_s": 1 / 30, "skin_interpolation": "square"}
    path.write_text(json.dumps({"display": display}))
    d = load_hardware_config(path).display_config()
    assert type(d) is DisplayConfig and not hasattr(d, "physics_hz")
    assert {k: getattr(d, k) for k in display} == display
    assert d.max_height_mm == DisplayConfig().max_height_mm


@pytest.mark.parametrize("key,value", [("physics_hz", 2080.0), ("dissipation", "none"), ("actuator_tau_s", 0.03)])
def test_a_simulator_setting_in_a_hardware_display_section_is_refused_by_name(tmp_path, key, value):
    path = tmp_path / "hw.json"
    path.write_text(json.dumps({"display": {"rows": 10, key: value}}))
    with pytest.raises(ConfigError, match=rf"hw.json: display.{key} is a simulator setting \(SimConfig\)"):
        load_hardware_config(path)
    with pytest.raises(ValueError, match=rf"display.{key} is a simulator setting"):
        HardwareConfig(display={key: value})


def test_several_simulator_settings_are_all_named():
    with pytest.raises(ConfigError, match="display.gain_spread, display.rim are simulator settings"):
        load_hardware_config({"display": {"rim": True, "gain_spread": 0.1}})


@pytest.mark.parametrize(
    "make,who",
    [
        (lambda c: SimDisplay(c, [BallSpec()]), "SimDisplay"),
        (lambda c: AnalyticBatch(1, c, [BallSpec()]), "AnalyticBatch"),
        (lambda c: AnalyticDisplay(c, [BallSpec()]), "AnalyticDisplay"),
        (lambda c: Actuators(1, c), "Actuators"),
    ],
)
def test_simulators_refuse_a_plain_display_config(make, who):
    plain = load_hardware_config({}).display_config()
    with pytest.raises(TypeError, match=rf"{who} simulates a display and needs a SimConfig .*display_config\(preset"):
        make(plain)


def test_simulators_still_run_on_a_sim_config():
    a = AnalyticBatch(2, display_config(), [BallSpec()])
    s = a.step(np.zeros((2, 10, 10)))
    assert s.positions.shape == (2, 1, 2)


def test_a_rate_that_does_not_fit_the_period_names_one_that_does():
    import gymnasium as gym

    import shapeball_env  # noqa: F401

    with pytest.raises(ValueError, match=r"at 0.03333 s use e.g. 4050 Hz"):
        gym.make("ShapeBall-v2", config={"display": {"control_period_s": 1 / 30}})
    with pytest.raises(ValueError, match=r"use e.g. 540 Hz"):
        gym.make(
            "ShapeBall-v2", config={"display": {"control_period_s": 1 / 30, "physics_hz": 2160}, "backend": "analytic"}
        )
    env = gym.make(
        "ShapeBall-v2",
        config={
            "display": {"control_period_s": 1 / 30, "physics_hz": 2160},
            "analytic": {"physics_hz": 540},
            "backend": "analytic",
        },
    )
    assert env.unwrapped.metadata["render_fps"] == pytest.approx(30.0)
