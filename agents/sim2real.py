"""The sim-to-real loop on a display: record, identify, train, deploy and score, in one run folder.

Stages (``run_loop``; each skipped where its files are already in the folder, so an interrupted
loop continues where it stopped):

1. ``record/``: the episodes ``shapeball sysid`` advises (``RECORD_DESIGN``), on the display (the
   hardware env of the velocity-field task), ``record_episodes`` of each, at most ``record_s`` s long:
   the APF on a field at 5 pixel/s, and ``apf-coast`` (the APF for 1 s, then a flat skin) launched at 2
   and 8 pixel/s, each along a diagonal from a corner; saved as the evaluation harness's trajectories
   (one ``.npz`` each, as ``shapeball run --hardware`` records them).
2. ``fit/``: ``sysid.fit`` on them: ``config.json`` (the fitted env config), ``fit.json`` (values,
   1-sigma, residuals).
3. ``train/``: PPO on the batched analytic backend (``agents/hyperparams/ppo_batched.yml``) under the
   fitted physics with domain randomisation centred on the fit, +- ``sigmas`` x sysid's sigma wide
   (``randomization_ranges``; 0: the fitted point only), camera noise as large as the position error
   the fit left unexplained (``fit_noise``); the host's own sensing (velocities from the
   paper's filter at its camera's rate, as its tracker computes them) added; from scratch, or
   warm-started from a policy trained in simulation before (``init``). ``env_config.json`` is the
   config it trained under.
4. ``scores/``: the trained policy and the APF on the display, and in simulation (PyBullet, the fitted
   physics): the paper's position trials (start (2, 8) jittered, goal (8, 2)) of ``eval_s`` s, scored by
   the evaluation harness (``<where>_<policy>/results.*``) and the paper's criteria (Fig. 5a:
   reached, held, path spread); ``summary.json`` gathers both.

On an emulator, ``place_url`` (its ``/place`` URL) puts the ball at each episode's start before the
reset (a person's hands: the hardware config's reset mode becomes "wait"); on a physical display the
config's reset mode brings it there. Units: pixel, s, mm.
"""

from __future__ import annotations

import json
import math
import shutil
import time
import urllib.request
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from shapeball_env import ENV_IDS, HARDWARE_ENV_IDS
from shapeball_env.atomic_file import write_text_atomically
from shapeball_env.config import RANDOMIZABLE

# the single-ball position task's ids, whatever their version
ENV_ID = next(i for i, (_, kw, _) in ENV_IDS.items() if kw == {"task": "position"})
HARDWARE_ENV_ID = next(i for i, (_, kw, _) in HARDWARE_ENV_IDS.items() if kw == {"task": "position"})
RECORD_ENV_ID = next(i for i, (_, kw, _) in HARDWARE_ENV_IDS.items() if kw == {"task": "velocity_field"})
# (field speed pixel/s, policy) of the recordings: sysid's advised design (benchmarks/results/sysid_grid.md)
RECORD_DESIGN = ((5.0, "apf"), (2.0, "apf-coast"), (8.0, "apf-coast"))
TASK_KEYS = ("observe_heights", "off_surface_penalty")  # of the training config, given to the display's env too


@dataclass(frozen=True)
class LoopConfig:
    """Budgets of the loop: episodes (count: of each kind in ``RECORD_DESIGN``) and their length (s) for
    the recording, the scoring's trials and their length,
    the fit's objective evaluations per stage, PPO's env steps and worlds, the randomisation width
    (multiples of sigma) and the seed of everything."""

    record_episodes: int = 1
    record_s: float = 4.0
    fit_evals: int = 100
    window_steps: int = 13
    train_timesteps: int = 1_500_000
    n_envs: int = 256
    sigmas: float = 2.0
    eval_trials: int = 10
    eval_s: float = 10.0
    seed: int = 0

    def __post_init__(self):
        for name in ("record_episodes", "fit_evals", "window_steps", "train_timesteps", "n_envs", "eval_trials"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"{name} must be a whole number >= 1, got {value!r}")
        for name in ("record_s", "eval_s"):
            if not math.isfinite(getattr(self, name)) or getattr(self, name) <= 0:
                raise ValueError(f"{name} must be a finite duration > 0 s, got {getattr(self, name)!r}")
        if not math.isfinite(self.sigmas) or self.sigmas < 0:
            raise ValueError(f"sigmas must be finite and >= 0 (0: train on the fitted point), got {self.sigmas!r}")


