"""The sim-to-real loop end to end on an emulator with a hidden physical model, at a tiny budget: the
command records, fits, trains and scores into one run folder, and ``--resume`` redoes nothing."""

import argparse
import json

import numpy as np
import pytest

from agents.sim2real_cli import add_parser
from shapeball_env.evaluation.trajectory import Trajectory

pytestmark = pytest.mark.slow
# the display: its own actuator gains, camera latency and skin (coarser than the simulators default: cheaper)
HIDDEN = {
    "display": {"gain_spread": 0.1, "skin_vertices_per_pixel": 4, "physics_hz": 2080.0},
    "sensing": {"latency_s": 2 / 26},
}
TINY = [
    *("--record-episodes 1 --record-s 2 --fit-evals 8 --timesteps 256 --n-envs 8 --trials 2 --trial-s 2".split()),
]


def _sim2real(argv) -> int:
    parser = argparse.ArgumentParser()
    add_parser(parser.add_subparsers())
    args = parser.parse_args(["sim2real", *argv])
    return args.func(args)


def test_the_loop_walks_record_fit_train_score_in_one_folder_and_resumes(
    make_emulator, emulator_host_config, tmp_path, capsys
):
    emu = make_emulator(lockstep=True, physics=HIDDEN, seed=3, watchdog_s=2.0)
    hw = tmp_path / "hw.json"
    hw.write_text(json.dumps(emulator_host_config(emu)))
    out = tmp_path / "run"
    argv = ["--hardware", str(hw), "--out", str(out), "--place-url", emu.server.url + "/place", *TINY]
    assert _sim2real(argv) == 0, capsys.readouterr().err
    recordings = sorted((out / "record").glob("episode_*.npz"))
    assert len(recordings) == 3  # the APF on a field, apf-coast launched at 2 and 8 pixel/s
    trajs = [Trajectory.load(p) for p in recordings]
    assert [t.meta["policy"] for t in trajs] == ["apf", "apf-coast", "apf-coast"]
    assert trajs[0].n_steps == 52 and np.ptp(trajs[0].heights_mm) > 1.0  # the APF shaped the surface
    assert np.abs(trajs[1].commands_mm[26:]).max() == 0.0  # flat after the launch

    fit = json.loads((out / "fit" / "fit.json").read_text())
    assert 0.06 < fit["values"]["gain_spread"] < 0.14  # the hidden spread, seen in the measured heights
    assert json.loads((out / "fit" / "config.json").read_text()) == fit["config"]
    trained = json.loads((out / "train" / "env_config.json").read_text())
    for name, (lo, hi) in trained["display"]["randomization"].items():  # centred on the fit
        assert lo <= fit["values"][name] <= hi and hi > lo
    assert "gain_spread" in trained["display"]["randomization"]  # the fit gives the spread a sigma
    assert fit["residuals"]["positions_rms_px"] > 0  # the fit's unexplained position error, as camera noise
    assert trained["sensing"]["noise_px"] == pytest.approx(fit["residuals"]["positions_rms_px"])
    assert trained["sensing"]["velocity_filter"] and trained["sensing"]["camera_hz"] == 52.0
    assert (out / "train" / "model.zip").exists()

    summary = json.loads((out / "summary.json").read_text())
    for where in ("display", "sim"):
        for policy in ("apf", "trained"):
            folder = out / "scores" / f"{where}_{policy}"
            score = json.loads((folder / "score.json").read_text())
            assert summary["scores"][where][policy] == score
            assert score["trials"] == 2 and {c["name"] for c in score["paper"]} >= {"position_reached", "position_held"}
            assert len(list((folder / "trajectories").rglob("*.npz"))) == 2
    printed = capsys.readouterr().out
    assert f"wrote {out / 'summary.json'}" in printed

    stamps = {p: p.stat().st_mtime_ns for p in [*recordings, out / "fit" / "fit.json", out / "train" / "model.zip"]}
    assert _sim2real([*argv, "--resume"]) == 0
    assert {p: p.stat().st_mtime_ns for p in stamps} == stamps  # nothing redone
    assert json.loads((out / "summary.json").read_text())["scores"] == summary["scores"]
