"""The sim-to-real loop's pieces that need no display: the randomisation around a fit, the training
config, the budgets and the command's refusals (the loop itself: tests/hardware/test_sim2real_loop.py)."""

import argparse
import json
import math

import pytest

from agents.sim2real import LoopConfig, host_sensing, randomization_ranges, spread_episodes, train_config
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


def test_recorded_episodes_spread_over_the_surface_with_distant_goals():
    eps = spread_episodes(20, seed=3)
    assert eps == spread_episodes(20, seed=3)
    for e in eps:
        (s,), (g,) = e["start"], e["goal"]
        assert all(1.5 <= v <= 8.5 for v in s + g) and math.dist(s, g) >= 3.0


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
