"""The cost of the analytic ball's flight (``AnalyticConfig.flight``): a vector env's step with it on and off.

``ShapeBall-v2`` on the analytic backend, 256 worlds, the fused numba step on one thread, the two envs
stepped in turn (6 rounds of 100 steps, the first left out as warm-up; the median per step). Two command
streams: "random" (every actuator uniform in 0-20 mm each step, so the skin drops under the balls and they
fly often) and "smooth" (a 15 mm Gaussian bump circling the centre, as an APF raises, where they stay on
the skin). The machine may be shared: the ratio is the figure.

    python benchmarks/bench_flight.py       # writes benchmarks/results/flight_cost.json and .md
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

import shapeball_env  # noqa: F401  (registers the ids)

RESULTS = Path(__file__).parent / "results"
WORLDS, STEPS, ROUNDS = 256, 100, 6


def commands() -> dict[str, np.ndarray]:
    """(STEPS, WORLDS, 10, 10) mm per stream."""
    rng = np.random.default_rng(0)
    x, y = np.meshgrid(np.arange(10) + 0.5, np.arange(10) + 0.5, indexing="ij")
    smooth = [
        15.0 * np.exp(-((x - 5 - 2 * np.cos(0.3 * k)) ** 2 + (y - 5 - 2 * np.sin(0.3 * k)) ** 2) / 2)
        for k in range(STEPS)
    ]
    return {
        "random": rng.uniform(0.0, 20.0, (STEPS, WORLDS, 10, 10)).astype(np.float32),
        "smooth": np.broadcast_to(np.array(smooth)[:, None], (STEPS, WORLDS, 10, 10)).astype(np.float32),
    }


def main() -> int:
    envs = {
        flight: gym.make_vec(
            "ShapeBall-v2",
            num_envs=WORLDS,
            vectorization_mode="vector_entry_point",
            config={"backend": "analytic", "analytic": {"flight": flight}},
        )
        for flight in (True, False)
    }
    rows = []
    for name, stream in commands().items():
        times: dict[bool, list[float]] = {True: [], False: []}
        for k in range(ROUNDS):
            for flight, env in envs.items():
                env.reset(seed=0)
                t0 = time.perf_counter()
                for action in stream:
                    env.step(action)
                if k:
                    times[flight].append((time.perf_counter() - t0) / STEPS)
        on, off = float(np.median(times[True])), float(np.median(times[False]))
        rows.append({"commands": name, "flight_ms": 1e3 * on, "no_flight_ms": 1e3 * off, "ratio": on / off})
        print(rows[-1], flush=True)
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "flight_cost.json").write_text(json.dumps({"worlds": WORLDS, "rows": rows}, indent=1))
    md = [
        "# The cost of the analytic ball's flight",
        "",
        f"`python benchmarks/bench_flight.py`. `ShapeBall-v2`, analytic backend, {WORLDS} worlds, fused numba "
        "step on one thread; median time per step (shared machine: the ratio is the figure).",
        "",
        "| commands | flight (ms/step) | no flight (ms/step) | ratio |",
        "|---|---|---|---|",
        *(f"| {r['commands']} | {r['flight_ms']:.2f} | {r['no_flight_ms']:.2f} | {r['ratio']:.3f} |" for r in rows),
    ]
    (RESULTS / "flight_cost.md").write_text("\n".join(md) + "\n")
    print("\n".join(md))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
