"""Compile (into numba's on-disk cache) the analytic backend's kernels that nearly every test process
steps: ``python tests/warm_kernels.py serial|parallel|staged|staged_parallel``. The conftest runs them at once
before pytest-xdist starts its workers, so a cold cache is compiled once rather than by each worker
and each example subprocess that steps first."""

import sys

import numpy as np

from shapeball_env.envs.vector import ShapeBallVectorEnv

# under / at PARALLEL_MIN_WORLDS (kernel_numba); sysid replays its windows as that many worlds or more
WORLDS = {"serial": 1, "parallel": 64, "staged": 1, "staged_parallel": 64}


def main(kind: str) -> None:
    analytic = {"fused": not kind.startswith("staged")}  # staged: kernel_numba's physics alone, as sysid steps it
    env = ShapeBallVectorEnv(WORLDS[kind], "position", config={"backend": "analytic"}, analytic=analytic)
    env.reset(seed=0)
    env.step(np.zeros(env.action_space.shape, np.float32))
    env.close()


if __name__ == "__main__":
    main(sys.argv[1])
