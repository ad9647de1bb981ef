"""The emulator's hidden physical model (``--physics``): it acts on what the host measures, in motion,
and nothing the emulator reports or writes for the host carries it."""

import json

import numpy as np
import pytest

from shapeball_env.cli import main
from shapeball_env.display import BallSpec
from shapeball_env.hardware.emulator.physics import PhysicsError, load_physics
from shapeball_env.hardware.hardware_display import HardwareDisplay

PERIOD_S = 1.0 / 26.0
SLOPE = np.repeat(np.linspace(0.0, 12.0, 10)[:, None], 10, axis=1)  # rolls the ball towards x = 0
HIDDEN = {
    "display": {"actuator_delay_s": 2 * PERIOD_S, "actuator_tau_s": 0.0, "gain_spread": 0.2},
    "sensing": {"latency_s": 3 * PERIOD_S},
}

# the hidden model's field names and values, as they would appear in JSON
LEAKS = ("actuator_", "gain_spread", "latency_s", "sensing", "physics", "0.0769", "0.1153")


@pytest.fixture
def hidden_display(make_emulator, emulator_host_config):
    def make(physics, **kw):
        emu = make_emulator(start_px=[[6.0, 6.0]], lockstep=True, physics=physics, **kw)
        d = HardwareDisplay(emulator_host_config(emu, reset={"mode": "none"}), [BallSpec("orange")])
        made.append(d)
        d.reset(np.array([[6.0, 6.0]]))
        return emu, d

    made: list = []
    yield make
    for d in made:
        d.close()


def _heights_after(d, commands):
    out = []
    for h in commands:
        d.command(h)
        d.advance()
        out.append(d.heights_mm())
    return np.array(out)


def test_the_measured_heights_follow_the_command_two_periods_late_through_the_hidden_gains(hidden_display):
    """Delay d = 2 periods, no lag: h_k = clip(g * c_{k-d}); the gains spread 0.2 and stay the device's own."""
    emu, d = hidden_display(HIDDEN)
    step = np.full((10, 10), 5.0)
    h = _heights_after(d, [step] * 4)
    assert np.abs(h[:2]).max() == 0.0  # nothing moves for two periods
    gains = h[2] / 5.0
    assert 0.14 < gains.std() < 0.26 and abs(gains.mean() - 1.0) < 0.06
    np.testing.assert_allclose(h[3], h[2])  # no lag: there at once
    emu.place([[5.0, 5.0]])  # a new placement: the same actuators
    d.reset(np.array([[5.0, 5.0]]))
    again = _heights_after(d, [step] * 3)
    np.testing.assert_allclose(again[2], h[2])


def test_the_host_sees_the_ball_three_periods_late_behind_the_hidden_camera_latency(hidden_display):
    emu, d = hidden_display({"sensing": HIDDEN["sensing"]})
    seen, truth = [], []
    for _ in range(40):
        d.command(SLOPE)
        seen.append(d.advance().positions[0].copy())
        truth.append(np.array(emu.status()["ball_positions"][0]))
    seen, truth = np.array(seen), np.array(truth)
    assert truth[0, 0] - truth[-1, 0] > 0.5  # pixel: the ball rolled
    errors = [np.abs(seen[10:] - truth[10 - s : 40 - s]).max() for s in range(6)]
    assert int(np.argmin(errors)) == 3 and errors[3] < 0.03, np.round(errors, 3)


def test_nothing_the_host_is_given_carries_the_hidden_model(make_emulator, emulator_host_config):
    plain = make_emulator(lockstep=True)
    hidden = make_emulator(lockstep=True, physics=HIDDEN)
    assert hidden.device_info() == plain.device_info()
    assert set(hidden.status()) == set(plain.status())
    local = {"port", "stream_url"}
    a, b = emulator_host_config(plain), emulator_host_config(hidden)
    assert {k: v for k, v in a.items() if k not in ("serial", "camera")} == {
        k: v for k, v in b.items() if k not in ("serial", "camera")
    }
    assert {k: v for k, v in a["camera"].items() if k != "source"} == {
        k: v for k, v in b["camera"].items() if k != "source"
    }
    assert {k: v for k, v in a["serial"].items() if k not in local} == {
        k: v for k, v in b["serial"].items() if k not in local
    }
    text = json.dumps(b) + json.dumps({k: v for k, v in hidden.status().items() if k not in ("heights_mm",)})
    for word in LEAKS:
        assert word not in text


def test_emulate_with_a_physics_file_tells_the_host_nothing_of_it(tmp_path, capsys):
    physics = tmp_path / "model.json"
    physics.write_text(json.dumps(HIDDEN))
    outputs = {}
    for name, extra in (("plain", []), ("hidden", ["--physics", str(physics)])):
        cfg = tmp_path / f"{name}.json"
        assert main(["emulate", "--seconds", "0.2", "--lockstep", "--write-config", str(cfg), *extra]) == 0
        out, err = capsys.readouterr()
        outputs[name] = (json.loads(out.splitlines()[0]), err, json.loads(cfg.read_text()))
    (line_p, _, cfg_p), (line_h, err_h, cfg_h) = outputs["plain"], outputs["hidden"]
    assert set(line_h) == set(line_p)
    for d in (cfg_p, cfg_h):
        d["serial"].pop("port"), d["camera"].pop("source")
    assert cfg_h == cfg_p
    line_h.pop("config")  # the path given (the test's folder name)
    for text in (json.dumps(line_h), err_h, json.dumps(cfg_h)):
        for word in LEAKS:
            assert word not in text


@pytest.mark.parametrize(
    "content, why",
    [
        ("{not json", "not valid JSON"),
        ("[1, 2]", "must be a JSON object"),
        ('{"analytic": {}}', "unknown section(s) ['analytic']"),
        ('{"display": {"rows": 8}}', "display.rows is what the device reports"),
        ('{"display": {"randomization": {"damping_per_s": [0, 1]}}}', "one physics; give fixed values"),
        ('{"sensing": {"velocity_filter": true}}', "velocity_filter is the host's velocity estimate"),
        ('{"sensing": {"latency_s": -1}}', "sensing.latency_s"),
        ('{"display": {"actuator_tau_s": -0.1}}', "display.actuator_tau_s must be"),
        ('{"display": {"no_such": 1}}', "unknown SimConfig field(s) ['no_such']"),
        ('{"sensing": {"camera_hz": 300, "noise_px": 0.1}}', "must divide the physics rate"),
    ],
)
def test_emulate_with_a_bad_physics_file_says_why_in_one_line_before_starting(content, why, tmp_path, capsys):
    physics = tmp_path / "bad.json"
    physics.write_text(content)
    assert main(["emulate", "--seconds", "0", "--physics", str(physics)]) == 2
    out, err = capsys.readouterr()
    assert out == "" and len(err.strip().splitlines()) == 1, err
    assert err.startswith(f"shapeball emulate: {physics}: ") and why in err, err


def test_a_missing_physics_file_is_named():
    with pytest.raises(PhysicsError, match=r"no-such\.json: cannot read it"):
        load_physics("no-such.json")
