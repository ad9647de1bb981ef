"""APF vs RL at scale: PPO trained on the batched analytic backend, judged on PyBullet.

  python benchmarks/train_rl.py train [--only ShapeBall-v0/ppo_repulsor] [--runs runs/rl]
        every configuration x seed below, one after the other (skips finished runs, resumes
        interrupted ones from their checkpoints); progress lines in <runs>/train.log
  python benchmarks/train_rl.py evaluate [--episodes 16]
        every finished run (its best_model.zip, chosen on analytic evaluation episodes) and the APF
        through the evaluation harness on the PyBullet env (default physics), episodes seeded
        EVAL_SEED + i (never used in training); writes benchmarks/results/rl/<env id>.md,
        summary.json and keeps the best seed of each task's best configuration as
        benchmarks/results/rl/models/<env id>/<name>.zip (+ its config.yml)
  python benchmarks/train_rl.py curves
        training curves (periodic analytic evaluation, one line per seed) -> benchmarks/results/rl/curves.png
  python benchmarks/train_rl.py overview
        every task's table from summary.json -> benchmarks/results/rl/README.md

The physics is the DEFAULT preset of this commit (before the physics calibration). Run it on an
otherwise idle core: one training process at a time, torch with one thread.
"""

from __future__ import annotations

import argparse
import functools
import json
import math
import os
import platform
import shutil
import sys
import time
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).absolute().parents[1]
sys.path.insert(0, str(ROOT))
RESULTS = ROOT / "benchmarks" / "results" / "rl"
HYPERPARAMS = ROOT / "agents" / "hyperparams" / "ppo_batched.yml"
EVAL_SEED = 900_000  # harness episodes EVAL_SEED + i; training worlds are seeded seed * 1_000_003 + i
SEEDS = (0, 1, 2)
RESIDUAL = {"scale_mm": 3.0, "basis": "dct", "k": 3}

