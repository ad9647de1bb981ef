"""``shapeball demo``: run a policy (the APF by default) for one episode and write what it did.

Writes into ``--out`` (default ``demo_output/``): ``demo.png`` (last frame, the ball's path, distance
to goal over time), ``demo.mp4`` (every frame, if moviepy is installed), ``result.json``; prints a
one-line result.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

from .evaluation.policies import load_policy
from .tasks import PAPER_GOAL, PAPER_START


def add_parser(subparsers) -> None:
    p = subparsers.add_parser("demo", help="run a policy on a task and write an image, a video and a one-line result")
    p.add_argument("--env", default="ShapeBall-v2", help="Gymnasium id (default: ShapeBall-v2, position control)")
    p.add_argument(
        "--policy",
        default="apf",
        help="apf | zero | random | path to an SB3 model .zip or a run folder (model files are code: "
        "load only files you trust)",
    )
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--seconds", type=float, default=8.0, help="episode length in s (default 8)")
    p.add_argument("--preset", default="default", help="fidelity preset: fast | default | precise")
    p.add_argument(
        "--random-start",
        action="store_true",
        help="draw start and goal from the seed instead of the paper's (2, 8) -> (8, 2)",
    )
    p.add_argument("--no-video", action="store_true", help="skip the MP4")
    p.add_argument("--out", default="demo_output", help="output folder")
    p.set_defaults(func=run)


def run(args) -> int:
    """Run the demo; a bad argument or model file is one line on stderr and exit 2, no traceback."""
    import shapeball_env  # noqa: F401  (registers the ids)

    if not args.seconds > 0:
        print("shapeball demo: --seconds must be > 0", file=sys.stderr)
        return 2
    problem = _unwritable(Path(args.out))
    if problem:
        print(f"shapeball demo: --out {args.out}: {problem}", file=sys.stderr)
        return 2
    try:
        steps = max(1, int(round(args.seconds * 26)))
        env = gym.make(args.env, config={"preset": args.preset}, render_mode="rgb_array", max_episode_steps=steps)
        policy = load_policy(args.policy, env)
    except (OSError, ValueError, TypeError, ImportError, gym.error.Error) as e:
        print(f"shapeball demo: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
    return _run(args, env, policy)


def _run(args, env, policy) -> int:
    base = env.unwrapped
    options = None
    if base.task.goal_conditioned and not args.random_start:
        options = {"start": PAPER_START, "goal": PAPER_GOAL}
    obs, info = env.reset(seed=args.seed, options=options)
    frames, path, dist, t = [env.render()], [info["ball_positions"][0].copy()], [], []
    effort = []
    wall = time.perf_counter()
    done = False
    while not done:
        action, _ = policy.predict(obs, deterministic=True)
        obs, reward, terminated, truncated, info = env.step(action)
        done = terminated or truncated
        frames.append(env.render())
        path.append(info["ball_positions"][0].copy())
        t.append(info["time_s"])
        effort.append(float(np.mean(info["heights"])))
        if "distance_to_goal" in info:
            dist.append(float(info["distance_to_goal"][0]))
    wall = time.perf_counter() - wall
    env.close()

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    result = {
        "env": args.env,
        "policy": args.policy,
        "seed": args.seed,
        "preset": args.preset,
        "sim_time_s": t[-1] if t else 0.0,
        "wall_time_s": round(wall, 3),
        "steps": len(t),
        "ball_lost": bool(info["balls_lost"][0]),
        "is_success": bool(info.get("is_success", False)),
        "final_position_px": [round(float(v), 3) for v in path[-1]],
        "mean_effort_mm": round(float(np.mean(effort)), 3) if effort else 0.0,
    }
    if dist:
        d = np.array(dist)
        within = np.flatnonzero(d < 0.5)
        result["goal_px"] = [round(float(v), 3) for v in info["goals"][0]]
        result["final_distance_px"] = round(float(d[-1]), 3)
        result["time_to_goal_s"] = round(float(t[within[0]]), 3) if len(within) else None
        result["max_distance_after_reaching_px"] = round(float(d[within[0] :].max()), 3) if len(within) else None
    try:
        (out / "result.json").write_text(json.dumps(result, indent=2))
        written = [str(out / "result.json")]
        written.append(_write_png(out / "demo.png", frames[-1], np.array(path), np.array(t), dist, info, args))
        if not args.no_video:
            written.append(_write_video(out / "demo.mp4", frames, env.metadata["render_fps"]))
    except OSError as e:
        print(f"shapeball demo: cannot write into {out}: {e.strerror or e}", file=sys.stderr)
        return 2
    print(_one_line(result) + "  -> " + ", ".join(w for w in written if w))
    return 0


def _unwritable(out: Path) -> str | None:
    """Why the demo could not write into ``out`` (None: it can; the folder is created)."""
    import tempfile

    if out.exists() and not out.is_dir():
        return "is a file, not a folder"
    try:
        out.mkdir(parents=True, exist_ok=True)
        tempfile.TemporaryFile(dir=out).close()
    except OSError as e:
        return f"cannot write there ({e.strerror or e})"
    return None


def _one_line(r: dict) -> str:
    s = f"{r['env']} with {r['policy']} (seed {r['seed']}): "
    if "final_distance_px" in r:
        reached = (
            f"reached the goal in {r['time_to_goal_s']:.2f} s"
            if r["time_to_goal_s"] is not None
            else "did not reach the goal"
        )
        s += f"{reached}, final distance {r['final_distance_px']:.2f} px"
        if r["max_distance_after_reaching_px"] is not None:
            s += f", stayed within {r['max_distance_after_reaching_px']:.2f} px after"
    else:
        s += f"final position {r['final_position_px']}"
    s += f"; {'ball LOST off the surface' if r['ball_lost'] else 'ball stayed on'}"
    s += f"; {r['sim_time_s']:.1f} s simulated in {r['wall_time_s']:.1f} s"
    return s


def _write_png(path: Path, frame, xy, t, dist, info, args) -> str:
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return ""
    fig, axes = plt.subplots(1, 3 if dist else 2, figsize=(15 if dist else 10, 5))
    axes[0].imshow(frame)
    axes[0].set_title(f"last frame (t = {t[-1] if len(t) else 0:.2f} s)")
    axes[0].axis("off")
    ax = axes[1]
    ax.plot(xy[:, 0], xy[:, 1], "-", color="tab:orange", label="ball path")
    ax.plot(*xy[0], "o", color="k", label="start")
    if "goals" in info:
        ax.plot(*info["goals"][0], "x", color="tab:red", ms=12, mew=3, label="goal")
        ax.add_patch(plt.Circle(info["goals"][0], 0.5, fill=False, ls="--", color="tab:red"))
    ax.set_xlim(0, 10), ax.set_ylim(0, 10), ax.set_aspect("equal"), ax.grid(True, alpha=0.3)
    ax.set_xlabel("x (pixel)"), ax.set_ylabel("y (pixel)"), ax.legend(loc="best"), ax.set_title("path on the surface")
    if dist:
        axes[2].plot(t, dist)
        axes[2].axhline(0.5, ls="--", color="gray", label="0.5 pixel")
        axes[2].set_xlabel("time (s)"), axes[2].set_ylabel("distance to goal (pixel)"), axes[2].legend()
        axes[2].set_title("distance to goal")
    fig.suptitle(f"shapeball demo: {args.env}, policy {args.policy}, seed {args.seed}")
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)
    return str(path)


def _write_video(path: Path, frames, fps: float) -> str:
    try:
        from moviepy import ImageSequenceClip
    except ImportError:
        return ""
    clip = ImageSequenceClip(list(frames), fps=fps)
    clip.write_videofile(str(path), codec="libx264", audio=False, logger=None)
    return str(path)
