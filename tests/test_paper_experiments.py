"""The paper's experiments are defined once: the batched runner (the calibration) and the harness runner
(the reproduction) record the same trials and measure them alike."""

import numpy as np
import pytest

from shapeball_env.evaluation import paper
from shapeball_env.evaluation import paper_experiments as PE
from shapeball_env.plugins import BATCHED_POLICIES

TINY = {"step": 2, "position": 2, "obstacle": 1, "limit_cycle": 1, "formation": 1}


def _tiny():
    return PE.experiments(3, TINY, speeds=(4, 6), n_thetas=(0, 2), goal_s=4.0, orbit_s=4.0, formation_s=3.0)


@pytest.mark.parametrize("physics", ["default", "paper"])  # paper: camera latency and noise, balls lost
@pytest.mark.parametrize("name", ["step", "position", "obstacle", "limit_cycle", "formation"])
def test_both_runners_record_the_same_trials_and_values(name, physics):
    exp = _tiny()[name]
    config = {"physics": physics}
    batched, task_b = PE.run_batched(exp, config, BATCHED_POLICIES.factory("apf"))
    harness, task_h, results = PE.run_with_harness(exp, "apf", {"config": {**config, "backend": "analytic"}})
    assert batched.keys() == harness.keys() == {g.label for g in exp.groups}
    for label, runs in batched.items():
        other = harness[label]
        steps = exp.steps(1 / 26)
        assert runs.positions.shape == other.positions.shape == (steps + 1, len(results[label].rows), exp.balls, 2)
        np.testing.assert_allclose(runs.positions, other.positions, atol=1e-9)
        np.testing.assert_array_equal(runs.lost, other.lost)
        # the balls moved: the APF acted on the world
        assert np.abs(runs.positions[-1] - runs.positions[0]).max() > 0.3
    assert exp.values(batched, task_b) == exp.values(harness, task_h)


def test_trials_use_the_reproductions_seeds_and_options():
    exps = PE.experiments(5)
    step = exps["step"]
    speeds = [g for g in step.groups if g.label.startswith("speed")]
    assert [g.speed for g in speeds] == list(PE.SPEEDS)
    assert speeds[2].seeds == tuple(5 + 200 + i for i in range(6))
    assert step.groups[len(PE.SPEEDS)].seeds[0] == 5 + 1000
    assert all(o == {"speed": 4, "n_theta": 3} for o in step.groups[len(PE.SPEEDS) + 3].options)
    (pos,) = exps["position"].groups
    starts = np.array([o["start"][0] for o in pos.options])
    assert pos.seeds == tuple(range(5, 15)) and np.abs(starts - PE.START).max() <= 0.1
    assert {len(e.groups[0].seeds) for e in exps.values() if e.name != "step"} == {10, 4, 7}


def test_a_lost_ball_is_frozen_and_counted_out_of_the_band():
    """runs_of pads a trial that ended early with its last state on the surface, marked lost, and the
    limit-cycle measure counts that time outside the band."""

    class T:
        time_s = np.arange(4) / 26
        lost = np.array([[False], [False], [False], [True]])

        def __init__(self, pos):
            self.agent_positions = pos
            self.agent_velocities = np.zeros_like(pos)

    pos = np.array([[[8.0, 5.0]], [[8.0, 5.2]], [[8.0, 5.4]], [[11.0, 5.4]]])
    runs = PE.runs_of([T(pos)], steps=6, balls=1, control_period_s=1 / 26)
    np.testing.assert_allclose(runs.t, np.arange(7) / 26)
    assert runs.positions.shape == (7, 1, 1, 2)
    np.testing.assert_array_equal(runs.positions[3:, 0, 0], np.repeat([[8.0, 5.4]], 4, 0))
    assert runs.lost[:, 0].tolist() == [False] * 3 + [True] * 4
    lc = PE.experiments(0, {"limit_cycle": 1}, orbit_s=6 / 26)["limit_cycle"]
    facts = PE.TaskFacts(centre=(5.0, 5.0), r_inner=2.5, r_outer=3.5)
    assert lc.values({"limit_cycle": runs}, facts)["limit_cycle_in_band"] == pytest.approx(3 / 7)


def test_batched_paper_values_gives_every_criterion():
    values = paper.batched_paper_values({}, seed=1, orbit_s=4.0, trials=dict.fromkeys(PE.PAPER_TRIALS, 1))
    names = {c["name"] for c in paper.criteria(values)}
    assert names == set(paper.CRITERIA)
    assert 0.0 <= values["position_reached"] <= 1.0 and np.isfinite(values["formation_time_s"])


@pytest.mark.parametrize("physics", ["default", "paper"])
def test_rise_times_are_measured_from_the_sensed_and_from_the_true_speed(physics):
    """Default physics (no camera model): both are one measurement. The paper's camera (260 Hz, the
    velocity filter's lag, its latency): the sensed speed differs from the true one, and so do the
    measures taken from it."""
    exp = _tiny()["step"]
    runs, task = PE.run_batched(exp, {"physics": physics}, BATCHED_POLICIES.factory("apf"))
    values = exp.values(runs, task)
    r = runs["speed v=4"]
    assert r.true_velocities is not None and r.true_velocities.shape == r.velocities.shape
    true = {c["name"]: c["value"] for c in paper.true_rise_criteria(values)}
    assert set(true) == {"rise_time_true_v4", "rise_time_true_v6"}
    if physics == "default":
        np.testing.assert_array_equal(r.true_velocities, r.velocities)
        assert true["rise_time_true_v4"] == values["rise_time_v4"]
    else:
        assert np.abs(r.true_velocities - r.velocities).max() > 0.1
        assert values["peak_ratio_true_v4"] != values["peak_ratio_v4"]
