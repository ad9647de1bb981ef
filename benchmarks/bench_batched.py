"""The batched analytic backend: its physics rate, its agreement with PyBullet, and speed.

1. Physics rate: semi-implicit Euler path of the APF position run at 260 / 520 / 1040 Hz against
   the same integrator at 8320 Hz (max distance, pixel).
2. Agreement with the PyBullet display (stale contacts dropped): the APF position run (2, 8) -> (8, 2)
   over 10 s at the default and precise presets (max / mean path distance, time to goal within
   0.5 pixel), and the v = 4 pixel/s uniform-field step (max speed difference, pixel/s); PyBullet's
   rolling-resistance deceleration against the model's (3/5) g b / r at 2080 / 4160 / 8320 Hz.
3. Env-steps/s for N = 1, 64, 1024, 4096 worlds, with and without the batched APF choosing the
   actions: one ball = ``ShapeBallVectorEnv`` on ``ShapeBall-v2``, three balls = ``MultiBallVectorEnv``
   on ``ShapeBallMulti-v2`` (validation, physics, observations, rewards, info, autoreset;
   ``BatchedAPFPolicy`` / ``BatchedCentralAPFPolicy``), by path: ``numpy`` (the reference backend),
   ``staged`` (numpy env logic around the compiled substeps, one thread: the backend before the fused
   step) and ``fused`` (the whole step in one compiled call, ``analytic.fused``) on 1 and on every
   thread. Each row's ratio to ``staged`` is measured in the same run, the paths interleaved, so the
   ratios hold on a shared machine where the absolute figures do not. Next to the PyBullet envs
   (``ShapeBall-v2``, ``ShapeBallMulti-v2``, with ``APFPolicy`` / ``CentralAPFPolicy``) in the same run.
5. What the whole compiled step saves the tools built on the analytic backend, staged against fused in
   the same run (both with every thread): one calibration candidate of ``benchmarks/calibrate_paper.py``
   (the paper's trial counts, the Table I/II APF) and the analytic runs of
   ``benchmarks/validate_analytic.py`` (the paper's position run and the 20 random ones; single envs).
4. SB3 PPO training steps/s on 1024 analytic worlds (``agents.vec_adapter.SB3VecAdapter``) next to
   the same PPO on a zero-cost ``VecEnv`` of the same spaces (the learner's own ceiling): the share
   of training time the env costs is 1 - (analytic / zero-cost); and against a PyBullet ``DummyVecEnv``.

    python benchmarks/bench_batched.py [--seconds 1.0] [--only throughput ppo costs]

Writes benchmarks/results/batched.json and batched.md.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

import gymnasium as gym
import numba
import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv

import shapeball_env  # noqa: F401
from baselines.apf import APFPolicy
from baselines.apf.batched import BatchedAPFPolicy, BatchedCentralAPFPolicy
from baselines.apf.multi_policy import CentralAPFPolicy
from shapeball_env import units
from shapeball_env.analytic import AnalyticDisplay
from shapeball_env.config import NO_DISSIPATION, Dissipation, display_config
from shapeball_env.display import BallSpec
from shapeball_env.envs.episode import ball_specs
from shapeball_env.envs.single_ball import ShapeBallEnv, ShapeBallGoalEnv
from shapeball_env.envs.vector import MultiBallVectorEnv, ShapeBallVectorEnv
from shapeball_env.sim.sim_display import SimDisplay

RESULTS = Path(__file__).parent / "results"
PAPER = {"start": (2.0, 8.0), "goal": (8.0, 2.0)}


def apf_run(env, steps: int, options) -> tuple[np.ndarray, np.ndarray]:
    """Positions and velocities (steps + 1, 2) of the APF driving ``env`` (pixel, pixel/s)."""
    obs, info = env.reset(seed=0, options=options)
    policy, pos, vel = APFPolicy.from_env(env), [info["ball_positions"][0]], [info["ball_velocities"][0]]
    for _ in range(steps):
        obs, _, term, _, info = env.step(policy.predict(obs)[0])
        pos.append(info["ball_positions"][0])
        vel.append(info["ball_velocities"][0])
        if term:
            break
    return np.array(pos), np.array(vel)


def time_to_goal(path: np.ndarray) -> float | None:
    k = np.flatnonzero(np.linalg.norm(path - PAPER["goal"], axis=1) < 0.5)
    return float(k[0] / 26.0) if len(k) else None


def analytic_env(preset: str, task: str = "position", display: dict | None = None, **analytic):
    cls = ShapeBallGoalEnv if task == "position" else ShapeBallEnv
    config = display_config(preset, **(display or {}))
    return cls(
        task,
        {"preset": preset, "display": display or {}},
        display=AnalyticDisplay(config, ball_specs(1, 0), analytic=analytic),
    )


def physics_rate() -> dict:
    ref = apf_run(analytic_env("default", physics_hz=8320.0), 260, PAPER)[0]
    out = {}
    for hz in (260.0, 520.0, 1040.0):
        path = apf_run(analytic_env("default", physics_hz=hz), 260, PAPER)[0]
        out[f"{hz:.0f}"] = float(np.linalg.norm(path - ref, axis=1).max())
    return out


def agreement() -> dict:
    out = {}
    no_rolling = {"dissipation": {"rolling_resistance_mm": 0.0, "damping_per_s": 1.5}}
    for name, preset, display in (
        ("default", "default", {}),
        ("precise", "precise", {}),
        ("default, damping only", "default", no_rolling),
    ):
        cfg = {"preset": preset, "display": display}
        t = time.perf_counter()
        bullet = apf_run(ShapeBallGoalEnv("position", cfg), 260, PAPER)[0]
        t_bullet = time.perf_counter() - t
        analytic = apf_run(analytic_env(preset, display=display), 260, PAPER)[0]
        d = np.linalg.norm(bullet - analytic, axis=1)
        field = {"speed": 4.0, "n_theta": 0}
        vb = apf_run(ShapeBallEnv("velocity_field", cfg), 104, field)[1]
        va = apf_run(analytic_env(preset, "velocity_field", display), 104, field)[1]
        n = min(len(vb), len(va))
        out[name] = {
            "max_px": float(d.max()),
            "mean_px": float(d.mean()),
            "time_to_goal_bullet_s": time_to_goal(bullet),
            "time_to_goal_analytic_s": time_to_goal(analytic),
            "pybullet_run_s": t_bullet,
            "field_v4_speed_diff_px_s": float(
                np.abs(np.linalg.norm(vb[:n], axis=1) - np.linalg.norm(va[:n], axis=1)).max()
            ),
        }
    return out


def pybullet_rolling_resistance() -> dict:
    """PyBullet's rolling-resistance deceleration over the model's (3/5) g b / r, by physics rate: the
    fitted acceleration on a 1 degree slope without losses minus that with b = 0.05 mm (default skin)."""
    th, cx, out = np.radians(1.0), np.arange(10) + 0.5, {}
    plane = np.repeat((1.0 + np.tan(th) * (cx - 0.5) * 60.0)[:, None], 10, axis=1)
    model = 0.6 * units.G_M_S2 * 0.05 / 20.0 * np.cos(th)
    for hz in (2080.0, 4160.0, 8320.0):
        acc = []
        for loss in (NO_DISSIPATION, Dissipation(0.05, 0.0)):
            d = SimDisplay(display_config(dissipation=loss, actuator_tau_s=0.0, physics_hz=hz), [BallSpec()])
            d.reset(np.array([[6.0, 5.0]]))
            d.set_actual_heights_mm(plane)
            t, v = [], []
            for _ in range(26):
                st = d.advance()
                t.append(st.timestamp)
                v.append(units.px_to_m(st.velocities[0, 0], 60.0))
            d.close()
            acc.append(np.polyfit(t[5:], v[5:], 1)[0])
        out[f"{hz:.0f}"] = float((acc[0] - acc[1]) / -model)
    return out


def rate(step, seconds: float) -> float:
    """Calls of ``step`` per second over about ``seconds`` (after one warm-up call)."""
    step()
    k, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        step()
        k += 1
    return k / (time.perf_counter() - t0)


PATHS = {  # name: (analytic settings, numba threads; None: all)
    "numpy": ({"backend": "numpy"}, 1),
    "staged": ({"backend": "numba", "fused": False}, 1),
    "fused, 1 thread": ({"backend": "numba"}, 1),
    "fused": ({"backend": "numba"}, None),
}


def vector_env(balls: int, n: int, analytic: dict):
    if balls == 1:
        return ShapeBallVectorEnv(n, "position", analytic=analytic, max_episode_steps=260)
    return MultiBallVectorEnv(n, "position", balls, analytic=analytic, max_episode_steps=260)


def env_rate(balls: int, n: int, path: str, apf: bool, seconds: float) -> tuple[float, float]:
    """Env-steps per second of wall time and per second of this process's CPU time (all its threads:
    the work done, which other jobs' load changes far less) of ``path`` (``PATHS``), with the batched
    APF or fixed random heights as actions."""
    analytic, threads = PATHS[path]
    numba.set_num_threads(threads or numba.config.NUMBA_NUM_THREADS)
    env = vector_env(balls, n, analytic)
    obs = [env.reset(seed=0)[0]]
    policy = (BatchedAPFPolicy if balls == 1 else BatchedCentralAPFPolicy).from_vector_env(env)
    fixed = np.random.default_rng(0).uniform(0, 2, (n, 10, 10)).astype(np.float32)

    def step():
        obs[0] = env.step(policy.predict(obs[0])[0] if apf else fixed)[0]

    step()
    k, t0, c0 = 0, time.perf_counter(), time.process_time()
    while time.perf_counter() - t0 < seconds:
        step()
        k += 1
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    env.close()
    return n * k / wall, n * k / max(cpu, 1e-6)


def throughput(seconds: float, bullet: dict, sizes=(1, 64, 1024, 4096), rounds: int = 2) -> list[dict]:
    """Every (balls, N, APF) row's paths measured in turn, ``rounds`` times (the best counts)."""
    rows = []
    for balls, ref in ((1, "ShapeBall-v2"), (3, "ShapeBallMulti-v2")):
        for n in sizes:
            for apf in (False, True):
                best = {path: (0.0, 0.0) for path in PATHS}
                for _ in range(rounds):
                    for path in PATHS:
                        got = env_rate(balls, n, path, apf, seconds)
                        best[path] = (max(best[path][0], got[0]), max(best[path][1], got[1]))
                for path, (sps, cpu) in best.items():
                    rows.append(
                        {
                            "balls": balls,
                            "N": n,
                            "path": path,
                            "apf": apf,
                            "env_steps_s": sps,
                            "x_staged": sps / best["staged"][0],
                            "env_steps_cpu_s": cpu,
                            "cpu_x_staged": cpu / best["staged"][1],
                            "x_pybullet": sps / bullet[f"{ref}{' + APF' if apf else ''}"],
                        }
                    )
                    print(rows[-1], flush=True)
    return rows