# -- the display ------------------------------------------------------------------------------------
def place(url: str, positions_px) -> None:
    """POST the balls' positions (pixel) to an emulator's ``/place`` URL."""
    body = json.dumps({"positions": np.asarray(positions_px, float).tolist()}).encode()
    request = urllib.request.Request(url, body, {"Content-Type": "application/json"}, method="POST")
    with urllib.request.urlopen(request, timeout=5.0) as reply:
        reply.read()


class PlaceAtStart(gym.Wrapper):
    """Before each reset, put the ball where ``options["start"]`` says, through ``place_url``."""

    def __init__(self, env: gym.Env, place_url: str):
        super().__init__(env)
        self.place_url = place_url

    def reset(self, *, seed=None, options=None):
        if not options or "start" not in options:
            raise ValueError("an emulated display's episode needs options={'start': [[x, y]], ...} to place the ball")
        place(self.place_url, options["start"])
        return self.env.reset(seed=seed, options=options)


def display_env(
    hardware, place_url: str | None = None, config: Mapping | None = None, env_id: str = HARDWARE_ENV_ID
) -> gym.Env:
    """The hardware env ``env_id`` (default the position task's) on ``hardware`` (a config file, dict or
    HardwareConfig)."""
    from shapeball_env.hardware.hardware_config import load_hardware_config

    hw = load_hardware_config(hardware)
    if place_url:
        d = hw.to_dict()
        d["reset"]["mode"] = "wait"
        hw = load_hardware_config(d)
    env = gym.make(env_id, hardware=hw, config=dict(config or {}))
    return PlaceAtStart(env, place_url) if place_url else env


def host_sensing(hardware) -> dict[str, Any]:
    """What the host knows of its own sensing: its tracker's velocities come from the paper's filter
    at the camera's rate (Eqs. 26-28), so the simulator should filter at that rate too (where the rate
    fits the simulators' physics rates; else nothing)."""
    from shapeball_env.config import rates_for_period
    from shapeball_env.hardware.hardware_config import load_hardware_config

    hw = load_hardware_config(hardware)
    fps = hw.camera.fps
    period = hw.display_config().control_period_s
    if not fps:
        return {}
    rates = rates_for_period(period)
    if any(abs(r / fps - round(r / fps)) > 1e-6 for r in (rates["physics_hz"], rates["analytic_hz"])):
        return {}
    return {"velocity_filter": True, "camera_hz": float(fps)}


# -- stage 1: record --------------------------------------------------------------------------------
def record_options(n: int, rows: int = 10, cols: int = 10, margin_px: float = 1.5) -> list[dict]:
    """Reset options of ``n`` episodes of each kind in ``RECORD_DESIGN`` (kind-major): the field's
    speed, and a start ``margin_px`` in from a corner with the field along the diagonal to the opposite
    one (the longest path on the surface), the corners taken in turn."""
    corners = [(0, 0), (1, 1), (0, 1), (1, 0)]
    out = []
    for speed, _ in RECORD_DESIGN:
        for i in range(n):
            fx, fy = corners[i % 4]
            start = np.array([margin_px + fx * (rows - 2 * margin_px), margin_px + fy * (cols - 2 * margin_px)])
            to = np.array([rows, cols], float) - start
            out.append(
                {
                    "speed": speed,
                    "angle": float(np.arctan2(to[1] - start[1], to[0] - start[0])),
                    "start": [start.tolist()],
                }
            )
    return out


def record(env: gym.Env, folder: Path, cfg: LoopConfig, log: Callable[[str], None] = print) -> list[Path]:
    """Stage 1: ``RECORD_DESIGN``'s episodes on ``env`` (a velocity-field env), saved as
    ``folder/episode_XXX.npz`` (kept ones are not rerun)."""
    from shapeball_env.evaluation.harness import record_episode
    from shapeball_env.evaluation.policies import load_policy

    folder.mkdir(parents=True, exist_ok=True)
    display = env.unwrapped.display.config
    steps = max(1, round(cfg.record_s / display.control_period_s))
    options = record_options(cfg.record_episodes, display.rows, display.cols)
    kinds = [policy for _, policy in RECORD_DESIGN for _ in range(cfg.record_episodes)]
    policies = {name: load_policy(name, env) for _, name in RECORD_DESIGN}
    paths = []
    for i, (opts, name) in enumerate(zip(options, kinds)):
        path = folder / f"episode_{i:03d}.npz"
        if not path.exists():
            traj = record_episode(env, policies[name], cfg.seed + i, opts, max_steps=steps, meta={"policy": name})
            traj.save(path)
            log(f"record: episode {i} ({name}, field {opts['speed']:g} pixel/s, {traj.n_steps} steps) -> {path}")
        paths.append(path)
    return paths