# (env id, name) -> (algo, action, action kwargs, total env steps per seed)
CONFIGS: dict[tuple[str, str], tuple[str, str, dict, int]] = {
    ("ShapeBall-v0", "ppo_repulsor"): ("ppo", "repulsor", {}, 3_000_000),
    ("ShapeBall-v0", "ppo_residual"): ("ppo", "residual", RESIDUAL, 2_000_000),
    ("ShapeBallObstacle-v0", "ppo_repulsor"): ("ppo", "repulsor", {}, 3_000_000),
    ("ShapeBallObstacle-v0", "ppo_residual"): ("ppo", "residual", RESIDUAL, 2_000_000),
    ("ShapeBallVelocityField-v0", "ppo_repulsor"): ("ppo", "repulsor", {}, 4_000_000),
    ("ShapeBallVelocityField-v0", "ppo_residual"): ("ppo", "residual", RESIDUAL, 2_000_000),
    ("ShapeBallLimitCycle-v0", "ppo_repulsor"): ("ppo", "repulsor", {}, 2_000_000),
    ("ShapeBallLimitCycle-v0", "ppo_residual"): ("ppo", "residual", RESIDUAL, 2_000_000),
    ("ShapeBallMulti-v0", "ppo_repulsors"): ("ppo", "repulsors", {}, 3_000_000),
    ("ShapeBallFormation-v0", "ppo_repulsors"): ("ppo", "repulsors", {}, 3_000_000),
    ("ShapeBall-v0", "ppo_residual_small"): ("ppo", "residual", {**RESIDUAL, "scale_mm": 1.0}, 1_500_000),
    # the reward options that measure what the paper measures, and the residual in the APF's own bump
    ("ShapeBallObstacle-v0", "ppo_apf_bump_penalty20"): ("ppo", "apf_bump", {}, 1_000_000),
    ("ShapeBallLimitCycle-v0", "ppo_repulsor_band"): ("ppo", "repulsor", {}, 2_000_000),
    ("ShapeBallLimitCycle-v0", "ppo_apf_bump"): ("ppo", "apf_bump", {}, 1_000_000),
    ("ShapeBallLimitCycle-v0", "ppo_apf_bump_band"): ("ppo", "apf_bump", {}, 1_000_000),
    ("ShapeBallObstacle-v0", "ppo_apf_bump_penalty100"): ("ppo", "apf_bump", {}, 1_000_000),
    # each task's winning configuration, trained again under the sysid's uncertain ranges (RANDOMIZATION)
    ("ShapeBall-v0", "ppo_repulsor_dr"): ("ppo", "repulsor", {}, 3_000_000),
    ("ShapeBallObstacle-v0", "ppo_apf_bump_penalty20_dr"): ("ppo", "apf_bump", {}, 1_000_000),
    ("ShapeBallObstacle-v0", "ppo_apf_bump_penalty100_dr"): ("ppo", "apf_bump", {}, 1_000_000),
    ("ShapeBallVelocityField-v0", "ppo_repulsor_dr"): ("ppo", "repulsor", {}, 4_000_000),
    ("ShapeBallLimitCycle-v0", "ppo_apf_bump_band_dr"): ("ppo", "apf_bump", {}, 1_000_000),
}
GOAL_CONFIG = {"observe_heights": False, "off_surface_penalty": 1000.0}
# damping, camera latency, actuator lag and gain spread: the ranges a sysid leaves uncertain
RANDOMIZATION = {
    "damping_per_s": [0.0, 1.0],
    "latency_s": [0.0, 0.2],
    "actuator_tau_s": [0.01, 0.1],
    "gain_spread": [0.0, 0.1],
}
DR = {"display": {"randomization": RANDOMIZATION}}
QUIET = "dict(net_arch=dict(pi=[64, 64], vf=[64, 64]), log_std_init=-1.0)"  # a residual that starts at the APF
PENALTY20 = {**GOAL_CONFIG, "task_params": {"collision_penalty": 20.0}}
PENALTY100 = {**GOAL_CONFIG, "task_params": {"collision_penalty": 100.0}}
BAND = {"observe_heights": False, "task_params": {"reward_type": "band"}}
# hyperparameters of a configuration that differ from the YAML's: a smaller, quieter residual (std 0.22, 1 mm)
OVERRIDES = {
    ("ShapeBall-v0", "ppo_residual_small"): {
        "policy_kwargs": "dict(net_arch=dict(pi=[64, 64], vf=[64, 64]), log_std_init=-1.5)"
    },
    # a tuned clearance penalty: 20 reward units per step closer than 1 pixel to the obstacle
    ("ShapeBallObstacle-v0", "ppo_apf_bump_penalty20"): {"env_kwargs": {"config": PENALTY20}, "policy_kwargs": QUIET},
    # time in the band plus speed along the orbit, rather than the speed error
    ("ShapeBallLimitCycle-v0", "ppo_repulsor_band"): {"env_kwargs": {"config": BAND}},
    ("ShapeBallLimitCycle-v0", "ppo_apf_bump"): {
        "env_kwargs": {"config": {"observe_heights": False}},
        "policy_kwargs": QUIET,
    },
    ("ShapeBallLimitCycle-v0", "ppo_apf_bump_band"): {"env_kwargs": {"config": BAND}, "policy_kwargs": QUIET},
    ("ShapeBallObstacle-v0", "ppo_apf_bump_penalty100"): {"env_kwargs": {"config": PENALTY100}, "policy_kwargs": QUIET},
    ("ShapeBall-v0", "ppo_repulsor_dr"): {"env_kwargs": {"config": {**GOAL_CONFIG, **DR}}},
    ("ShapeBallObstacle-v0", "ppo_apf_bump_penalty20_dr"): {
        "env_kwargs": {"config": {**PENALTY20, **DR}},
        "policy_kwargs": QUIET,
    },
    ("ShapeBallObstacle-v0", "ppo_apf_bump_penalty100_dr"): {
        "env_kwargs": {"config": {**PENALTY100, **DR}},
        "policy_kwargs": QUIET,
    },
    ("ShapeBallVelocityField-v0", "ppo_repulsor_dr"): {"env_kwargs": {"config": {"observe_heights": False, **DR}}},
    ("ShapeBallLimitCycle-v0", "ppo_apf_bump_band_dr"): {
        "env_kwargs": {"config": {**BAND, **DR}},
        "policy_kwargs": QUIET,
    },
}