def pybullet_env(env_id: str, apf: bool, seconds: float) -> float:
    env = gym.make(env_id)
    obs = [env.reset(seed=0)[0]]
    policy = (CentralAPFPolicy.from_env(env) if "Multi" in env_id else APFPolicy.from_env(env)) if apf else None
    zeros = np.zeros((10, 10), np.float32)

    def step():
        obs[0], _, term, trunc, _ = env.step(policy.predict(obs[0])[0] if apf else zeros)
        if term or trunc:
            obs[0] = env.reset()[0]

    out = rate(step, seconds)
    env.close()
    return out


class ZeroCostVecEnv(VecEnv):
    """An SB3 ``VecEnv`` with the spaces of ``like`` that costs nothing: zero observations and rewards,
    every world's episode ending each ``episode_steps`` steps (the learner's own ceiling)."""

    def __init__(self, like: VecEnv, episode_steps: int = 260):
        super().__init__(like.num_envs, like.observation_space, like.action_space)
        shape = (self.num_envs, *(self.observation_space.shape or ()))
        self._obs, self._t, self._episode = np.zeros(shape, self.observation_space.dtype), 0, episode_steps

    def reset(self):
        return self._obs.copy()

    def step_async(self, actions) -> None:
        pass

    def step_wait(self):
        self._t += 1
        done = np.full(self.num_envs, self._t % self._episode == 0)
        infos = [{"terminal_observation": self._obs[0]} if d else {} for d in done]
        return self._obs.copy(), np.zeros(self.num_envs, np.float32), done, infos

    def close(self) -> None:
        pass

    def get_attr(self, attr_name, indices=None):
        return [getattr(self, attr_name)] * len(self._get_indices(indices))

    def set_attr(self, attr_name, value, indices=None) -> None:
        setattr(self, attr_name, value)

    def env_method(self, method_name, *args, indices=None, **kwargs):
        return [getattr(self, method_name)(*args, **kwargs)] * len(self._get_indices(indices))

    def env_is_wrapped(self, wrapper_class, indices=None):
        return [False] * len(self._get_indices(indices))


