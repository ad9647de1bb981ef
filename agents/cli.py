"""``shapeball train``: train PPO / SAC / TQC on a shapeball env, or resume a run.

  shapeball train --algo sac --task ShapeBall-v2 --timesteps 20000 --seed 0 [--action dct] [--her]
  shapeball train --resume runs/sac_ShapeBall-v2_repulsor_s0 [--timesteps 30000]
  shapeball train --algo ppo --task position --backend analytic --n-envs 256 --timesteps 2000000

``--task`` takes an env id (``ShapeBall-v2``) or a task name (position, obstacle, velocity_field,
limit_cycle). Hyperparameters come from agents/hyperparams/<algo>.yml (rl-zoo3 format) or ``-f``;
``--hyperparams key=value`` overrides entries. Counts (``--timesteps``, ``--n-envs``, frequencies)
must be >= 1 and hyperparameters of the wrong type (``learning_rate=abc``) are refused before the run
folder is written; ``--resume`` continues from the newest checkpoint that loads, skipping a corrupt one.
"""

from __future__ import annotations

import sys

from shapeball_env.cli_types import POSITIVE_INT

TASK_TO_ID = {
    "position": "ShapeBall-v2",
    "obstacle": "ShapeBallObstacle-v2",
    "velocity_field": "ShapeBallVelocityField-v2",
    "limit_cycle": "ShapeBallLimitCycle-v2",
    "multi": "ShapeBallMulti-v2",
    "formation": "ShapeBallFormation-v2",
}


def add_parser(subparsers) -> None:
    p = subparsers.add_parser("train", help="train an SB3 agent (PPO, SAC, TQC) or resume a run")
    p.add_argument("--algo", choices=["ppo", "sac", "tqc"], help="algorithm (not needed with --resume)")
    p.add_argument("--task", default="ShapeBall-v2", help="env id or task name (default ShapeBall-v2)")
    p.add_argument(
        "--timesteps", type=POSITIVE_INT, default=None, help="total env steps, >= 1 (default: the YAML's n_timesteps)"
    )
    p.add_argument("--seed", type=int, default=0)
    p.add_argument(
        "--action",
        choices=["raw", "repulsor", "dct", "residual", "repulsors"],
        default=None,
        help="action parameterisation (default: the YAML's, repulsor)",
    )
    p.add_argument(
        "--action-arg",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="argument of the action map, e.g. k=4, radius_px=1.5, scale_mm=2 (repeatable)",
    )
    p.add_argument("--her", action="store_true", help="HerReplayBuffer (sac/tqc on goal envs)")
    p.add_argument(
        "-f", "--hyperparams-file", default=None, help="rl-zoo3-format YAML (default: agents/hyperparams/<algo>.yml)"
    )
    p.add_argument(
        "--hyperparams", action="append", default=[], metavar="KEY=VALUE", help="override a hyperparameter (repeatable)"
    )
    p.add_argument(
        "--vec-env",
        choices=["dummy", "subproc"],
        default="dummy",
        help="SB3 VecEnv of the pybullet backend (default dummy: subproc was only 1.03-1.06x faster, 2 envs, 2 cores)",
    )
    p.add_argument(
        "--backend",
        choices=["pybullet", "analytic"],
        default="pybullet",
        help="pybullet (gym.make envs in a VecEnv) or analytic (the batched vector env, n-envs worlds in one process)",
    )
    p.add_argument(
        "--n-envs", type=POSITIVE_INT, default=None, help="parallel envs / worlds, >= 1 (default: the YAML's n_envs)"
    )
    p.add_argument("--eval-freq", type=POSITIVE_INT, default=2000, help="env steps between evaluations")
    p.add_argument("--eval-episodes", type=POSITIVE_INT, default=4)
    p.add_argument("--checkpoint-freq", type=POSITIVE_INT, default=5000, help="env steps between checkpoints")
    p.add_argument("--threads", type=POSITIVE_INT, default=1, help="torch threads")
    p.add_argument("--log-folder", default="runs", help="parent of the run folder (default runs/, git-ignored)")
    p.add_argument("--run-dir", default=None, help="run folder (default <log-folder>/<algo>_<env>_<action>_s<seed>)")
    p.add_argument("--resume", default=None, metavar="RUN_DIR", help="continue a run from its latest checkpoint")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("-v", "--verbose", type=int, default=0)
    p.set_defaults(func=run)


def run(args) -> int:
    """Train or resume; any failure is one line on stderr and exit 2 (Ctrl-C: 130), no traceback."""
    import gymnasium
    import yaml

    try:
        return _run(args)
    except KeyboardInterrupt:
        print("shapeball train: interrupted; continue with --resume RUN_DIR (checkpoints are kept)", file=sys.stderr)
        return 130
    except (
        OSError,
        ValueError,
        TypeError,
        KeyError,
        ImportError,
        RuntimeError,
        yaml.YAMLError,
        gymnasium.error.Error,
    ) as e:
        print(f"shapeball train: {type(e).__name__ + ': ' if isinstance(e, KeyError) else ''}{e}", file=sys.stderr)
        return 2


def _run(args) -> int:
    from . import hyperparams as hpmod
    from .train import RunSpec, resume, train

    progress = not args.no_progress
    if args.resume:
        resume(args.resume, args.timesteps, progress=progress, verbose=args.verbose)
        print(f"resumed and saved {args.resume}/model.zip")
        return 0
    if args.algo is None:
        print("shapeball train: --algo is required (or --resume RUN_DIR)", file=sys.stderr)
        return 2
    env_id = TASK_TO_ID.get(args.task, args.task)
    spec = RunSpec(
        algo=args.algo,
        env_id=env_id,
        seed=args.seed,
        n_timesteps=args.timesteps,
        action=args.action,
        action_kwargs=dict(hpmod.parse_override(a) for a in args.action_arg),
        her=args.her,
        overrides=dict(hpmod.parse_override(h) for h in args.hyperparams),
        hyperparams_file=args.hyperparams_file,
        vec_env=args.vec_env,
        backend=args.backend,
        n_envs=args.n_envs,
        eval_freq=args.eval_freq,
        n_eval_episodes=args.eval_episodes,
        checkpoint_freq=args.checkpoint_freq,
        torch_threads=args.threads,
    )
    spec.resolve()
    run_dir = args.run_dir or spec.default_dir(args.log_folder)
    train(spec, run_dir, progress=progress, verbose=args.verbose)
    print(f"saved {run_dir}/model.zip (config: {run_dir}/config.yml)")
    return 0
