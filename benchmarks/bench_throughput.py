"""Env throughput per fidelity preset against the raw PyBullet floor, and each preset's accuracy.

Floor: the part of a control step no env can avoid, heightfield replacement (with the contact refresh a
moving skin needs) + the physics substeps,
timed on a display over the same surfaces in the same run. Also: a 2-env Gymnasium vector env (sync and async), and
each preset's physics accuracy (ball on a 1 degree slope vs (3/5) g sin(theta); moving-skin accuracy:
bench_fidelity.py).

    python benchmarks/bench_throughput.py [--steps 1000]

Writes benchmarks/results/throughput.json and throughput.md.
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import pybullet as p

import shapeball_env  # noqa: F401
from shapeball_env.config import NO_DISSIPATION, PRESETS, display_config
from shapeball_env.display import BallSpec
from shapeball_env.sim.sim_display import SimDisplay

RESULTS = Path(__file__).parent / "results"


def bump_actions(n: int, seed: int = 0) -> list[np.ndarray]:
    """A wandering Gaussian bump (mm), so the ball keeps rolling as under a controller."""
    rng = np.random.default_rng(seed)
    cx = np.arange(10) + 0.5
    out = []
    for k in range(n):
        c = 5 + 3 * np.array([math.cos(k / 20), math.sin(k / 17)]) + rng.normal(0, 0.1, 2)
        out.append((8.0 * np.exp(-((cx[:, None] - c[0]) ** 2 + (cx[None, :] - c[1]) ** 2) / 1.125)).astype(np.float32))
    return out


def time_steps(env, actions) -> float:
    """Seconds per ``env.step`` (single or vector env) over ``actions``, after 20 warm-up steps."""
    env.reset(seed=0)
    for a in actions[:20]:
        env.step(a)
    t0 = time.perf_counter()
    for a in actions:
        env.step(a)
    dt = (time.perf_counter() - t0) / len(actions)
    env.close()
    return dt


def make_env(preset: str = "default"):
    return gym.make("ShapeBall-v2", config={"preset": preset, "display": {"rim": True}}, max_episode_steps=10**9)


def time_floor(preset: str, actions) -> float:
    """Heightfield replacement (with its contact refresh) + substeps alone, over the same surfaces as the
    env run (the skin set straight to each action, so the ball rolls over similar shapes)."""
    d = SimDisplay(display_config(preset, rim=True), [BallSpec()])
    d.reset(np.array([[5.0, 5.0]]), seed=0)
    cid, substeps = d.client_id, d.config.substeps
    updates = d.config.skin_updates_per_step
    t0 = time.perf_counter()
    for a in actions:
        for _ in range(updates):
            d.set_actual_heights_mm(a)
            for _ in range(substeps // updates):
                p.stepSimulation(physicsClientId=cid)
    dt = (time.perf_counter() - t0) / len(actions)
    d.close()
    return dt


def time_vector(actions, mode: str) -> float:
    cls = gym.vector.SyncVectorEnv if mode == "sync" else gym.vector.AsyncVectorEnv
    return time_steps(cls([make_env] * 2), [np.stack([a, a]) for a in actions])


def slope_accuracy(preset: str) -> float:
    """Fitted / expected acceleration of a ball on a 1 degree slope (no dissipation, no lag)."""
    d = SimDisplay(display_config(preset, dissipation=NO_DISSIPATION, actuator_tau_s=0.0), [BallSpec()])
    d.reset(np.array([[7.5, 5.0]]), seed=0)
    d.set_actual_heights_mm(np.repeat((math.tan(math.radians(1.0)) * np.arange(10) * 60.0)[:, None], 10, axis=1))
    ts, xs = [], []
    for _ in range(45):
        s = d.advance()
        ts.append(s.timestamp), xs.append(s.positions[0, 0] * 0.06)
    d.close()
    ts, xs = np.array(ts[5:]), np.array(xs[5:])
    a = np.linalg.lstsq(np.stack([np.ones_like(ts), ts, 0.5 * ts**2], 1), xs, rcond=None)[0][2]
    return float(a / (-(3 / 5) * 9.81 * math.sin(math.radians(1.0))))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=1000)
    args = ap.parse_args()
    actions = bump_actions(args.steps)
    rows = []
    for preset in PRESETS:
        env_s = time_steps(make_env(preset), actions)
        floor_s = time_floor(preset, actions)
        cfg = display_config(preset)
        rows.append(
            {
                "preset": preset,
                "skin_vertices": "x".join(str(n * cfg.skin_vertices_per_pixel + 1) for n in cfg.shape),
                "physics_hz": cfg.physics_hz,
                "skin_updates_per_step": cfg.skin_updates_per_step,
                "env_ms_per_step": env_s * 1e3,
                "floor_ms_per_step": floor_s * 1e3,
                "env_over_floor": env_s / floor_s,
                "env_steps_per_s": 1 / env_s,
                "x_real_time": cfg.control_period_s / env_s,
                "slope_accel_ratio": slope_accuracy(preset),
            }
        )
        print(
            f"{preset:8s} env {env_s * 1e3:.3f} ms/step, floor {floor_s * 1e3:.3f} ms, ratio {env_s / floor_s:.3f}, "
            f"{cfg.control_period_s / env_s:.0f}x real time, slope accel ratio {rows[-1]['slope_accel_ratio']:.4f}"
        )
    single = rows[1]["env_ms_per_step"] / 1e3
    vec = {mode: time_vector(actions[: args.steps // 2], mode) for mode in ("sync", "async")}
    vector_rows = [
        {"mode": m, "ms_per_vector_step": t * 1e3, "env_steps_per_s": 2 / t, "speedup_vs_single": (2 / t) * single}
        for m, t in vec.items()
    ]
    for r in vector_rows:
        print(f"2-env {r['mode']:5s}: {r['env_steps_per_s']:.0f} env steps/s ({r['speedup_vs_single']:.2f}x one env)")
    out = {
        "machine": f"{platform.processor() or platform.machine()}, {__import__('os').cpu_count()} cores",
        "steps": args.steps,
        "presets": rows,
        "vector_2_envs": vector_rows,
    }
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "throughput.json").write_text(json.dumps(out, indent=2))
    lines = [
        "| preset | skin | physics Hz | env ms/step | floor ms/step | env / floor | steps/s | x real time "
        "| slope accel / (3/5) g sin |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['preset']} | {r['skin_vertices']} | {r['physics_hz']:.0f} | {r['env_ms_per_step']:.3f} "
            f"| {r['floor_ms_per_step']:.3f} | {r['env_over_floor']:.3f} | {r['env_steps_per_s']:.0f} "
            f"| {r['x_real_time']:.0f} | {r['slope_accel_ratio']:.4f} |"
        )
    lines += ["", "| 2-env vector env | env steps/s | vs one env |", "|---|---|---|"]
    lines += [f"| {r['mode']} | {r['env_steps_per_s']:.0f} | {r['speedup_vs_single']:.2f}x |" for r in vector_rows]
    (RESULTS / "throughput.md").write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