def ppo(seconds: float) -> dict:
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import VecMonitor

    from agents.vec_adapter import SB3VecAdapter

    torch.set_num_threads(os.cpu_count() or 1)
    numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
    out = {}
    n = 1024

    def learn_rate(vec) -> tuple[float, float]:
        """Training steps per second of wall time and of this process's CPU time (all threads)."""
        model = PPO("MlpPolicy", vec, n_steps=8, batch_size=n * 8, n_epochs=1, device="cpu")
        model.learn(n * 8)
        t, c, steps = time.perf_counter(), time.process_time(), 0
        while time.perf_counter() - t < 3 * seconds:
            model.learn(n * 8, reset_num_timesteps=False)
            steps += n * 8
        return steps / (time.perf_counter() - t), steps / max(time.process_time() - c, 1e-6)

    analytic = SB3VecAdapter(ShapeBallVectorEnv(n, "position", max_episode_steps=260))
    for _ in range(2):  # interleaved: the best of two each
        for key, vec in (("analytic_1024", analytic), ("zero_cost_1024", ZeroCostVecEnv(analytic))):
            wall, cpu = learn_rate(VecMonitor(vec))
            out[key] = max(out.get(key, 0.0), wall)
            out[key + "_cpu"] = max(out.get(key + "_cpu", 0.0), cpu)
    out["env_share"] = 1.0 - out["analytic_1024_cpu"] / out["zero_cost_1024_cpu"]  # of the CPU time

    def flat(env):
        return gym.wrappers.RescaleAction(gym.wrappers.FlattenObservation(env), -1.0, 1.0)

    bullet = make_vec_env("ShapeBall-v2", n_envs=4, wrapper_class=flat)
    model = PPO("MlpPolicy", bullet, n_steps=64, batch_size=256, n_epochs=1, device="cpu")
    model.learn(256)
    t = time.perf_counter()
    model.learn(512, reset_num_timesteps=False)
    out["pybullet_dummy_4"] = 512 / (time.perf_counter() - t)
    out["settings"] = (
        "analytic and zero-cost: 1024 worlds, n_steps 8, batch 8192, 1 epoch; "
        "PyBullet: DummyVecEnv of 4, n_steps 64, batch 256, 1 epoch"
    )
    return out