# the harness's metrics shown per task (key, column title, better: "low" | "high" | None)
GOAL = [
    ("success", "success", "high"),
    ("time_to_goal", "time to goal (s)", "low"),
    ("settling_error", "settling error (px)", "low"),
    ("overshoot", "overshoot (px)", "low"),
]
COMMON = [("effort_mean_mm", "effort (mm)", "low"), ("balls_lost", "balls lost", "low")]
METRICS = {
    "ShapeBall-v0": GOAL + COMMON,
    "ShapeBallObstacle-v0": GOAL
    + [
        ("min_clearance", "clearance (px)", "high"),
        ("clear_1px", ">= 1 px", "high"),
        ("success_clear", "success & >= 1 px", "high"),
    ]
    + COMMON,
    "ShapeBallVelocityField-v0": [
        ("rise_below_0_5s", "rise < 0.5 s", "high"),
        ("reached_90", "reaches 0.9 v", "high"),
        ("rise_time", "rise time (s)", "low"),
        ("steady_speed_ratio", "steady speed / v", "high"),
        ("direction_error_deg", "direction error (deg)", None),
        ("effort_mean_mm", "effort (mm)", "low"),
        ("balls_lost", "ball crossed the edge", None),  # the field drives it off the surface: not a failure
    ],
    "ShapeBallLimitCycle-v0": [
        ("time_in_band", "time in band", "high"),
        ("radius_mean", "radius (px)", None),
        ("orbits", "orbits", "high"),
    ]
    + COMMON,
    "ShapeBallMulti-v0": GOAL + [("min_ball_gap", "min ball gap (px)", "high")] + COMMON,
    "ShapeBallFormation-v0": [
        ("success", "success", "high"),
        ("time_to_formation", "time to formation (s)", "low"),
        ("side_error", "side error (px)", "low"),
        ("min_ball_gap", "min ball gap (px)", "high"),
    ]
    + COMMON,
}
# each task's primary paper criterion: the verdict RL must earn against the APF
PRIMARY = {
    "ShapeBall-v0": "success",
    "ShapeBallObstacle-v0": "success_clear",
    "ShapeBallVelocityField-v0": "rise_below_0_5s",
    "ShapeBallLimitCycle-v0": "time_in_band",
    "ShapeBallMulti-v0": "success",
    "ShapeBallFormation-v0": "time_to_formation",
}
TIE_REL, TIE_ABS = 0.05, 0.01  # |RL - APF| <= 5 % of the APF's value + 0.01: "within 5 %", neither better nor worse
PHYSICS_NOTE = (
    "Physics: the DEFAULT preset of the -v0 ids (PyBullet, its own losses) in training (analytic backend) and "
    "evaluation (PyBullet); `_dr` configurations train under domain randomisation over the ranges a sysid "
    "leaves uncertain (RANDOMIZATION in benchmarks/train_rl.py). The robustness across physics variations is "
    "in physics_grid/ (benchmarks/rl_physics_grid.py)."
)


def run_dir(runs: Path, env_id: str, name: str, seed: int) -> Path:
    return runs / env_id / f"{name}_s{seed}"


def _log(runs: Path, text: str) -> None:
    line = f"{time.strftime('%H:%M:%S')} {text}"
    print(line, flush=True)
    with open(runs / "train.log", "a") as f:
        f.write(line + "\n")


