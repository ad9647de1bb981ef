"""The sim-to-real loop's pieces that need no display: the randomisation around a fit, the training
config, the budgets and the command's refusals (the loop itself: tests/hardware/test_sim2real_loop.py)."""

import argparse
import json
import math

import numpy as np
import pytest

from agents.sim2real import (
    ENV_ID,
    RECORD_DESIGN,
    LoopConfig,
    fit_noise,
    host_sensing,
    on_pybullet,
    randomization_ranges,
    record_options,
    train_config,
)
from agents.sim2real_cli import add_parser
from shapeball_env.config import RANDOMIZABLE
from shapeball_env.envs.env_config import env_config

FIT = {
    "values": {"actuator_tau_s": 0.03, "latency_s": 0.0, "damping_per_s": 0.4, "gain_spread": 0.1},
    "sigma": {"actuator_tau_s": 0.002, "latency_s": 0.019, "damping_per_s": 0.1},  # no sigma for the spread
}


def test_the_randomisation_is_centred_on_the_fit_as_wide_as_k_sigma_and_within_the_allowed_ranges():
    r = randomization_ranges(FIT["values"], FIT["sigma"], 2.0)
    assert r["actuator_tau_s"] == pytest.approx([0.026, 0.034])
    assert r["damping_per_s"] == pytest.approx([0.2, 0.6])
    assert r["latency_s"] == pytest.approx([0.0, 0.038])  # clipped at the allowed 0
    assert "gain_spread" not in r  # no uncertainty reported: kept at the fit
    assert randomization_ranges(FIT["values"], {**FIT["sigma"], "damping_per_s": math.inf}, 2.0).keys() == {
        "actuator_tau_s",
        "latency_s",
    }
    assert randomization_ranges(FIT["values"], FIT["sigma"], 0.0) == {}
    wide = randomization_ranges({"damping_per_s": 1.0}, {"damping_per_s": 100.0}, 1.0)
    assert wide["damping_per_s"] == [0.0, RANDOMIZABLE["damping_per_s"][1]]


def test_the_training_config_is_a_valid_env_config_of_the_fit_the_hosts_sensing_and_the_ranges():
    fitted = {"display": {"actuator_tau_s": 0.03, "gain_spread": 0.1}, "sensing": {"latency_s": 0.077}}
    ranges = randomization_ranges(FIT["values"], FIT["sigma"], 2.0)
    cfg = env_config(train_config(fitted, host_sensing({"camera": {"fps": 52.0}}), ranges))
    display = cfg.display_config()
    assert display.actuator_tau_s == 0.03 and display.gain_spread == 0.1
    assert display.randomization.as_dict() == ranges
    assert cfg.sensing_config().latency_s == 0.077 and cfg.sensing_config().velocity_filter
    assert cfg.sensing_config().camera_hz == 52.0
    assert train_config(None, {}) == {"display": {}, "sensing": {}}


def test_the_recordings_are_sysids_design_each_along_a_diagonal_of_the_surface():
    eps = record_options(2)
    assert [(e["speed"], policy) for e, (_, policy) in zip(eps, [d for d in RECORD_DESIGN for _ in range(2)])] == [
        (5.0, "apf"),
        (5.0, "apf"),
        (2.0, "apf-coast"),
        (2.0, "apf-coast"),
        (8.0, "apf-coast"),
        (8.0, "apf-coast"),
    ]
    for e in eps:
        (s,) = e["start"]
        assert all(v in (1.5, 8.5) for v in s)
        end = np.add(s, 7.0 * math.sqrt(2) * np.array([math.cos(e["angle"]), math.sin(e["angle"])]))
        assert np.allclose(end, np.subtract(10.0, s))  # the field runs to the opposite corner
    assert eps[0]["start"] != eps[1]["start"]


@pytest.mark.parametrize(
    "field, value", [("record_episodes", 0), ("train_timesteps", 1.5), ("eval_s", math.inf), ("sigmas", -1.0)]
)
def test_a_bad_budget_names_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        LoopConfig(**{field: value})


def _run(argv):
    parser = argparse.ArgumentParser()
    add_parser(parser.add_subparsers())
    args = parser.parse_args(["sim2real", *argv])
    return args.func(args)


def test_the_command_refuses_a_used_folder_a_missing_model_and_a_missing_config(tmp_path, capsys):
    hw = tmp_path / "hw.json"
    hw.write_text(json.dumps({"serial": {"port": "/dev/null"}}))
    used = tmp_path / "run"
    used.mkdir()
    (used / "x").write_text("")
    assert _run(["--hardware", str(hw), "--out", str(used)]) == 2
    assert "holds files; pass --resume" in capsys.readouterr().err
    assert _run(["--hardware", str(hw), "--out", str(tmp_path / "new"), "--init", "no.zip"]) == 2
    assert "--init no.zip: no such file" in capsys.readouterr().err
    assert _run(["--hardware", str(tmp_path / "none.json"), "--out", str(tmp_path / "new")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("shapeball sim2real: ") and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "new").exists()


def test_the_simulated_scores_run_on_pybullet_at_the_centre_of_the_randomisation():
    """A fit names the analytic backend it replayed; the loop's simulated scores are on PyBullet (the
    emulator's simulator), at the fitted point."""
    import gymnasium as gym

    from shapeball_env.sim.sim_display import SimDisplay
    from shapeball_env.sysid import SysIdResult

    values = {"actuator_delay_s": 0.0, "actuator_tau_s": 0.06, "actuator_max_rate_mm_s": 0.0, "gain_spread": 0.1}
    fitted = SysIdResult(
        {**values, "latency_s": 0.0, "rolling_resistance_mm": 0.05, "damping_per_s": 0.05}, {}
    ).config()
    assert fitted["backend"] == "analytic"
    config = train_config(fitted, {}, {"actuator_tau_s": [0.05, 0.07]})
    sim = on_pybullet(config)
    assert sim["backend"] == "pybullet" and "randomization" not in sim["display"]
    env = gym.make(ENV_ID, config=sim)
    try:
        assert isinstance(env.unwrapped.display, SimDisplay)
        assert env.unwrapped.display.config.actuator_tau_s == 0.06 and not env.unwrapped.display.config.randomization
    finally:
        env.close()


def test_the_randomised_training_sees_the_position_error_the_fit_left_as_camera_noise():
    """The fit's unexplained position error becomes the training's camera noise (pixel), on top of the
    host's sensing and the fitted latency; a fit without it (or with none left) adds nothing."""
    fitted = {"residuals": {"positions_rms_px": 0.065}}
    sensing = {"velocity_filter": True, "camera_hz": 52.0, **fit_noise(fitted)}  # host_sensing's, at 52 Hz
    config = env_config(train_config({"sensing": {"latency_s": 2 / 26}}, sensing, {})).sensing_config()
    assert config.noise_px == 0.065 and config.latency_s == pytest.approx(2 / 26) and config.velocity_filter
    assert fit_noise({"residuals": {"positions_rms_px": 0.0}}) == {} and fit_noise({}) == {}