def costs() -> dict:
    """Wall seconds of one calibration candidate and of the analytic validation runs, staged vs fused
    (interleaved, best of two each)."""
    import sys

    sys.path.insert(0, str(Path(__file__).parent))
    import calibrate_paper
    import validate_analytic

    from shapeball_env.evaluation import evaluate
    from shapeball_env.evaluation.paper import batched_paper_values

    numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
    paths = {"staged": {"fused": False}, "fused": {}}

    def candidate(analytic: dict) -> float:
        t0 = time.perf_counter()
        batched_paper_values(calibrate_paper.config_of({}, "catmull-rom", analytic or None), seed=0)
        return time.perf_counter() - t0

    def validation(analytic: dict) -> float:
        t0 = time.perf_counter()
        for name in (validate_analytic.PAPER_RUN, validate_analytic.RANDOM_RUNS):
            env_id, episodes, seed, options, policy, _, _ = validate_analytic.EXPERIMENTS[name]
            config = {"backend": "analytic", **({"analytic": analytic} if analytic else {})}
            evaluate(policy, env_id, episodes, seed, options=options, env_kwargs={"config": config}, progress=False)
        return time.perf_counter() - t0

    out: dict = {}
    for what, fn in (("calibration_candidate_s", candidate), ("validation_analytic_s", validation)):
        fn(paths["fused"])  # compile and warm
        best = {path: min(fn(cfg) for _ in range(2)) for path, cfg in paths.items()}
        out[what] = best
        print(what, best, flush=True)
    return out


