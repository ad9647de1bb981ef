"""benchmarks/train_rl.py's verdicts: the primary paper criterion decides, per task, and a kept seed is the
best on it; each configuration names the reward it trained on."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import train_rl  # noqa: E402


def entry(primary_per_seed, returns, rising=(False, False, False)):
    def stats(v):
        return {"mean": float(np.mean(v)), "std": float(np.std(v)), "per_seed": list(v)}

    return {
        "seeds": [0, 1, 2][: len(returns)],
        "curves": {str(i): {"still_rising": r} for i, r in enumerate(rising[: len(returns)])},
        "metrics": {"PRIMARY": stats(primary_per_seed), "return": stats(returns)},
    }


def test_every_task_has_a_primary_criterion_among_its_metrics():
    for env_id, key in train_rl.PRIMARY.items():
        assert key in {k for k, _, _ in train_rl.METRICS[env_id]}, env_id


def test_a_time_criterion_is_better_lower_and_the_verdict_says_when_it_is_not_earned(monkeypatch):
    monkeypatch.setitem(train_rl.METRICS, "T", [("time_to_formation", "time to formation (s)", "low")])

    def task(apf, rl, rising=(False, False, False)):
        e = entry(rl, [-1.0] * len(rl), rising)
        e["metrics"]["time_to_formation"] = e["metrics"].pop("PRIMARY")
        a = {"metrics": {"time_to_formation": {"mean": apf}, "return": {"mean": -1.0}}}
        return {"env_id": "T", "primary": "time_to_formation", "policies": {"apf": a, "rl": e}}

    (line,) = [x for x in train_rl.primary_verdict(task(1.69, [1.60, 1.62, 1.64])) if x.startswith("- rl")]
    assert "reaches the APF (1.62 vs 1.69)" in line and "not yet earned" not in line
    (line,) = [x for x in train_rl.primary_verdict(task(1.69, [1.70, 1.71])) if x.startswith("- rl")]
    assert "does not reach" in line and "not yet earned: 2 seeds of 3" in line
    (line,) = [x for x in train_rl.primary_verdict(task(1.69, [1.6] * 3, (False, True, False))) if x.startswith("- rl")]
    assert "still rising" in line


def test_the_kept_seed_is_the_best_on_the_primary_criterion_then_the_return():
    e = entry([0.9, 0.95, 0.95], [-100.0, -300.0, -200.0])
    best = max(range(3), key=lambda i: train_rl._seed_score(e, i, "PRIMARY", False))
    assert best == 2  # 0.95 twice: the better return of the two
    assert max(range(3), key=lambda i: train_rl._seed_score(e, i, "PRIMARY", True)) == 0  # lower wins


def test_the_time_in_the_band_is_better_higher_and_a_time_to_the_goal_lower():
    assert not train_rl.lower_is_better("ShapeBallLimitCycle-v0", "time_in_band")
    assert train_rl.lower_is_better("ShapeBall-v0", "time_to_goal")
    assert train_rl.lower_is_better("ShapeBallFormation-v0", "time_to_formation")
    e = entry([0.85, 0.86, 0.84], [-1.0] * 3)
    e["metrics"]["time_in_band"] = e["metrics"].pop("PRIMARY")
    apf = {"metrics": {"time_in_band": {"mean": 0.80}, "return": {"mean": -1.0}}}
    task = {"env_id": "ShapeBallLimitCycle-v0", "primary": "time_in_band", "policies": {"apf": apf, "rl": e}}
    (line,) = [x for x in train_rl.primary_verdict(task) if x.startswith("- rl")]
    assert "reaches the APF (0.85 vs 0.80)" in line


def test_each_configuration_names_its_reward():
    assert train_rl.reward_name("ShapeBall-v0", "ppo_repulsor") == "task reward (default)"
    assert train_rl.reward_name("ShapeBallLimitCycle-v0", "ppo_apf_bump_band") == "task reward (band)"
    assert (
        train_rl.reward_name("ShapeBallObstacle-v0", "ppo_apf_bump_penalty20_dr")
        == "task reward (default), clearance penalty 20 per step, domain randomisation"
    )
    for env_id, name in train_rl.CONFIGS:
        dr = "domain randomisation" in train_rl.reward_name(env_id, name)
        assert dr == name.endswith("_dr"), (env_id, name)
        if dr:  # the ranges a sysid leaves uncertain, at least as wide as the issue's
            cfg = train_rl.OVERRIDES[(env_id, name)]["env_kwargs"]["config"]
            assert cfg["display"]["randomization"] == train_rl.RANDOMIZATION