# -- train ----------------------------------------------------------------------------------------
def train_one(
    runs: Path, env_id: str, name: str, seed: int, steps: int | None = None, overrides: dict | None = None
) -> dict:
    """Train (or resume, or skip) one run; returns {"steps", "wall_s"}: the env steps the model trained
    (whole rollouts, so at least the budget) and the wall time summed over sessions (s).

    ``overrides``: hyperparameters replacing the YAML's (e.g. a tiny n_envs / n_steps for tests)."""
    import torch

    from agents.train import RunSpec, latest_checkpoint, resume, train, zip_timesteps

    torch.set_num_threads(1)
    algo, action, action_kwargs, default_steps = CONFIGS[(env_id, name)]
    steps = int(steps or default_steps)
    out = run_dir(runs, env_id, name, seed)
    wall_file = out / "wall.json"
    wall = json.loads(wall_file.read_text()) if wall_file.exists() else {"wall_s": 0.0}
    if (out / "model.zip").exists() and zip_timesteps(out / "model.zip") >= steps:
        return {"steps": zip_timesteps(out / "model.zip"), **wall}
    t = time.perf_counter()
    eval_every = min(max(steps // 20, 50_000), steps)  # a small budget: once, at its end
    if (out / "config.yml").exists() and latest_checkpoint(out) is None and not (out / "model.zip").exists():
        _log(runs, f"{out}: interrupted before its first checkpoint; starting again")
        shutil.rmtree(out)
    if (out / "config.yml").exists():
        _log(runs, f"{out}: resuming to {steps} steps")
        resume(out, steps)
    else:
        _log(runs, f"{out}: training {algo} {action} {steps} steps")
        spec = RunSpec(
            algo,
            env_id,
            seed,
            steps,
            action,
            dict(action_kwargs),
            hyperparams_file=str(HYPERPARAMS),
            overrides={**OVERRIDES.get((env_id, name), {}), **(overrides or {})},
            backend="analytic",
            eval_freq=eval_every,
            n_eval_episodes=32,
            checkpoint_freq=max(steps // 5, 1),
        )
        train(spec, out)
    wall["wall_s"] += time.perf_counter() - t
    wall_file.write_text(json.dumps(wall))
    _log(runs, f"{out}: done in {wall['wall_s']:.0f} s")
    return {"steps": zip_timesteps(out / "model.zip"), **wall}  # what it trained: whole rollouts, >= the budget


def cmd_train(args) -> int:
    runs = Path(args.runs)
    runs.mkdir(parents=True, exist_ok=True)
    chosen = [c for c in CONFIGS if not args.only or f"{c[0]}/{c[1]}" in args.only]
    if args.task_major:  # each task's seeds together: its evaluation can start while the next task trains
        order = [(c, seed) for c in chosen for seed in args.seeds]
    else:  # every configuration's first seed first: a cut-short sweep still covers every task
        order = [(c, seed) for seed in args.seeds for c in chosen]
    for (env_id, name), seed in order:
        train_one(runs, env_id, name, seed, args.steps)
    return 0


# -- evaluate -------------------------------------------------------------------------------------
def _episode_values(result, policy: str, key: str) -> np.ndarray:
    rows = [r for r in result.rows if r["policy"] == policy]
    if key == "clear_1px":
        return np.array([float(r.get("min_clearance", math.nan) >= 1.0) for r in rows])
    if key == "success_clear":
        return np.array([float(r.get("success", 0.0) > 0 and r.get("min_clearance", math.nan) >= 1.0) for r in rows])
    if key == "reached_90":
        return np.array([float(math.isfinite(r.get("rise_time", math.nan))) for r in rows])
    if key == "rise_below_0_5s":
        return np.array([float(r.get("rise_time", math.nan) < 0.5) for r in rows])
    return np.array([float(r.get(key, math.nan)) for r in rows])


def _stats(values: list[float]) -> dict:
    v = np.array([x for x in values if x is not None and math.isfinite(x)], float)
    return {
        "mean": float(v.mean()) if len(v) else None,
        "std": float(v.std()) if len(v) else None,
        "per_seed": [None if x is None or not math.isfinite(x) else float(x) for x in values],
    }


def curve_summary(out: Path) -> dict:
    """The run's periodic analytic evaluation: steps, mean returns, and whether the return still rose
    over the last quarter of the budget (last evaluation > best before it, by more than 1 %)."""
    with np.load(out / "evaluations.npz") as z:
        t, r = z["timesteps"], z["results"].mean(axis=1)
        succ = z["successes"].mean(axis=1) if "successes" in z and z["successes"].size else np.full(len(t), np.nan)
    late = t >= 0.75 * t[-1]
    early_best = float(r[~late].max()) if (~late).any() else -math.inf
    rising = bool(r[late].max() > early_best + 0.01 * abs(early_best))
    return {"timesteps": t.tolist(), "return": r.tolist(), "success": succ.tolist(), "still_rising": rising}


def reward_name(env_id: str, name: str) -> str:
    """The reward a configuration trained on, in words (the README says which reward each kept model used)."""
    config = OVERRIDES.get((env_id, name), {}).get("env_kwargs", {}).get("config", {})
    params = config.get("task_params", {})
    parts = [f"task reward ({params.get('reward_type', 'default')})"]
    if "tangential_weight_s_per_px" in params:
        parts.append(f"speed along the orbit x {params['tangential_weight_s_per_px']:g} s/pixel")
    if "collision_penalty" in params:
        parts.append(f"clearance penalty {params['collision_penalty']:g} per step")
    if config.get("display", {}).get("randomization"):
        parts.append("domain randomisation")
    return ", ".join(parts)


def finished_runs(runs: Path, env_id: str, configs) -> tuple[dict[str, str], dict[str, list[tuple[int, Path]]]]:
    """The policies to score on ``env_id`` ("apf" and each finished run's best model, by name_sSEED) and
    the finished runs per configuration name ((seed, folder) each), of ``configs``' (env id, name) keys."""
    policies, groups = {"apf": "apf"}, {}
    for eid, name in configs:
        if eid != env_id:
            continue
        for seed in SEEDS:
            out = run_dir(runs, env_id, name, seed)
            if (out / "best_model.zip").exists() and (out / "model.zip").exists():
                policies[f"{name}_s{seed}"] = str(out / "best_model.zip")
                groups.setdefault(name, []).append((seed, out))
    return policies, groups


def evaluate_task(runs: Path, env_id: str, episodes: int) -> dict:
    """APF and every finished run of ``env_id`` on the PyBullet env, the same episodes for all."""
    from agents.train import zip_timesteps
    from shapeball_env.evaluation import evaluate

    policies, groups = finished_runs(runs, env_id, CONFIGS)
    t = time.perf_counter()
    result = evaluate(policies, env_id, episodes=episodes, seed=EVAL_SEED, progress=False)
    eval_wall = time.perf_counter() - t
    keys = [k for k, _, _ in METRICS[env_id]] + ["return"]
    per_policy = {
        p: {
            k: float(np.nanmean(v)) if np.isfinite(v).any() else None
            for k in keys
            for v in [_episode_values(result, p, k)]
        }
        for p in policies
    }
    task = {
        "env_id": env_id,
        "episodes": episodes,
        "eval_seeds": [EVAL_SEED, EVAL_SEED + episodes - 1],
        "eval_backend": "pybullet (default physics)",
        "eval_wall_s": eval_wall,
        "primary": PRIMARY[env_id],
        "evaluated_at_commit": _commit(),
        "policies": {
            "apf": {
                "backend": "none (hand-designed, Table I / Table II for formation)",
                "train_steps": 0,
                "seeds": [],
                "metrics": {
                    k: {"mean": per_policy["apf"][k], "std": _std_over_episodes(result, "apf", k)} for k in keys
                },
            }
        },
    }
    for name, members in groups.items():
        algo, action, action_kwargs, _ = CONFIGS[(env_id, name)]
        walls = [
            json.loads((o / "wall.json").read_text())["wall_s"] if (o / "wall.json").exists() else None
            for _, o in members
        ]
        best_steps = [zip_timesteps(o / "best_model.zip") for _, o in members]
        steps = [zip_timesteps(o / "model.zip") for _, o in members]
        task["policies"][name] = {
            "backend": "analytic (training), pybullet (evaluation)",
            "algo": algo,
            "action": action,
            "action_kwargs": action_kwargs,
            "reward": reward_name(env_id, name),
            "curves": {str(s): curve_summary(o) for s, o in members},
            "train_steps": steps,
            "best_model_steps": best_steps,
            "train_wall_s": walls,
            "seeds": [s for s, _ in members],
            "metrics": {k: _stats([per_policy[f"{name}_s{s}"][k] for s, _ in members]) for k in keys},
        }
    return task


def _commit() -> str:
    import subprocess

    out = subprocess.run(["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True, text=True)
    return out.stdout.strip() or "unknown"


def _std_over_episodes(result, policy: str, key: str) -> float | None:
    v = _episode_values(result, policy, key)
    v = v[np.isfinite(v)]
    return float(v.std()) if len(v) else None


def lower_is_better(env_id: str, key: str, metrics: dict | None = None) -> bool:
    """Whether a smaller ``key`` is better on ``env_id`` (the direction in ``metrics``, default METRICS: a
    time to the goal is, the time in the band is not)."""
    return dict((k, b) for k, _, b in (metrics or METRICS)[env_id])[key] == "low"


def _seed_score(p: dict, i: int, primary: str, low: bool) -> tuple[float, float]:
    """(primary criterion, higher better; return) of seed index ``i`` of a configuration's entry; ``low``:
    the criterion is better smaller."""
    v = p["metrics"][primary]["per_seed"][i]
    v = (-v if low else v) if v is not None else -math.inf
    return v, p["metrics"]["return"]["per_seed"][i] or -math.inf


def _copy_run_config(src: Path, dst: Path) -> None:
    """A run's config.yml with the repository's hyperparameter file, not this machine's path."""
    config = yaml.safe_load((src / "config.yml").read_text())
    config["hyperparams_file"] = str(HYPERPARAMS.relative_to(ROOT))
    (dst / "config.yml").write_text(yaml.safe_dump(config, sort_keys=False))


def keep_best_models(runs: Path, task: dict, low: bool | None = None, copy_config=_copy_run_config) -> list[str]:
    """Copy each configuration's best seed (by the task's primary criterion, then return, on the PyBullet
    episodes) into benchmarks/results/rl/models/<env id>/<name>/ (model.zip + ``copy_config``'s
    config.yml); ``low``: the criterion is better smaller (default: METRICS' direction)."""
    kept = []
    if low is None:
        low = lower_is_better(task["env_id"], task["primary"])
    for name, p in task["policies"].items():
        if name == "apf":
            continue
        best = max(range(len(p["seeds"])), key=lambda i, p=p: _seed_score(p, i, task["primary"], low))
        src = run_dir(runs, task["env_id"], name, p["seeds"][best])
        dst = RESULTS / "models" / task["env_id"] / name
        if dst.exists():
            shutil.rmtree(dst)
        dst.mkdir(parents=True)
        shutil.copy(src / "best_model.zip", dst / "model.zip")
        copy_config(src, dst)
        p["kept_model"], p["kept_seed"] = str((dst / "model.zip").relative_to(ROOT)), p["seeds"][best]
        kept.append(p["kept_model"])
    return kept


def _fmt(m: dict | None, nd: int = 2) -> str:
    if m is None or m.get("mean") is None:
        return "n/a"
    defined = [v for v in m.get("per_seed", []) if v is not None]
    cell = f"{m['mean']:.{nd}f} +- {m['std']:.{nd}f}"
    if "per_seed" in m and len(defined) < len(m["per_seed"]):
        cell += f" ({len(defined)}/{len(m['per_seed'])} seeds)"
    return cell


def task_markdown(task: dict) -> str:
    env_id = task["env_id"]
    lines = [
        f"# {env_id}: APF vs RL, judged on PyBullet",
        "",
        PHYSICS_NOTE,
        "",
        f"{task['episodes']} evaluation episodes on the PyBullet env (`gym.make('{env_id}')`, the harness's default "
        f"config), seeds {task['eval_seeds'][0]}..{task['eval_seeds'][1]}, the same for every policy and never used "
        "in training. RL rows: mean +- std over training seeds of each seed's mean over the episodes (its "
        "best_model.zip, chosen on analytic evaluation episodes); APF: +- is over episodes.",
        f"Evaluated at commit {task.get('evaluated_at_commit', 'e536ed5 (an earlier physics)')[:7]}.",
        "",
        *task_table(task),
        "",
        "Metric definitions: `shapeball_env/evaluation/metrics.py`. `>= 1 px`: fraction of episodes with clearance "
        "of at least 1 pixel from the obstacle (the paper's criterion); `rise < 0.5 s`: fraction whose 10-90 % rise "
        "time toward v is below 0.5 s (the paper's criterion); `reaches 0.9 v`: fraction with a defined rise time.",
    ]
    return "\n".join(lines) + "\n"


def task_table(task: dict) -> list[str]:
    """The task's table and verdict lines (markdown)."""
    cols = METRICS[task["env_id"]]
    lines = [
        "| policy | reward | train steps/seed | train wall/seed (s) | "
        + " | ".join(c for _, c, _ in cols)
        + " | return | still rising |",
        "|---|---|---|---|" + "---|" * (len(cols) + 2),
    ]
    for name, p in task["policies"].items():
        walls = [w for w in p.get("train_wall_s", []) if w is not None]
        wall = f"{np.mean(walls):.0f}" if walls else "-"
        steps = "/".join(sorted({f"{s / 1e6:.1f}M" for s in p["train_steps"]})) if p["train_steps"] else "-"
        label = name if name != "apf" else "APF"
        if name != "apf":
            label += f" ({len(p['seeds'])} seeds)"
        rising = ", ".join("yes" if c["still_rising"] else "no" for c in p.get("curves", {}).values()) or "-"
        cells = [_fmt(p["metrics"][k]) for k, _, _ in cols] + [_fmt(p["metrics"]["return"], 1)]
        reward = p.get("reward", "task reward" if name == "apf" else "task reward (default)")
        lines.append(f"| {label} | {reward} | {steps} | {wall} | " + " | ".join(cells) + f" | {rising} |")
    lines += primary_verdict(task)
    lines += [
        "",
        "Verdict (mean over seeds vs the APF; better = "
        + ", ".join(f"{c}: {'higher' if b == 'high' else 'lower'}" for _, c, b in cols if b)
        + "):",
        "",
    ]
    apf = task["policies"]["apf"]["metrics"]
    for name, p in task["policies"].items():
        if name == "apf":
            continue
        wins, losses, ties = [], [], []
        for k, c, b in cols:
            a, r = apf[k]["mean"], p["metrics"][k]["mean"]
            if b is None or a is None or r is None:
                continue
            if abs(r - a) <= TIE_REL * abs(a) + TIE_ABS:
                ties.append(c)
            else:
                (wins if (r > a) == (b == "high") else losses).append(c)
        lines.append(
            f"- {name}: better than the APF on {', '.join(wins) or 'nothing'}; "
            f"worse on {', '.join(losses) or 'nothing'}; within 5 % on {', '.join(ties) or 'nothing'}."
        )
    return lines


def primary_verdict(task: dict) -> list[str]:
    """Markdown lines: each configuration against the APF on the task's primary paper criterion."""
    primary = task.get("primary")
    if primary is None:
        return []
    cols = METRICS[task["env_id"]]
    title = dict((k, c) for k, c, _ in cols)[primary]
    lines = ["", f"Verdict on the primary criterion ({title}; mean over seeds vs the APF's mean over episodes):", ""]
    apf = task["policies"]["apf"]["metrics"][primary]["mean"]
    for name, p in task["policies"].items():
        if name == "apf":
            continue
        r = p["metrics"][primary]["mean"]
        if apf is None or r is None:
            verdict = f"undefined ({r} vs {apf})"
        else:
            at_least = r <= apf if lower_is_better(task["env_id"], primary) else r >= apf
            verdict = f"{'reaches' if at_least else 'does not reach'} the APF ({r:.2f} vs {apf:.2f})"
        n = len(p["seeds"])
        earned = "" if n >= 3 else f"; not yet earned: {n} seed{'s' if n != 1 else ''} of 3"
        if any(c["still_rising"] for c in p.get("curves", {}).values()):
            earned += "; eval return still rising at the end of the budget"
        lines.append(f"- {name}: {verdict}{earned}.")
    return lines


def steps_to_beat_apf(runs: Path, env_id: str, name: str, apf_return: float) -> list[int | None]:
    """Per seed: the first periodic analytic evaluation whose mean return beats the APF's (env steps)."""
    out = []
    for seed in SEEDS:
        f = run_dir(runs, env_id, name, seed) / "evaluations.npz"
        if not f.exists():
            continue
        with np.load(f) as z:
            better = np.flatnonzero(z["results"].mean(axis=1) > apf_return)
            out.append(int(z["timesteps"][better[0]]) if len(better) else None)
    return out


def cmd_overview(args) -> int:
    """benchmarks/results/rl/README.md: every task's table from summary.json (the README's RL section) and
    the training cost (steps until the analytic evaluation return beats the APF's), also into summary.json."""
    runs = Path(args.runs)
    summary = json.loads((RESULTS / "summary.json").read_text())
    lines = ["# APF vs RL on every task, judged on PyBullet", "", PHYSICS_NOTE, ""]
    cost = [
        "| task | policy | steps/seed | wall/seed (s) | analytic eval return beats the APF's after (per seed) |",
        "|---|---|---|---|---|",
    ]
    for env_id, task in summary["tasks"].items():
        (RESULTS / f"{env_id}.md").write_text(task_markdown(task))  # re-rendered with the current columns
        commit = task.get("evaluated_at_commit", "e536ed5 (an earlier physics)")[:7]
        lines += [f"## {env_id}", "", f"Evaluated at commit {commit}.", "", *task_table(task), ""]
        for name, p in task["policies"].items():
            if name == "apf":
                continue
            if any(run_dir(runs, env_id, name, s).exists() for s in SEEDS):  # else: as the earlier evaluation found
                p["apf_analytic_return"] = apf_return = apf_analytic_return(env_id, name)
                p["steps_to_beat_apf_analytic_return"] = steps_to_beat_apf(runs, env_id, name, apf_return)
            beat = p.get("steps_to_beat_apf_analytic_return", [])
            walls = [w for w in p.get("train_wall_s", []) if w is not None]
            cells = ", ".join("never" if b is None else f"{b / 1e6:.2f}M" for b in beat)
            steps = "/".join(sorted({f"{x / 1e6:.1f}M" for x in p["train_steps"]}))
            cost.append(f"| {env_id} | {name} | {steps} | {np.mean(walls):.0f} | {cells} |")
    lines += ["## Training cost", "", *cost, "", "![training curves](curves.png)"]
    (RESULTS / "summary.json").write_text(json.dumps(summary, indent=2))
    (RESULTS / "README.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


def cmd_evaluate(args) -> int:
    import torch

    torch.set_num_threads(1)
    runs = Path(args.runs)
    RESULTS.mkdir(parents=True, exist_ok=True)
    env_ids = args.only or sorted({e for e, _ in CONFIGS})
    for env_id in env_ids:
        task = evaluate_task(runs, env_id, args.episodes)
        task["kept_models"] = keep_best_models(runs, task)
        merge_task(env_id, task)
        (RESULTS / f"{env_id}.md").write_text(task_markdown(task))
        print(task_markdown(task))
    return 0


def update_summary(update) -> None:
    """Apply ``update`` (summary dict -> None) to summary.json, re-read just before (evaluations of other
    tasks may run in other processes), and write it atomically."""
    from agents.train import atomic_save

    summary_file = RESULTS / "summary.json"
    summary = json.loads(summary_file.read_text()) if summary_file.exists() else {"tasks": {}}
    update(summary)
    atomic_save(lambda tmp: tmp.write_text(json.dumps(summary, indent=2)), summary_file)


def merge_task(env_id: str, task: dict) -> None:
    """Put one single-ball task into summary.json."""

    def update(summary: dict) -> None:
        summary["tasks"][env_id] = task
        summary.update(
            physics="default preset of the -v0 ids (see each task's evaluated_at_commit)",
            eval_seed=EVAL_SEED,
            hyperparams=str(HYPERPARAMS.relative_to(ROOT)),
            machine=f"{platform.machine()}, {os.cpu_count()} cores shared with other jobs",
        )

    update_summary(update)


# -- curves ---------------------------------------------------------------------------------------
@functools.cache
def apf_analytic_return(env_id: str, name: str | None = None, episodes: int = 32, seed: int = 12_345) -> float:
    """The APF's mean episode return on the analytic vector env with the training env's config: the
    YAML's, or configuration ``name``'s (its reward and randomisation), so a curve meets the APF on its own
    reward."""
    import gymnasium as gym

    from agents import hyperparams as hpmod
    from baselines.apf.batched import BatchedAPFPolicy, BatchedCentralAPFPolicy

    kwargs = hpmod.load("ppo", env_id, HYPERPARAMS).get("env_kwargs") or {}
    kwargs = {**kwargs, **OVERRIDES.get((env_id, name), {}).get("env_kwargs", {})}
    env = gym.make_vec(env_id, num_envs=episodes, vectorization_mode="vector_entry_point", **kwargs)
    multi = env.unwrapped.multi
    apf = (BatchedCentralAPFPolicy if multi else BatchedAPFPolicy).from_vector_env(env)
    obs, _ = env.reset(seed=seed)
    total, alive = np.zeros(episodes), np.ones(episodes, bool)
    while alive.any():
        obs, reward, terminated, truncated, _ = env.step(apf.predict(obs)[0])
        total += np.where(alive, reward, 0.0)
        alive &= ~(terminated | truncated)
    env.close()
    return float(total.mean())


def cmd_curves(args) -> int:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    runs = Path(args.runs)
    env_ids = [e for e in sorted({e for e, _ in CONFIGS}) if any((runs / e).glob("*/evaluations.npz"))]
    fig, axes = plt.subplots(
        2, math.ceil(len(env_ids) / 2), figsize=(5 * math.ceil(len(env_ids) / 2), 8), squeeze=False
    )
    for ax, env_id in zip(axes.ravel(), env_ids):
        for name in [n for e, n in CONFIGS if e == env_id]:
            curves = []
            for seed in SEEDS:
                f = run_dir(runs, env_id, name, seed) / "evaluations.npz"
                if f.exists():
                    with np.load(f) as z:
                        curves.append((z["timesteps"], z["results"].mean(axis=1)))
            color = f"C{list(CONFIGS).index((env_id, name)) % 10}"
            for k, (t, r) in enumerate(curves):
                ax.plot(t / 1e6, r, alpha=0.7, color=color, label=name if k == 0 else None)
            if curves:  # the APF on the configuration's own reward and physics
                ax.axhline(apf_analytic_return(env_id, name), color=color, ls="--", lw=1)
        ax.set_title(env_id)
        ax.set_xlabel("env steps (millions)")
        ax.set_ylabel("analytic eval return (32 episodes)")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle(
        "PPO on the analytic backend: periodic deterministic evaluation, one line per seed\n"
        "dashed: the APF on each configuration's reward and physics"
    )
    fig.tight_layout()
    RESULTS.mkdir(parents=True, exist_ok=True)
    fig.savefig(RESULTS / "curves.png", dpi=80)
    print(RESULTS / "curves.png")
    return 0


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="cmd", required=True)
    commands = (("train", cmd_train), ("evaluate", cmd_evaluate), ("curves", cmd_curves), ("overview", cmd_overview))
    for name, fn in commands:
        s = sub.add_parser(name)
        s.add_argument("--runs", default=str(ROOT / "runs" / "rl"), help="parent of <env id>/<name>_s<seed>")
        s.add_argument("--only", nargs="*", help="train: ENV_ID/NAME entries; evaluate: env ids")
        s.set_defaults(func=fn)
        if name == "train":
            s.add_argument("--seeds", type=int, nargs="*", default=list(SEEDS))
            s.add_argument("--steps", type=int, default=None, help="override every configuration's budget")
            s.add_argument("--task-major", action="store_true", help="all seeds of a configuration, then the next")
        if name == "evaluate":
            s.add_argument("--episodes", type=int, default=16)
    args = p.parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