SECTIONS = ("rate", "agreement", "throughput", "ppo", "costs")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seconds", type=float, default=1.0, help="timing window per measurement (s)")
    ap.add_argument(
        "--only",
        nargs="+",
        choices=SECTIONS,
        default=SECTIONS,
        help="sections to run (others: kept from the json)",
    )
    ap.add_argument("--sizes", nargs="+", type=int, default=[1, 64, 1024, 4096], help="numbers of worlds")
    args = ap.parse_args(argv)
    sec = args.seconds
    old = RESULTS / "batched.json"
    results: dict = json.loads(old.read_text()) if old.exists() and set(args.only) != set(SECTIONS) else {}
    results.update(
        machine=f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, shared with other jobs",
        load_average_start=os.getloadavg(),
        numba_threads=numba.config.NUMBA_NUM_THREADS,
    )
    if "rate" in args.only:
        results["physics_rate_path_error_px"] = physics_rate()
    if "agreement" in args.only:
        results["agreement"] = agreement()
        results["pybullet_rolling_resistance_over_model"] = pybullet_rolling_resistance()
    if "throughput" in args.only:
        bullet = {
            f"{env_id}{' + APF' if apf else ''}": pybullet_env(env_id, apf, sec)
            for env_id in ("ShapeBall-v2", "ShapeBallMulti-v2")
            for apf in (False, True)
        }
        results["pybullet_env_steps_s"] = bullet
        results["throughput"] = throughput(sec, bullet, args.sizes)
    if "ppo" in args.only:
        results["ppo_steps_s"] = ppo(sec)
    if "costs" in args.only:
        results["costs_s"] = costs()
    results["load_average_end"] = os.getloadavg()
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "batched.json").write_text(json.dumps(results, indent=2))
    (RESULTS / "batched.md").write_text(markdown(results))
    print(markdown(results))