# -- stage 2: fit -----------------------------------------------------------------------------------
def fit_recordings(folder: Path, out: Path, cfg: LoopConfig) -> dict[str, Any]:
    """Stage 2: ``sysid.fit`` on the recordings in ``folder``; writes ``out/config.json`` and
    ``out/fit.json``; returns the fit (values, sigma, residuals, config)."""
    from shapeball_env.sysid import fit
    from shapeball_env.sysid.recordings import load_recordings

    result = fit(load_recordings(folder), window_steps=cfg.window_steps, evals=cfg.fit_evals)
    fitted = {"values": result.values, "sigma": result.sigma, "residuals": result.residuals, "config": result.config()}
    out.mkdir(parents=True, exist_ok=True)
    write_text_atomically(out / "config.json", json.dumps(result.config(), indent=1) + "\n")
    write_text_atomically(out / "fit.json", json.dumps(_finite(fitted), indent=1) + "\n")
    return fitted


def load_fit(out: Path) -> dict[str, Any]:
    fitted = json.loads((out / "fit.json").read_text())
    fitted["sigma"] = {k: math.inf if v is None else v for k, v in fitted["sigma"].items()}
    return fitted


# -- stage 3: train ---------------------------------------------------------------------------------
def randomization_ranges(values: Mapping[str, float], sigma: Mapping[str, float], sigmas: float) -> dict:
    """[value - k sigma, value + k sigma] per fitted parameter domain randomisation can vary, within its
    allowed range; parameters without a finite, positive sigma (unidentified, or fixed) stay at the fit."""
    out = {}
    for name, value in values.items():
        s = sigma.get(name, math.nan)
        if name not in RANDOMIZABLE or not (math.isfinite(s) and s > 0) or sigmas <= 0:
            continue
        lo_ok, hi_ok = RANDOMIZABLE[name]
        lo, hi = max(lo_ok, value - sigmas * s), min(hi_ok, value + sigmas * s)
        if hi > lo:
            out[name] = [float(lo), float(hi)]
    return out


def fit_noise(fitted: Mapping[str, Any]) -> dict[str, float]:
    """The sensing section that adds, as camera noise (pixel), the position error the fit left
    unexplained (``residuals["positions_rms_px"]``: the tracker's noise and what the model misses), so
    a policy randomised around the fit does not count on positions more exact than the display gives;
    empty where the fit has no such residual."""
    rms = float(fitted.get("residuals", {}).get("positions_rms_px") or 0.0)
    return {"noise_px": rms} if math.isfinite(rms) and rms > 0 else {}


def train_config(physics: Mapping | None, sensing: Mapping, ranges: Mapping | None = None) -> dict[str, Any]:
    """The env config to train under: ``physics`` (an env config's display / sensing sections, e.g.
    sysid's; None: the default physics), the host's ``sensing`` over it, randomisation ``ranges``."""
    physics = dict(physics or {})
    display = dict(physics.get("display", {}))
    if ranges:
        display["randomization"] = dict(ranges)
    out = {k: v for k, v in physics.items() if k not in ("display", "sensing")}
    return _finite({**out, "display": display, "sensing": {**physics.get("sensing", {}), **sensing}})


def randomised_config(fitted: Mapping[str, Any], sensing: Mapping, sigmas: float) -> tuple[dict[str, Any], dict]:
    """The config a policy randomised around ``fitted`` trains under, and its randomisation ranges:
    +- ``sigmas`` x sysid's sigma (``randomization_ranges``), the host's ``sensing`` with the fit's
    unexplained position error as camera noise (``fit_noise``)."""
    ranges = randomization_ranges(fitted["values"], fitted["sigma"], sigmas)
    return train_config(fitted["config"], {**sensing, **fit_noise(fitted)}, ranges), ranges


