"""Time per APF decision (Algorithm 1) for 1 and 10 balls, against an env step in the same run.

    python benchmarks/bench_apf.py [--repeats 5000]

Writes benchmarks/results/apf_decision.json and apf_decision.md.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

import shapeball_env  # noqa: F401
from baselines.apf import APFController, APFPolicy, Geometry, kpf

RESULTS = Path(__file__).parent / "results"


def per_call(fn, repeats: int) -> float:
    for _ in range(min(200, repeats)):
        fn()
    best = float("inf")
    for _ in range(5):  # best of 5 blocks: the machine is shared and noisy
        t0 = time.perf_counter()
        for _ in range(repeats // 5):
            fn()
        best = min(best, (time.perf_counter() - t0) / (repeats // 5))
    return best


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=5000, help="calls per measurement (at least 5: five rounds)")
    args = ap.parse_args()
    if args.repeats < 5:
        ap.error(f"--repeats must be at least 5 (the best of five rounds of repeats / 5 calls), got {args.repeats}")
    rng = np.random.default_rng(0)
    ctrl = APFController(Geometry())
    rows = []
    for n in (1, 10):
        pos = rng.uniform(1, 9, (n, 2))
        vel = rng.normal(0, 2, (n, 2))
        goals = rng.uniform(1, 9, (n, 2))

        def decide(pos=pos, vel=vel, goals=goals, n=n):  # one ball: the attractor (Eq. 5); several: Eq. 19-21
            desired = kpf.attractor(pos, goals, 1.5) if n == 1 else kpf.multi_agent(pos, goals, pos, 1.5, 100.0, 0.25)
            return ctrl.surface(pos, vel, desired)

        kpf_eq = "Eq. 5" if n == 1 else "Eq. 19-21"
        rows.append({"what": f"KPF ({kpf_eq}) + PPF for {n} ball(s)", "us": per_call(decide, args.repeats) * 1e6})
    env = gym.make("ShapeBall-v2", config={"display": {"rim": True}}, max_episode_steps=10**9)
    policy = APFPolicy.from_env(env)
    obs, _ = env.reset(seed=0)
    rows.append(
        {
            "what": "APFPolicy.predict, 1 ball (observation in, action out)",
            "us": per_call(lambda: policy.predict(obs), args.repeats) * 1e6,
        }
    )
    action = policy.predict(obs)[0]
    step_us = per_call(lambda: env.step(action), 300) * 1e6
    env.close()
    for r in rows:
        r["fraction_of_env_step"] = r["us"] / step_us
        print(f"{r['what']:60s} {r['us']:8.1f} us  ({r['fraction_of_env_step']:.3f} of an env step)")
    print(f"{'env step (baseline, default preset)':60s} {step_us:8.1f} us")
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "apf_decision.json").write_text(json.dumps({"rows": rows, "env_step_us": step_us}, indent=2))
    md = ["| decision | time per call (us) | fraction of one env step |", "|---|---|---|"]
    md += [f"| {r['what']} | {r['us']:.1f} | {r['fraction_of_env_step']:.3f} |" for r in rows]
    md.append(f"| env step (default preset), baseline | {step_us:.1f} | 1 |")
    (RESULTS / "apf_decision.md").write_text("\n".join(md) + "\n")


if __name__ == "__main__":
    main()