def markdown(r: dict) -> str:
    ag, pr = r["agreement"], r["physics_rate_path_error_px"]
    lines = [
        "# Batched analytic backend",
        "",
        f"`python benchmarks/bench_batched.py` on {r['machine']} "
        f"(load average {r['load_average_start'][0]:.2f} at the start, "
        f"{r['load_average_end'][0]:.2f} at the end): timings are indicative, other jobs shared the CPU.",
        "",
        "## Physics rate (semi-implicit Euler, APF position run, max path distance to 8320 Hz)",
        "",
        "| physics Hz | max path error (pixel) |",
        "|---|---|",
    ]
    lines += [f"| {hz} | {e:.4f} |" for hz, e in pr.items()]
    lines += [
        "",
        "## Agreement with PyBullet (stale contacts dropped)",
        "",
        "| preset (dissipation) | max path distance (pixel) | mean | time to goal PyBullet / analytic (s) "
        "| v = 4 step: max speed difference (pixel/s) |",
        "|---|---|---|---|---|",
    ]
    for preset, a in ag.items():
        lines.append(
            f"| {preset} | {a['max_px']:.3f} | {a['mean_px']:.3f} | "
            f"{_s(a['time_to_goal_bullet_s'])} / {_s(a['time_to_goal_analytic_s'])} | "
            f"{a['field_v4_speed_diff_px_s']:.3f} |"
        )
    rr = r["pybullet_rolling_resistance_over_model"]
    lines += [
        "",
        "The damping-only row leaves the rolling resistance out (both backends apply it with the same formula). "
        "PyBullet's rolling-resistance deceleration over the model's (3/5) g b / r on a "
        "1 degree slope (fitted acceleration without minus with b = 0.05 mm): "
        + ", ".join(f"{v:.3f} at {hz} Hz" for hz, v in rr.items())
        + ".",
        "",
        "## Env-steps/s",
        "",
        "PyBullet envs in the same run: "
        + ", ".join(f"{k} {v:.0f}" for k, v in r["pybullet_env_steps_s"].items())
        + ".",
        "",
        "| balls | N | path | APF in the loop | env-steps/s | x staged (same run) | env-steps per CPU-s "
        "| x staged (CPU) | x PyBullet |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for row in r["throughput"]:
        x = row["x_pybullet"]
        ratio = f"{x:.0f}" if x >= 10 else f"{x:.2f}"
        lines.append(
            f"| {row['balls']} | {row['N']} | {row['path']} | {'yes' if row['apf'] else 'no'} | "
            f"{row['env_steps_s']:,.0f} | {row['x_staged']:.2f} | {row['env_steps_cpu_s']:,.0f} | "
            f"{row['cpu_x_staged']:.2f} | {ratio} |"
        )
    p = r["ppo_steps_s"]
    lines += [
        "",
        "One ball: ShapeBallVectorEnv on ShapeBall-v2; three balls: MultiBallVectorEnv on ShapeBallMulti-v2. "
        f"Paths: numpy (the reference backend), staged (numpy env logic around the compiled substeps, one "
        f"thread), fused (the whole step in one compiled call) on one and on {r['numba_threads']} threads. "
        "Per CPU-second: the steps per second of the process's CPU time, all threads summed (the work, "
        "steadier than wall time on a loaded machine; threads waiting at a barrier count too).",
        "",
        "## SB3 PPO training steps/s",
        "",
        f"- analytic vector env: {p['analytic_1024']:,.0f} ({p['analytic_1024_cpu']:,.0f} per CPU-second)",
        f"- zero-cost VecEnv of the same spaces (the learner alone): {p['zero_cost_1024']:,.0f} "
        f"({p['zero_cost_1024_cpu']:,.0f} per CPU-second); the env's share of the training's CPU time: "
        f"{100 * p['env_share']:.0f} %",
        f"- PyBullet DummyVecEnv: {p['pybullet_dummy_4']:,.0f}",
        f"- {p['settings']}",
        "",
    ]
    if "costs_s" in r:
        c = r["costs_s"]
        lines += [
            "## What the compiled step saves (wall s, same run)",
            "",
            "| job | staged | fused | x |",
            "|---|---|---|---|",
        ]
        for key, label in (
            ("calibration_candidate_s", "one calibration candidate (paper's trial counts)"),
            ("validation_analytic_s", "validate_analytic.py, analytic: paper's run + 20 random runs"),
        ):
            staged, fused = c[key]["staged"], c[key]["fused"]
            lines.append(f"| {label} | {staged:.2f} | {fused:.2f} | {staged / fused:.2f} |")
        lines.append("")
    return "\n".join(lines)


def _s(t: float | None) -> str:
    return "never" if t is None else f"{t:.2f}"


if __name__ == "__main__":
    main()
