"""Parameter-shared multi-agent PPO (IPPO, MAPPO) vs the APF on the multi-ball tasks.

  python benchmarks/train_marl.py train [--only ShapeBallMulti-v0/ippo_bump] [--seeds 0 1 2] [--runs runs/marl]
        every configuration x seed below, one after the other, on the batched analytic backend
        (skips finished runs, resumes interrupted ones from their checkpoints); lines in <runs>/train.log
  python benchmarks/train_marl.py evaluate [--episodes 20] [--only ENV_ID ...]
        every finished run (its best_model.zip, chosen on analytic evaluation worlds) and the APF on
        PyBullet, episodes seeded EVAL_SEED + i (never used in training), through the centralised id
        (the evaluation harness, ``gym.make(id)``), then the APF agents and the best configuration's
        best seed through the PettingZoo env (each ball its own agent, proposals composed by the env;
        rows cached in <runs>/eval_cache/ per model hash, so it resumes); merges the tasks into
        benchmarks/results/rl/summary.json (key ``multi_agent``), writes
        benchmarks/results/rl/multi_agent/<env id>.md and keeps each configuration's best seed as
        benchmarks/results/rl/models/<env id>/<name>/model.zip (+ its config.yml)
  python benchmarks/train_marl.py curves   -> benchmarks/results/rl/multi_agent/curves.png

Steps count (world, ball) samples: world steps x balls. Run it niced, one training at a time, torch
with one thread.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import shutil
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).absolute().parents[1]
sys.path.insert(0, str(ROOT))
RESULTS = ROOT / "benchmarks" / "results" / "rl"
OUT = RESULTS / "multi_agent"
EVAL_SEED = 900_000
SEEDS = (0, 1, 2)
sys.path.insert(0, str(ROOT / "benchmarks"))
from train_rl import (  # noqa: E402
    RANDOMIZATION,
    _seed_score,
    curve_summary,
    finished_runs,
    keep_best_models,
    update_summary,
)
from train_rl import lower_is_better as _lower_is_better  # noqa: E402

DR = {"observe_heights": False, "display": {"randomization": RANDOMIZATION}}  # MARLSpec's default config + DR
LAGRANGE = {"target": 0.03, "lr": 20.0, "init": 1.0}
FORMATION_REWARD = {"observe_heights": False, "task_params": {"reward_type": "side_error"}}

# (env id, name) -> MARLSpec fields (the rest: MARLSpec's defaults)
# the residual starts at the APF: a quieter exploration (std 0.37) and a smaller budget
RESIDUAL = dict(action="apf_residual", log_std_init=-1.0, n_timesteps=1_000_000, eval_freq=100_000)
BUMP = dict(action="bump", n_timesteps=3_000_000)
CONFIGS: dict[tuple[str, str], dict] = {
    ("ShapeBallMulti-v0", "ippo_bump"): dict(critic="independent", **BUMP),
    ("ShapeBallMulti-v0", "mappo_bump"): dict(critic="central", **BUMP),
    ("ShapeBallMulti-v0", "ippo_apf_residual"): dict(critic="independent", **RESIDUAL),
    ("ShapeBallMulti-v0", "ippo_apf_residual_dr"): dict(critic="independent", **RESIDUAL, config=DR),
    ("ShapeBallMultiObstacle-v0", "mappo_apf_residual_lagrange"): dict(
        critic="central", **RESIDUAL, lagrangian=LAGRANGE
    ),
    ("ShapeBallFormation-v0", "ippo_apf_residual"): dict(
        critic="independent", **RESIDUAL, reward_mix=1.0, config=FORMATION_REWARD
    ),
    ("ShapeBallFormation-v0", "mappo_bump"): dict(critic="central", **BUMP, reward_mix=1.0, config=FORMATION_REWARD),
    # the formation's own task reward (distance to the formation each step): it pays for reaching it sooner
    ("ShapeBallFormation-v0", "ippo_apf_residual_task"): dict(critic="independent", **RESIDUAL, reward_mix=1.0),
    # each task's winning configuration, trained again under the sysid's uncertain ranges
    ("ShapeBallMultiObstacle-v0", "mappo_apf_residual_lagrange_dr"): dict(
        critic="central", **RESIDUAL, lagrangian=LAGRANGE, config=DR
    ),
    ("ShapeBallFormation-v0", "ippo_apf_residual_task_dr"): dict(
        critic="independent", **RESIDUAL, reward_mix=1.0, config=DR
    ),
}

# the harness's metrics per task (key, column title, better: "low" | "high" | None)
GOAL = [
    ("success", "success", "high"),
    ("time_to_goal", "time to goal (s)", "low"),
    ("settling_error", "settling error (px)", "low"),
]
COMMON = [
    ("min_ball_gap", "min ball gap (px)", "high"),
    ("effort_mean_mm", "effort (mm)", "low"),
    ("balls_lost", "balls lost", "low"),
]
METRICS = {
    "ShapeBallMulti-v0": GOAL + COMMON,
    "ShapeBallMultiObstacle-v0": GOAL
    + [
        ("min_clearance", "clearance (px)", "high"),
        ("clear_1px", ">= 1 px", "high"),
        ("success_clear", "success & >= 1 px", "high"),
    ]
    + COMMON,
    "ShapeBallFormation-v0": [
        ("success", "success", "high"),
        ("time_to_formation", "time to formation (s)", "low"),
        ("side_error", "side error (px)", "low"),
    ]
    + COMMON,
}
PRIMARY = {
    "ShapeBallMulti-v0": "success",
    "ShapeBallMultiObstacle-v0": "success_clear",
    "ShapeBallFormation-v0": "time_to_formation",
}


def run_dir(runs: Path, env_id: str, name: str, seed: int) -> Path:
    return runs / env_id / f"{name}_s{seed}"


def _log(runs: Path, text: str) -> None:
    line = f"{time.strftime('%H:%M:%S')} {text}"
    print(line, flush=True)
    with open(runs / "train.log", "a") as f:
        f.write(line + "\n")


def make_spec(env_id: str, name: str, seed: int, steps: int | None = None, **overrides):
    from agents.marl import MARLSpec

    fields = {**CONFIGS[(env_id, name)], **overrides}
    if steps is not None:
        fields["n_timesteps"] = int(steps)
    return MARLSpec(env_id=env_id, seed=seed, **fields)


def train_one(runs: Path, env_id: str, name: str, seed: int, steps: int | None = None, **overrides) -> dict:
    """Train, resume or skip one run; returns {"steps", "wall_s"} (wall summed over sessions)."""
    from agents.marl import final_steps, train

    spec = make_spec(env_id, name, seed, steps, **overrides)
    out = run_dir(runs, env_id, name, seed)
    wall_file = out / "wall.json"
    wall = json.loads(wall_file.read_text()) if wall_file.exists() else {"wall_s": 0.0}
    if final_steps(out) >= spec.n_timesteps:
        return {"steps": final_steps(out), **wall}
    _log(runs, f"{out}: training {spec.critic} {spec.action} to {spec.n_timesteps} pair steps")
    t = time.perf_counter()
    train(spec, out)
    wall["wall_s"] += time.perf_counter() - t
    wall_file.write_text(json.dumps(wall))
    _log(runs, f"{out}: done in {wall['wall_s']:.0f} s")
    return {"steps": final_steps(out), **wall}


def cmd_train(args) -> int:
    runs = Path(args.runs)
    runs.mkdir(parents=True, exist_ok=True)
    chosen = [c for c in CONFIGS if not args.only] or [tuple(o.split("/", 1)) for o in args.only]  # in the order given
    for seed in args.seeds:
        for env_id, name in chosen:
            train_one(runs, env_id, name, seed, args.steps)
    return 0


# -- evaluate -------------------------------------------------------------------------------------
def pettingzoo_episodes(policy_for, env_id: str, episodes: int, seed: int) -> list[dict]:
    """Episodes on the PyBullet PettingZoo env of ``env_id`` (its task and ball count; ``max_cycles`` the
    id's step limit; a lost ball ends only its agent): ``policy_for(env)`` -> {agent: obs} -> {agent:
    heights}. Per episode: return (sum over steps of the live agents' mean reward), success (every
    ball's success at the end, none lost), balls lost, time to success (s, first step every ball
    succeeds; nan if never), min obstacle clearance (pixel; nan without obstacles)."""
    import gymnasium as gym

    from shapeball_env.envs.parallel import parallel_env

    spec = gym.spec(env_id)
    kw = dict(spec.kwargs)
    env = parallel_env(task=kw["task"], n_balls=kw.get("n_balls"), max_cycles=spec.max_episode_steps)
    policy = policy_for(env)
    dt = float(env.core.cfg.control_period_s)
    rows = []
    for e in range(episodes):
        obs, infos = env.reset(seed=seed + e)
        total, steps, first, clearance = 0.0, 0, math.nan, math.inf
        summary: dict = {}
        while env.agents:
            actions = policy({a: obs[a] for a in env.agents})
            obs, rewards, _, _, infos = env.step(actions)
            steps += 1
            total += float(np.mean(list(rewards.values())))
            summary = next(iter(infos.values()))["episode_summary"]
            if "obstacle_clearance" in summary:
                clearance = min(clearance, float(np.min(summary["obstacle_clearance"])))
            ok = bool(np.all(summary.get("success_per_ball", [False])) and not np.any(summary["balls_lost"]))
            if ok and math.isnan(first):
                first = steps * dt
        lost = int(np.sum(summary["balls_lost"]))
        success = float(bool(np.all(summary.get("success_per_ball", [False]))) and lost == 0)
        rows.append(
            {
                "return": total,
                "success": success,
                "balls_lost": lost,
                "time_to_success": first,
                "min_clearance": clearance if math.isfinite(clearance) else math.nan,
            }
        )
    env.close()
    return rows


def _values(rows: list[dict], key: str) -> np.ndarray:
    if key == "clear_1px":
        return np.array([float(r.get("min_clearance", math.nan) >= 1.0) for r in rows])
    if key == "success_clear":
        return np.array([float(r.get("success", 0.0) > 0 and r.get("min_clearance", math.nan) >= 1.0) for r in rows])
    return np.array([float(r.get(key, math.nan)) for r in rows])


def _mean(v: np.ndarray) -> float | None:
    v = v[np.isfinite(v)]
    return float(v.mean()) if len(v) else None


def _stats(values: list) -> dict:
    v = np.array([x for x in values if x is not None and math.isfinite(x)], float)
    return {
        "mean": float(v.mean()) if len(v) else None,
        "std": float(v.std()) if len(v) else None,
        "per_seed": [None if x is None or not math.isfinite(x) else float(x) for x in values],
    }


def evaluate_task(runs: Path, env_id: str, episodes: int, pettingzoo: bool) -> dict:
    """The APF and every finished run of ``env_id`` on PyBullet: the centralised id through the
    harness (every run's best_model.zip) and, with ``pettingzoo``, the PettingZoo env (the APF agents
    and each configuration's runs)."""
    from agents.marl import final_steps, load_spec
    from agents.plugin import load_run
    from agents.train import zip_timesteps
    from baselines.apf.multi_policy import APFAgents

    policies, groups = finished_runs(runs, env_id, CONFIGS)
    t = time.perf_counter()
    rows_of = {
        p: cached(runs, ("harness", env_id, episodes, spec), lambda spec=spec: _harness_rows(spec, env_id, episodes))
        for p, spec in policies.items()
    }
    wall = time.perf_counter() - t
    keys = [k for k, _, _ in METRICS[env_id]] + ["return"]
    per = {p: {k: _mean(_values(rows_of[p], k)) for k in keys} for p in policies}
    apf_rows = rows_of["apf"]
    task: dict = {
        "env_id": env_id,
        "episodes": episodes,
        "eval_seeds": [EVAL_SEED, EVAL_SEED + episodes - 1],
        "eval_backend": "pybullet (default physics)",
        "eval_wall_s": wall,
        "primary": PRIMARY[env_id],
        "policies": {
            "apf": {
                "train_steps": 0,
                "seeds": [],
                "metrics": {k: {"mean": per["apf"][k], "std": _std(_values(apf_rows, k))} for k in keys},
            }
        },
    }
    pz_keys = ["success", "time_to_success", "balls_lost", "return"] + (
        ["clear_1px", "success_clear"] if env_id == "ShapeBallMultiObstacle-v0" else []
    )
    if pettingzoo:
        rows = cached(
            runs,
            ("pettingzoo", env_id, episodes, "apf"),
            lambda: pettingzoo_episodes(APFAgents.from_env, env_id, episodes, EVAL_SEED),
        )
        task["policies"]["apf"]["pettingzoo"] = {
            k: {"mean": _mean(_values(rows, k)), "std": _std(_values(rows, k))} for k in pz_keys
        }
    for name, members in groups.items():
        spec = load_spec(members[0][1])
        entry = {
            "critic": spec.critic,
            "action": spec.action,
            "reward": _reward_name(spec),
            "randomization": spec.env_config().get("display", {}).get("randomization", {}),
            "train_steps": [final_steps(o) for _, o in members],
            "best_model_steps": [zip_timesteps(o / "best_model.zip") for _, o in members],
            "train_wall_s": [
                json.loads((o / "wall.json").read_text())["wall_s"] if (o / "wall.json").exists() else None
                for _, o in members
            ],
            "seeds": [s for s, _ in members],
            "curves": {str(s): curve_summary(o) for s, o in members},
            "metrics": {k: _stats([per[f"{name}_s{s}"][k] for s, _ in members]) for k in keys},
        }
        task["policies"][name] = entry
    if pettingzoo and groups:  # the best configuration's best seed on the centralised id (its kept model)
        low = lower_is_better(env_id, PRIMARY[env_id])
        name = max(groups, key=lambda n: _config_score(task["policies"][n], PRIMARY[env_id], low))
        entry, members = task["policies"][name], groups[name]
        seed, out = members[max(range(len(members)), key=lambda i: _seed_score(entry, i, PRIMARY[env_id], low))]
        model = str(out / "best_model.zip")
        rows = cached(
            runs,
            ("pettingzoo", env_id, episodes, model),
            lambda: pettingzoo_episodes(lambda env: load_run(model, env), env_id, episodes, EVAL_SEED),
        )
        entry["pettingzoo"] = {k: {"mean": _mean(_values(rows, k)), "std": _std(_values(rows, k))} for k in pz_keys}
        entry["pettingzoo_seed"] = seed
    return task


def _config_score(entry: dict, primary: str, low: bool) -> tuple[float, float]:
    """(primary criterion over seeds, higher better; return) of a configuration's entry; ``low``: the
    criterion is better smaller."""
    v = entry["metrics"][primary]["mean"]
    v = (-v if low else v) if v is not None else -math.inf
    return v, entry["metrics"]["return"]["mean"] or -math.inf


def _harness_rows(policy: str, env_id: str, episodes: int) -> list[dict]:
    """One policy's episode rows from the evaluation harness on the PyBullet env (seeds EVAL_SEED + i)."""
    from shapeball_env.evaluation import evaluate

    result = evaluate({"p": policy}, env_id, episodes=episodes, seed=EVAL_SEED, progress=False)
    return [{k: v for k, v in r.items() if k != "policy"} for r in result.rows]


def cached(runs: Path, key: tuple, compute) -> list[dict]:
    """Episode rows of one policy, cached in <runs>/eval_cache/ by the key and, for a model file, its
    SHA-256 (so a retrained model is judged again); the evaluation is resumable policy by policy."""
    import hashlib

    kind, env_id, episodes, policy = key
    digest = hashlib.sha256(Path(policy).read_bytes()).hexdigest()[:16] if Path(policy).is_file() else policy
    f = runs / "eval_cache" / f"{kind}_{env_id}_{episodes}_{digest}.json"
    if f.exists():
        return json.loads(f.read_text())
    rows = compute()
    f.parent.mkdir(parents=True, exist_ok=True)
    f.write_text(json.dumps(rows, default=float))
    return rows


def _reward_name(spec) -> str:
    params = spec.env_config().get("task_params", {})
    parts = [f"task reward ({params.get('reward_type', 'default')})"]
    if spec.lagrangian:
        parts.append(f"clearance constraint, learned multiplier (target {spec.lagrangian.get('target')})")
    if spec.reward_mix:
        parts.append(f"reward_mix {spec.reward_mix:g}")
    return ", ".join(parts)


def _std(v: np.ndarray) -> float | None:
    v = v[np.isfinite(v)]
    return float(v.std()) if len(v) else None


def lower_is_better(env_id: str, key: str) -> bool:
    """Whether a smaller ``key`` is better on ``env_id`` (this file's METRICS)."""
    return _lower_is_better(env_id, key, METRICS)


def keep_best(runs: Path, task: dict) -> list[str]:
    """Copy each configuration's best seed (by the primary criterion, then return, on the PyBullet
    episodes) into benchmarks/results/rl/models/<env id>/<name>/ (model.zip + config.yml)."""

    def copy_config(src: Path, dst: Path) -> None:
        shutil.copy(src / "config.yml", dst / "config.yml")

    return keep_best_models(runs, task, lower_is_better(task["env_id"], task["primary"]), copy_config)


def _fmt(m: dict | None, nd: int = 2) -> str:
    if m is None or m.get("mean") is None:
        return "n/a"
    cell = f"{m['mean']:.{nd}f} +- {m['std']:.{nd}f}"
    defined = [v for v in m.get("per_seed", []) if v is not None]
    if "per_seed" in m and len(defined) < len(m["per_seed"]):
        cell += f" ({len(defined)}/{len(m['per_seed'])} seeds)"
    return cell


def task_table(task: dict) -> list[str]:
    cols = METRICS[task["env_id"]]
    lines = [
        "| policy | reward | train steps/seed | seeds | "
        + " | ".join(c for _, c, _ in cols)
        + " | return | still rising |",
        "|---|---|---|---|" + "---|" * (len(cols) + 2),
    ]
    for name, p in task["policies"].items():
        steps = "/".join(sorted({f"{s / 1e6:.1f}M" for s in p["train_steps"]})) if p["train_steps"] else "-"
        rising = ", ".join("yes" if c["still_rising"] else "no" for c in p.get("curves", {}).values()) or "-"
        cells = [_fmt(p["metrics"][k]) for k, _, _ in cols] + [_fmt(p["metrics"]["return"], 1)]
        label = "APF" if name == "apf" else name
        lines.append(
            f"| {label} | {p.get('reward', 'task reward')} | {steps} | {len(p['seeds']) or '-'} | "
            + " | ".join(cells)
            + f" | {rising} |"
        )
    lines += [
        "",
        "On the PettingZoo env (each ball its own agent; a lost ball ends only its agent; the APF agents and "
        "the best configuration's best seed on the centralised id; +- over episodes):",
        "",
    ]
    pz_cols = [k for k in next((p["pettingzoo"] for p in task["policies"].values() if "pettingzoo" in p), {})]
    if pz_cols:
        lines += ["| policy | " + " | ".join(pz_cols) + " |", "|---|" + "---|" * len(pz_cols)]
        for name, p in task["policies"].items():
            if "pettingzoo" in p:
                lines.append(
                    f"| {'APF' if name == 'apf' else name} | "
                    + " | ".join(_fmt(p["pettingzoo"][k]) for k in pz_cols)
                    + " |"
                )
    apf = task["policies"]["apf"]["metrics"]
    primary = task["primary"]
    title = dict((k, c) for k, c, _ in cols)[primary]
    lines += ["", f"Verdict on the primary criterion ({title}; mean over seeds vs the APF's mean over episodes):", ""]
    for name, p in task["policies"].items():
        if name == "apf":
            continue
        a, r = apf[primary]["mean"], p["metrics"][primary]["mean"]
        if a is None or r is None:
            verdict = "undefined (n/a)"
        else:
            at_least = r <= a if lower_is_better(task["env_id"], primary) else r >= a
            verdict = f"{'reaches' if at_least else 'does not reach'} the APF ({r:.2f} vs {a:.2f})"
        n = len(p["seeds"])
        earned = "" if n >= 3 else f"; not yet earned: {n} seed{'s' if n != 1 else ''} of 3"
        rising = [c["still_rising"] for c in p.get("curves", {}).values()]
        if any(rising):
            earned += "; eval return still rising at the end of the budget"
        lines.append(f"- {name}: {verdict}{earned}.")
    return lines


def task_markdown(task: dict) -> str:
    env_id = task["env_id"]
    return "\n".join(
        [
            f"# {env_id}: parameter-shared multi-agent PPO vs the APF, judged on PyBullet",
            "",
            f"{task['episodes']} episodes on the PyBullet env (default physics), seeds {task['eval_seeds'][0]}.."
            f"{task['eval_seeds'][1]}, the same for every policy and never used in training; the centralised id "
            "through the evaluation harness, then the PettingZoo env. RL: mean +- std over training seeds of each "
            "seed's mean over the episodes (its best_model.zip, chosen on analytic evaluation worlds); APF: +- over "
            "episodes. Steps count (world, ball) samples. `still rising`: per seed, whether the analytic "
            "evaluation return still rose in the last quarter of the budget.",
            "",
            *task_table(task),
            "",
        ]
    )


def _merge(env_id: str, task: dict) -> None:
    """Put one task into summary.json's ``multi_agent`` section."""

    def update(summary: dict) -> None:
        section = summary.setdefault("multi_agent", {"tasks": {}})
        section["tasks"][env_id] = task
        section.update(
            eval_seed=EVAL_SEED,
            trainer="agents.marl (SB3 PPO over (world, ball) pairs of the analytic MultiBallVectorEnv)",
            machine=f"{platform.machine()}, {os.cpu_count()} cores shared with other jobs",
        )

    update_summary(update)


def cmd_evaluate(args) -> int:
    import torch

    torch.set_num_threads(1)
    runs = Path(args.runs)
    OUT.mkdir(parents=True, exist_ok=True)
    for env_id in args.only or sorted({e for e, _ in CONFIGS}):
        task = evaluate_task(runs, env_id, args.episodes, not args.no_pettingzoo)
        keep_best(runs, task)
        _merge(env_id, task)
        (OUT / f"{env_id}.md").write_text(task_markdown(task))
        print(task_markdown(task), flush=True)
    return 0


def cmd_curves(args) -> int:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from agents.marl import evaluate_analytic

    runs = Path(args.runs)
    env_ids = sorted({e for e, _ in CONFIGS})
    fig, axes = plt.subplots(1, len(env_ids), figsize=(6 * len(env_ids), 4.5))
    for ax, env_id in zip(np.atleast_1d(axes), env_ids):
        apf_done: dict[str, float] = {}
        for k, name in enumerate(n for e, n in CONFIGS if e == env_id):
            curves = [run_dir(runs, env_id, name, s) / "evaluations.npz" for s in SEEDS]
            curves = [f for f in curves if f.exists()]
            for j, f in enumerate(curves):
                with np.load(f) as z:
                    label = name if j == 0 else None
                    ax.plot(z["timesteps"] / 1e6, z["results"].mean(axis=1), color=f"C{k}", alpha=0.7, label=label)
            if not curves:
                continue
            spec = make_spec(env_id, name, 0)  # the APF on the same worlds, reward and randomisation as the run
            key = json.dumps(spec.env_config(), sort_keys=True)
            if key not in apf_done:
                apf_done[key] = evaluate_analytic(None, spec, 32, 10_000 * 1_000_003, apf=True)["returns"].mean()
                ax.axhline(apf_done[key], color=f"C{k}", ls="--", label=f"APF ({name}'s worlds and reward)")
        ax.set_title(env_id)
        ax.set_xlabel("(world, ball) samples (millions)")
        ax.set_ylabel("analytic eval return (32 worlds)")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7)
    fig.tight_layout()
    OUT.mkdir(parents=True, exist_ok=True)
    fig.savefig(OUT / "curves.png", dpi=70)
    print(OUT / "curves.png")
    return 0


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="cmd", required=True)
    for name, fn in (("train", cmd_train), ("evaluate", cmd_evaluate), ("curves", cmd_curves)):
        s = sub.add_parser(name)
        s.add_argument("--runs", default=str(ROOT / "runs" / "marl"), help="parent of <env id>/<name>_s<seed>")
        s.add_argument("--only", nargs="*", help="train: ENV_ID/NAME entries; evaluate: env ids")
        s.set_defaults(func=fn)
        if name == "train":
            s.add_argument("--seeds", type=int, nargs="*", default=list(SEEDS))
            s.add_argument("--steps", type=int, default=None, help="override every configuration's budget")
        if name == "evaluate":
            s.add_argument("--episodes", type=int, default=20)
            s.add_argument("--no-pettingzoo", action="store_true", help="the centralised ids only")
    args = p.parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
