"""Cold-cache compile cost of the analytic backend's compiled step (numba), per variant.

Each variant runs in a fresh process with an empty ``NUMBA_CACHE_DIR``, as on a fresh install or a CI
run: ``serial`` (the serial twin ``fused.transition_serial``: a vector env of 4 worlds, as every batch
under ``kernel_numba.PARALLEL_MIN_WORLDS`` and the single envs) and ``parallel`` (``fused.transition``,
64 worlds). Reported in seconds of this process's CPU time (the machine may be shared: wall time
would count other jobs): the first ``step`` (the compile), the second (a cached call), and each
compiled function's own compile time (its callees' excluded), with numba's pass times (wall s) of
the top-level kernel.

    python benchmarks/bench_compile.py [--variants serial parallel]

Writes benchmarks/results/compile.json and compile.md.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
from pathlib import Path

RESULTS = Path(__file__).parent / "results"
WORLDS = {"serial": 4, "parallel": 64}


def measure(n_worlds: int) -> dict:
    """In this process (cache assumed empty): CPU s of the first and second step of an ``n_worlds`` vector
    env, each function's own compile CPU s and the kernel's pass times (wall s)."""
    import time
    from collections import Counter

    import numpy as np
    from numba.core import event

    from shapeball_env.analytic import fused
    from shapeball_env.envs.vector import ShapeBallVectorEnv

    stack: list[list] = []
    own: Counter = Counter()

    class Timer(event.Listener):
        def on_start(self, ev):
            stack.append([time.process_time(), 0.0])

        def on_end(self, ev):
            t0, children = stack.pop()
            spent = time.process_time() - t0
            own[ev.data["dispatcher"].py_func.__qualname__] += spent - children
            if stack:
                stack[-1][1] += spent

    event.register("numba:compile", Timer())
    env = ShapeBallVectorEnv(n_worlds, "position")
    env.reset(seed=0)
    actions = np.full((n_worlds, 10, 10), 5.0, np.float32)
    steps = []
    for _ in range(2):
        t0 = time.process_time()
        env.step(actions)
        steps.append(time.process_time() - t0)
    env.close()
    kernel = fused.transition if n_worlds >= fused.PARALLEL_MIN_WORLDS else fused.transition_serial
    passes: Counter = Counter()
    for cres in kernel.overloads.values():
        for pipeline in cres.metadata.get("pipeline_times", {}).values():
            for name, t in pipeline.items():
                passes[name.split("_", 1)[1]] += t.run
    return {
        "first_step_cpu_s": steps[0],
        "second_step_cpu_s": steps[1],
        "own_compile_cpu_s": dict(own.most_common()),
        "kernel_pass_wall_s": {k: round(v, 2) for k, v in passes.most_common(8)},
    }


def run_variant(variant: str) -> dict:
    """``measure`` in a fresh process on an empty cache."""
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "NUMBA_CACHE_DIR": cache}
        code = f"import json, bench_compile; print(json.dumps(bench_compile.measure({WORLDS[variant]})))"
        out = subprocess.run(
            [sys.executable, "-c", code], cwd=Path(__file__).parent, env=env, capture_output=True, text=True, check=True
        )
    return json.loads(out.stdout.strip().splitlines()[-1])


def markdown(r: dict) -> str:
    lines = [
        "# Cold-cache compile of the compiled step",
        "",
        f"{r['machine']}; load average at the start {r['load_average_start'][0]:.1f}. CPU seconds of this process "
        "(an empty numba cache in each run).",
        "",
        "| variant | first step (compile), CPU s | second step, CPU s | largest own compile, CPU s | "
        "kernel's longest passes, wall s |",
        "|---|---|---|---|---|",
    ]
    for variant, v in r["variants"].items():
        top = ", ".join(f"{k} {s:.1f}" for k, s in list(v["own_compile_cpu_s"].items())[:3])
        passes = ", ".join(f"{k} {s:.1f}" for k, s in list(v["kernel_pass_wall_s"].items())[:3])
        lines.append(f"| {variant} | {v['first_step_cpu_s']:.1f} | {v['second_step_cpu_s']:.4f} | {top} | {passes} |")
    return "\n".join(lines) + "\n"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--variants", nargs="+", choices=list(WORLDS), default=list(WORLDS), help="kernels to compile")
    args = ap.parse_args(argv)
    results = {
        "machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, shared with other jobs",
        "load_average_start": os.getloadavg(),
        "variants": {v: run_variant(v) for v in args.variants},
    }
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "compile.json").write_text(json.dumps(results, indent=2))
    (RESULTS / "compile.md").write_text(markdown(results))
    print(markdown(results))


if __name__ == "__main__":
    main()
