"""Seeds x tasks x algorithms as one Ray Tune sweep (local by default, a cluster with ``--address``).

  python benchmarks/sweep_rl.py --tasks ShapeBall-v0 ShapeBallVelocityField-v0 --seeds 0 1 2
  python benchmarks/sweep_rl.py --address ray://head:10001 --runs /mnt/cluster/runs/rl   # a cluster

Each trial is one ``benchmarks/train_rl.py`` configuration and seed (``train_one``: trains, or resumes
an interrupted run, or skips a finished one), writing its run folder under ``--runs`` (a path every node
can reach on a cluster); Tune reports the run's last periodic analytic evaluation (a run evaluates at
least once, at the end of a small budget) and the env steps it trained. One CPU per trial
(``--cpus-per-trial``); ``--num-cpus`` caps a local instance. Needs the ``sweep`` extra
(``ray[tune,client]``: a ``ray://`` address goes through Ray Client).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).absolute().parents[1]
sys.path.insert(0, str(ROOT))


def trial(config: dict) -> dict:
    """One run; returns its last analytic evaluation (mean return, success), the env steps it trained
    (``steps`` and Tune's ``timesteps_total``) and its wall time (s)."""
    import numpy as np

    sys.path.insert(0, config["root"])
    import train_rl

    from agents.train import zip_timesteps

    info = train_rl.train_one(
        Path(config["runs"]),
        config["env_id"],
        config["name"],
        config["seed"],
        config.get("steps_override"),
        config.get("overrides"),
    )
    out = train_rl.run_dir(Path(config["runs"]), config["env_id"], config["name"], config["seed"])
    ret = succ = float("nan")  # train_one evaluates at least once, at the end of a small budget
    if (out / "evaluations.npz").exists():
        with np.load(out / "evaluations.npz") as z:
            ret = float(z["results"][-1].mean()) if len(z["results"]) else ret
            succ = float(z["successes"][-1].mean()) if "successes" in z and len(z["successes"]) else succ
    steps = zip_timesteps(out / "model.zip")  # env steps trained: whole rollouts, at least the budget
    return {
        "eval_return": ret,
        "eval_success": succ,
        "steps": steps,
        "timesteps_total": steps,  # Tune's own name for it (its progress tables and stoppers read it)
        "wall_s": info["wall_s"],
    }


def sweep(
    configs: list[tuple[str, str]],
    seeds: list[int],
    runs: str | Path,
    address: str | None = None,
    num_cpus: int | None = None,
    cpus_per_trial: float = 1.0,
    steps_override: int | None = None,
    storage: str | Path | None = None,
    overrides: dict | None = None,
):
    """Run the grid configs x seeds on Ray Tune; returns the ``ResultGrid``. ``steps_override`` replaces
    every configuration's budget, ``overrides`` its hyperparameters (both for tiny test sweeps)."""
    import ray
    from ray import tune

    bench = str(Path(__file__).resolve().parent)
    if not ray.is_initialized():
        ray.init(
            address=address,
            num_cpus=num_cpus if address is None else None,
            include_dashboard=False,
            runtime_env={"env_vars": {"PYTHONPATH": ":".join([str(ROOT), bench, *sys.path[:1]])}},
            log_to_driver=False,
        )
    space = {
        "cfg": tune.grid_search([list(c) for c in configs]),
        "seed": tune.grid_search(list(seeds)),
        "runs": str(Path(runs).resolve()),
        "root": bench,
        "steps_override": steps_override,
        "overrides": dict(overrides or {}),
    }

    def run(config):
        env_id, name = config["cfg"]
        return trial({**config, "env_id": env_id, "name": name})

    tuner = tune.Tuner(
        tune.with_resources(run, {"cpu": cpus_per_trial}),
        param_space=space,
        run_config=tune.RunConfig(
            storage_path=str(Path(storage or Path(runs) / "ray").resolve()), name="sweep_rl", verbose=0
        ),
    )
    return tuner.fit()


def main(argv=None) -> int:
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    import train_rl

    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--tasks", nargs="*", help="env ids (default: every task of train_rl.CONFIGS)")
    p.add_argument("--names", nargs="*", help="configuration names (ppo_repulsor, ppo_residual, ...)")
    p.add_argument("--seeds", type=int, nargs="*", default=list(train_rl.SEEDS))
    p.add_argument("--runs", default=str(ROOT / "runs" / "rl"))
    p.add_argument("--address", default=None, help="Ray cluster address (default: a local instance)")
    p.add_argument("--num-cpus", type=int, default=None, help="CPUs of the local instance")
    p.add_argument("--cpus-per-trial", type=float, default=1.0)
    p.add_argument("--steps", type=int, default=None, help="override every configuration's budget")
    args = p.parse_args(argv)
    configs = [
        c for c in train_rl.CONFIGS if (not args.tasks or c[0] in args.tasks) and (not args.names or c[1] in args.names)
    ]
    grid = sweep(configs, args.seeds, args.runs, args.address, args.num_cpus, args.cpus_per_trial, args.steps)
    for r in grid:
        c = r.config
        print(c["cfg"], c["seed"], r.metrics.get("eval_return"), r.metrics.get("eval_success"), r.error or "")
    return 1 if any(r.error for r in grid) else 0


if __name__ == "__main__":
    sys.exit(main())