def on_pybullet(config: Mapping) -> dict[str, Any]:
    """``config`` (a training config) as the simulated display the scores use: on PyBullet (a fit names
    the analytic backend it was replayed on), at the centre of its randomisation (none)."""
    display = {k: v for k, v in config.get("display", {}).items() if k != "randomization"}
    return {**config, "backend": "pybullet", "display": display}


def train_policy(
    config: Mapping,
    run_dir: Path,
    cfg: LoopConfig,
    log: Callable[[str], None] = print,
    init: str | Path | None = None,
) -> Path:
    """Stage 3: PPO (repulsor action, ``ppo_batched.yml``) on the analytic backend under env
    ``config`` for ``cfg.train_timesteps`` steps, from scratch or, warm-started, from the SB3 zip
    ``init`` (a policy trained in simulation before: the run starts at its checkpoint and goes on
    under ``config``); resumes a run folder that holds checkpoints; returns ``run_dir`` once
    ``model.zip`` is there."""
    from . import hyperparams as hpmod
    from .train import RunSpec, latest_checkpoint, resume, save_config, train, zip_timesteps

    if (run_dir / "model.zip").exists():
        return run_dir
    if latest_checkpoint(run_dir) is not None:
        log(f"train: resuming {run_dir}")
        resume(run_dir)
        return run_dir
    yml = str(Path(hpmod.__file__).parent / "ppo_batched.yml")
    hp = hpmod.load("ppo", ENV_ID, yml)
    env_kwargs = dict(hp.get("env_kwargs") or {})
    env_kwargs["config"] = {**(env_kwargs.get("config") or {}), **config}
    n_envs = min(cfg.n_envs, cfg.train_timesteps)
    n_steps = max(1, min(int(hp.get("n_steps", 64)), cfg.train_timesteps // n_envs))
    done = 0 if init is None else zip_timesteps(Path(init))
    spec = RunSpec(
        algo="ppo",
        env_id=ENV_ID,
        seed=cfg.seed,
        n_timesteps=done + cfg.train_timesteps,
        overrides={
            "env_kwargs": env_kwargs,
            "n_steps": n_steps,
            "batch_size": min(int(hp.get("batch_size", 1024)), n_steps * n_envs),
        },
        hyperparams_file=yml,
        backend="analytic",
        n_envs=n_envs,
        eval_freq=max(cfg.train_timesteps // 10, n_envs),
        n_eval_episodes=32,
        checkpoint_freq=max(cfg.train_timesteps // 5, n_envs),
    )
    if init is None:
        log(f"train: {cfg.train_timesteps} steps into {run_dir}")
        train(spec, run_dir)
        return run_dir
    log(f"train: {cfg.train_timesteps} steps from {init} ({done} steps) into {run_dir}")
    (run_dir / "checkpoints").mkdir(parents=True, exist_ok=True)
    save_config(spec.resolve(), run_dir)
    shutil.copyfile(init, run_dir / "checkpoints" / f"model_{done}_steps.zip")
    resume(run_dir)
    return run_dir


# -- stage 4: score ---------------------------------------------------------------------------------
def paper_trials(cfg: LoopConfig) -> list[dict]:
    """The paper's position trials (Fig. 5a): start (2, 8) +- 0.1 pixel, goal (8, 2)."""
    from shapeball_env.evaluation.paper_experiments import position_start_options

    return position_start_options(cfg.seed + 1000, cfg.eval_trials)


def score(policy, env: gym.Env, cfg: LoopConfig, folder: Path | None = None, name: str = "policy") -> dict:
    """The harness's metrics and the paper's position criteria of ``policy`` on ``env`` over the
    paper's trials; saved into ``folder`` (results.md/csv/json, trajectories) when given."""
    from shapeball_env.evaluation.harness import evaluate
    from shapeball_env.evaluation.paper import criteria
    from shapeball_env.evaluation.paper_experiments import TaskFacts, experiments, runs_of

    period = env.unwrapped.display.config.control_period_s
    steps = max(1, round(cfg.eval_s / period))
    options = paper_trials(cfg)
    result = evaluate(
        {name: policy}, env, len(options), cfg.seed + 1000, options=options, max_steps=steps, progress=False
    )
    exp = experiments(cfg.seed + 1000, trials={"position": cfg.eval_trials}, goal_s=cfg.eval_s)["position"]
    runs = runs_of(result.trajectories[name], steps, 1, period)
    values = exp.values({"position": runs}, TaskFacts.of(env.unwrapped.task))
    summary = result.summary[name]
    out = {
        "success_rate": summary.get("success_rate", summary.get("success")),
        "time_to_goal_s": summary.get("time_to_goal"),
        "final_distance_px": summary.get("final_distance"),
        "paper": criteria(values),
        "paper_passed": sum(c["pass"] for c in criteria(values)),
        "trials": len(options),
        "trial_s": cfg.eval_s,
    }
    if folder is not None:
        result.save(folder, plots=False)
        write_text_atomically(folder / "score.json", json.dumps(_finite(out), indent=1) + "\n")
    return out


def scored(folder: Path, run: Callable[[], dict]) -> dict:
    """The score kept in ``folder`` or, missing, ``run()``'s (which saves it)."""
    path = folder / "score.json"
    return json.loads(path.read_text()) if path.exists() else run()


# -- the loop ---------------------------------------------------------------------------------------
def run_loop(
    hardware,
    out: str | Path,
    cfg: LoopConfig = LoopConfig(),
    place_url: str | None = None,
    log: Callable[[str], None] = print,
    init: str | Path | None = None,
) -> dict:
    """Every stage on ``hardware`` into the run folder ``out`` (``init``: an SB3 zip to warm-start the
    training from); returns (and writes) ``summary.json``."""
    from shapeball_env.hardware.hardware_config import load_hardware_config

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    hw = load_hardware_config(hardware)
    meta = {"loop": asdict(cfg), "place_url": bool(place_url), "init": None if init is None else str(init)}
    write_text_atomically(out / "loop.json", json.dumps(meta, indent=1))
    times: dict[str, float] = {}
    t = time.monotonic()
    env = display_env(hw, place_url, env_id=RECORD_ENV_ID)
    try:
        record(env, out / "record", cfg, log)
    finally:
        env.close()
    times["record_s"] = time.monotonic() - t
    t = time.monotonic()
    fitted = (
        load_fit(out / "fit")
        if (out / "fit" / "fit.json").exists()
        else fit_recordings(out / "record", out / "fit", cfg)
    )
    log(
        "fit: "
        + ", ".join(f"{k} {v:.4g} +- {fitted['sigma'].get(k, math.nan):.2g}" for k, v in fitted["values"].items())
    )
    times["fit_s"] = time.monotonic() - t
    t = time.monotonic()
    config, ranges = randomised_config(fitted, host_sensing(hw), cfg.sigmas)
    (out / "train").mkdir(exist_ok=True)
    write_text_atomically(out / "train" / "env_config.json", json.dumps(config, indent=1) + "\n")
    run_dir = train_policy(config, out / "train", cfg, log, init)
    times["train_s"] = time.monotonic() - t
    t = time.monotonic()
    task_config = {k: v for k, v in config.items() if k in TASK_KEYS}
    scores: dict[str, dict] = {"display": {}, "sim": {}}
    policies = {"apf": "apf", "trained": str(run_dir)}
    env = display_env(hw, place_url, task_config)
    try:
        for name, spec in policies.items():
            folder = out / "scores" / f"display_{name}"
            scores["display"][name] = scored(folder, lambda s=spec, f=folder, n=name: score(s, env, cfg, f, n))
            log(f"score: {name} on the display: success {scores['display'][name]['success_rate']}")
    finally:
        env.close()
    sim = gym.make(ENV_ID, config=on_pybullet(config))
    try:
        for name, spec in policies.items():
            folder = out / "scores" / f"sim_{name}"
            scores["sim"][name] = scored(folder, lambda s=spec, f=folder, n=name: score(s, sim, cfg, f, n))
    finally:
        sim.close()
    times["score_s"] = time.monotonic() - t
    summary = {"fit": fitted, "randomization": ranges, "scores": scores, "wall_s": times}
    write_text_atomically(out / "summary.json", json.dumps(_finite(summary), indent=1) + "\n")
    return summary


def _finite(x):
    """JSON-safe: inf and nan as None."""
    if isinstance(x, dict):
        return {k: _finite(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_finite(v) for v in x]
    if isinstance(x, (float, np.floating)):
        return float(x) if math.isfinite(x) else None
    if isinstance(x, (np.integer, np.bool_)):
        return x.item()
    return x
