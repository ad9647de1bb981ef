"""Steps/s of the multi-ball envs with 1, 2, 3 and 5 balls, against the single-ball env measured in
the same run; and the formation closed loop (Table II APF) over seeded trials.

Each env runs the APF (position task, Table I) so the balls move as in use; only ``step`` is timed
(policy and resets are not). Configurations are interleaved over ``--rounds`` rounds and the median
round is reported, so that load from other processes hits them alike. Writes
``benchmarks/results/multi_ball_steps.json`` and ``.md``.

    nice python benchmarks/bench_multi_ball.py [--steps 1000] [--rounds 3] [--trials 7]
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import pybullet

import shapeball_env  # noqa: F401
from baselines.apf import APFPolicy
from baselines.apf.multi_policy import APFAgents, CentralAPFPolicy
from shapeball_env.envs.multi_ball import MultiBallEnv
from shapeball_env.envs.parallel import parallel_env
from shapeball_env.tasks.formation import FORMATION_SIDE_PX, PAPER_AREA_PX2, PAPER_SIDE_PX

RESULTS = Path(__file__).resolve().parent / "results"
BALLS = (1, 2, 3, 5)


def _time_gym(env, policy, steps: int, seed: int) -> float:
    obs, _ = env.reset(seed=seed)
    spent = 0.0
    for _ in range(steps):
        action = policy(obs)
        t0 = time.perf_counter()
        obs, _, terminated, truncated, _ = env.step(action)
        spent += time.perf_counter() - t0
        if terminated or truncated:
            obs, _ = env.reset()
    return steps / spent


def _time_parallel(env, policy, steps: int, seed: int) -> float:
    obs, _ = env.reset(seed=seed)
    spent = 0.0
    for _ in range(steps):
        actions = policy({a: obs[a] for a in env.agents})  # step also returns finished agents' last obs
        t0 = time.perf_counter()
        obs, *_ = env.step(actions)
        spent += time.perf_counter() - t0
        if not env.agents:
            obs, _ = env.reset()
    return steps / spent


def throughput(steps: int, rounds: int, preset: str) -> dict:
    config = {"preset": preset}
    single = gym.make("ShapeBall-v2", config=config)
    runs = {"single_ball_env": (single, APFPolicy.from_env(single), _time_gym)}
    for n in BALLS:
        g = gym.make("ShapeBallMulti-v2", n_balls=n, config=config)
        runs[f"multi_ball_env_{n}"] = (g, CentralAPFPolicy.from_env(g), _time_gym)
        p = parallel_env(task="position", n_balls=n, config=config)
        runs[f"parallel_env_{n}"] = (p, APFAgents.from_env(p), _time_parallel)
    rates: dict[str, list[float]] = {k: [] for k in runs}
    for r in range(rounds):
        for name, (env, policy, timer) in runs.items():
            rates[name].append(timer(env, policy, steps, seed=r))
    for env, _, _ in runs.values():
        env.close()
    base = float(np.median(rates["single_ball_env"]))
    return {
        name: {"steps_per_s": float(np.median(v)), "rounds": v, "ratio_to_single_ball": float(np.median(v)) / base}
        for name, v in rates.items()
    }


def formation_trials(trials: int, seconds: float = 10.0, window_s: float = 5.0) -> dict:
    """Seeded trials from three corners: mean side and area over the last ``window_s``, time to first
    reach all sides within 0.5 pixel of the target."""
    env = MultiBallEnv("formation")
    policy = CentralAPFPolicy.from_env(env)
    out = []
    for seed in range(trials):
        obs, _ = env.reset(seed=seed)
        sides, areas, formed_at, lost = [], [], None, False
        for k in range(int(seconds * 26)):
            obs, _, terminated, _, info = env.step(policy(obs))
            sides.append(info["side_lengths"])
            areas.append(info["triangle_area"])
            if formed_at is None and info["side_error"] < 0.5:
                formed_at = (k + 1) / 26
            if terminated:
                lost = True
                break
        w = int(window_s * 26)
        last = np.array(sides[-w:])
        out.append(
            {
                "seed": seed,
                "lost": lost,
                "formed_at_s": formed_at,
                "mean_side_px": float(last.mean()),
                "side_std_px": float(last.std()),
                "mean_area_px2": float(np.mean(areas[-w:])),
                "irregularity": float(np.mean((last.max(1) - last.min(1)) / last.mean(1))),
            }
        )
    env.close()
    return {
        "field_side_px": FORMATION_SIDE_PX,
        "field_area_px2": float(np.sqrt(3) / 4 * FORMATION_SIDE_PX**2),
        "paper_side_px": PAPER_SIDE_PX,
        "paper_area_px2": PAPER_AREA_PX2,
        "seconds": seconds,
        "window_s": window_s,
        "trials": out,
    }


def write(result: dict) -> None:
    RESULTS.mkdir(parents=True, exist_ok=True)
    (RESULTS / "multi_ball_steps.json").write_text(json.dumps(result, indent=2))
    t, f = result["throughput"], result["formation"]
    lines = [
        f"# Multi-ball env throughput ({result['date']}, preset {result['preset']!r}, {result['steps']} steps x "
        f"{result['rounds']} rounds, median round)",
        "",
        f"Machine: {result['machine']}",
        "",
        "| env | balls | steps/s | x single-ball env |",
        "|---|---|---|---|",
        f"| single-ball ShapeBall-v2 (baseline) | 1 | {t['single_ball_env']['steps_per_s']:.0f} | 1.00 |",
    ]
    for kind, label in (("multi_ball_env", "MultiBallEnv (centralised)"), ("parallel_env", "PettingZoo parallel")):
        for n in BALLS:
            r = t[f"{kind}_{n}"]
            lines.append(f"| {label} | {n} | {r['steps_per_s']:.0f} | {r['ratio_to_single_ball']:.2f} |")
    lines += [
        "",
        "Only `step` is timed (APF policy and resets excluded). 26 steps = 1 s of display time.",
        "",
        f"# Formation, Table II APF, three corners, {len(f['trials'])} seeded trials "
        f"({f['seconds']:.0f} s, last {f['window_s']:.0f} s averaged)",
        "",
        f"Field equilibrium (Eq. 25 closed form): side {f['field_side_px']:.3f} px, "
        f"area {f['field_area_px2']:.2f} px^2; "
        f"paper: side {f['paper_side_px']} px, area {f['paper_area_px2']} px^2.",
        "",
        "| seed | lost | first formed (s, all sides within 0.5 px) | mean side (px) | side std (px) | mean area (px^2) "
        "| irregularity |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in f["trials"]:
        formed = "-" if r["formed_at_s"] is None else f"{r['formed_at_s']:.2f}"
        lines.append(
            f"| {r['seed']} | {r['lost']} | {formed} | {r['mean_side_px']:.3f} | {r['side_std_px']:.3f} | "
            f"{r['mean_area_px2']:.2f} | {r['irregularity']:.3f} |"
        )
    sides = [r["mean_side_px"] for r in f["trials"]]
    early = sum(r["formed_at_s"] is not None and r["formed_at_s"] <= 2.5 for r in f["trials"])
    lines += [
        "",
        f"Mean side over trials {np.mean(sides):.3f} px (min {np.min(sides):.3f}, max {np.max(sides):.3f}); "
        f"formed within 2.5 s (the paper's figure) in {early} of {len(f['trials'])} trials. "
        "Irregularity = (max side - min side) / mean side, averaged over the window. The triangle breathes: "
        "side std is the spread over time of all three sides in the window.",
    ]
    (RESULTS / "multi_ball_steps.md").write_text("\n".join(lines) + "\n")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=1000)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--trials", type=int, default=7)
    ap.add_argument("--preset", default="default")
    a = ap.parse_args()
    result = {
        "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
        "preset": a.preset,
        "steps": a.steps,
        "rounds": a.rounds,
        "machine": f"{platform.processor() or platform.machine()}, Python {platform.python_version()}, "
        f"pybullet API {pybullet.getAPIVersion()}",
        "throughput": throughput(a.steps, a.rounds, a.preset),
        "formation": formation_trials(a.trials),
    }
    write(result)
    print((RESULTS / "multi_ball_steps.md").read_text())


if __name__ == "__main__":
    main()
