"""Sim-to-real on the emulator: three hidden physical models, the loop of ``agents.sim2real`` on each.

Each hidden model (``MODELS``) differs from the default physics the way the paper's display does: a
camera latency, the paper's fast actuator with almost no rolling losses, a spread of actuator gains
with a slower lag. The emulator (lock-step, so the machine's load does not matter) simulates it on
PyBullet and tells the host nothing of it. Per model: record the APF, fit with sysid, then score on
the emulator, over the paper's position trials (Fig. 5a), (a) the APF, (b) PPO trained on the default
physics (the kept ShapeBall model of benchmarks/results/rl, 3M steps), (c) (b) trained on under the
fitted physics, (d) (b) trained on with randomisation +- 2 sigma around the fit; (b)-(d) are also
scored in simulation (PyBullet) on the physics they were trained for (the fitted point for (d)).

    python benchmarks/sim_to_real.py model NAME             # one hidden model's loop
    python benchmarks/sim_to_real.py report                 # benchmarks/results/sim_to_real.{md,json}

Every stage keeps its files under runs/sim_to_real/ (git-ignored) and is skipped when they are there,
so an interrupted run continues; progress goes to runs/sim_to_real/<name>/progress.log.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import time
from pathlib import Path

WORK = Path("runs/sim_to_real")
RESULTS = Path(__file__).resolve().parent / "results"
DEFAULT_MODEL = RESULTS / "rl" / "models" / "ShapeBall-v0" / "ppo_repulsor.zip"  # (b): default physics, 3M steps
MODELS = {
    "latency": {"sensing": {"latency_s": 0.115, "noise_px": 0.01}},
    "low_losses": {
        "display": {
            "actuator_tau_s": 0.0053,
            "actuator_max_rate_mm_s": 440.0,
            "dissipation": {"rolling_resistance_mm": 0.003, "damping_per_s": 0.011},
        }
    },
    "gain_spread": {"display": {"gain_spread": 0.15, "actuator_tau_s": 0.06}},
}
BUDGET = dict(
    record_episodes=8,
    record_s=6.0,
    fit_evals=60,
    train_timesteps=500_000,  # on top of (b)'s 3M
    n_envs=256,
    eval_trials=10,
    eval_s=10.0,
)
SIGMAS = 2.0


def _log(name: str):
    path = WORK / name / "progress.log"
    path.parent.mkdir(parents=True, exist_ok=True)

    def log(message: str) -> None:
        with open(path, "a") as f:
            f.write(f"{time.strftime('%H:%M:%S')} {message}\n")
        print(f"{name}: {message}", flush=True)

    return log


def _cfg(**kw):
    from agents.sim2real import LoopConfig

    return LoopConfig(**{**BUDGET, **kw})


def run_model(name: str) -> None:
    """One hidden model: record, fit, train (c) and (d), score (a)-(d) on the emulator and in simulation."""
    import gymnasium as gym

    from agents import sim2real as S
    from shapeball_env.hardware.emulator.device import DeviceEmulator, EmulatorConfig, host_config

    log, out, cfg = _log(name), WORK / name, _cfg()
    emu = DeviceEmulator(EmulatorConfig(lockstep=True, physics=MODELS[name], seed=7, watchdog_s=2.0))
    place_url = emu.server.url + "/place"
    walls: dict[str, float] = {}
    try:
        hw = host_config(emu)
        t = time.monotonic()
        env = S.display_env(hw, place_url)
        try:
            S.record(env, out / "record", cfg, log)
        finally:
            env.close()
        walls["record_s"] = time.monotonic() - t
        t = time.monotonic()
        fit_dir = out / "fit"
        fitted = (
            S.load_fit(fit_dir) if (fit_dir / "fit.json").exists() else S.fit_recordings(out / "record", fit_dir, cfg)
        )
        walls["fit_s"] = time.monotonic() - t
        log("fit: " + json.dumps(S._finite(fitted["values"])))
        sensing = S.host_sensing(hw)
        ranges = S.randomization_ranges(fitted["values"], fitted["sigma"], SIGMAS)
        configs = {
            "fitted": S.train_config(fitted["config"], sensing),
            "randomised": S.train_config(fitted["config"], sensing, ranges),
        }
        runs = {}
        for key, config in configs.items():
            t = time.monotonic()
            runs[key] = S.train_policy(config, out / f"train_{key}", cfg, log, init=DEFAULT_MODEL)
            walls[f"train_{key}_s"] = time.monotonic() - t
        default = DEFAULT_MODEL
        policies = {
            "apf": "apf",
            "default": str(default),
            "fitted": str(runs["fitted"]),
            "randomised": str(runs["randomised"]),
        }
        scores: dict = {"emulator": {}, "sim": {}}
        task = {k: v for k, v in configs["fitted"].items() if k in S.TASK_KEYS}
        t = time.monotonic()
        env = S.display_env(hw, place_url, task)
        try:
            for key, spec in policies.items():
                folder = out / "scores" / f"emulator_{key}"
                scores["emulator"][key] = S.scored(folder, lambda s=spec, f=folder, k=key: S.score(s, env, cfg, f, k))
                log(f"emulator {key}: success {scores['emulator'][key]['success_rate']}")
        finally:
            env.close()
        walls["score_emulator_s"] = time.monotonic() - t
        t = time.monotonic()
        sim_physics = {
            "default": S.train_config(None, sensing),
            "fitted": configs["fitted"],
            "randomised": configs["fitted"],  # its simulated score: on the fitted point it is centred on
            "apf": configs["fitted"],
        }
        for key, spec in policies.items():
            folder = out / "scores" / f"sim_{key}"
            sim = gym.make(S.ENV_ID, config=sim_physics[key])
            try:
                scores["sim"][key] = S.scored(folder, lambda s=spec, f=folder, k=key, e=sim: S.score(s, e, cfg, f, k))
            finally:
                sim.close()
            log(f"sim {key}: success {scores['sim'][key]['success_rate']}")
        walls["score_sim_s"] = time.monotonic() - t
    finally:
        emu.close()
    summary = {
        "hidden": MODELS[name],
        "fit": fitted,
        "randomization": ranges,
        "scores": scores,
        "wall_s": walls,
    }
    (out / "summary.json").write_text(json.dumps(S._finite(summary), indent=1) + "\n")
    log("done")


# -- the report -------------------------------------------------------------------------------------
LABELS = {
    "apf": "(a) APF",
    "default": "(b) PPO, default physics",
    "fitted": "(c) PPO, fitted physics",
    "randomised": "(d) PPO, randomised around the fit",
}


def _held(score: dict) -> float:
    return next((c["value"] for c in score["paper"] if c["name"] == "position_held"), math.nan)


def _f(x) -> str:
    return "n/a" if x is None or (isinstance(x, float) and not math.isfinite(x)) else f"{x:.2f}"


def report() -> None:
    models = {
        n: json.loads((WORK / n / "summary.json").read_text()) for n in MODELS if (WORK / n / "summary.json").exists()
    }
    lines = [
        "# Sim-to-real on the emulator: record, identify, train, deploy",
        "",
        "`python benchmarks/sim_to_real.py model NAME` (each of "
        + ", ".join(MODELS)
        + "), then `... report`. The emulator runs in lock-step (the host's commands are its clock) on PyBullet "
        "(fast preset) under a physical model the host is not told. Scores: the paper's position trials "
        f"(Fig. 5a: start (2, 8) +- 0.1 pixel, goal (8, 2); {BUDGET['eval_trials']} trials of "
        f"{BUDGET['eval_s']:g} s, the same for every policy): success (within 0.5 pixel at the end) and the "
        "paper's criterion position_held (reached 0.5 pixel and stayed within 1 pixel), fractions of trials.",
        "",
        f"Budgets: APF recording {BUDGET['record_episodes']} episodes x {BUDGET['record_s']:g} s; sysid with "
        f"{BUDGET['fit_evals']} objective evaluations per delay / camera shift; PPO (repulsor action, "
        f"agents/hyperparams/ppo_batched.yml): (b) the kept default-physics model (3M env steps), (c) and (d) "
        f"{BUDGET['train_timesteps']:,} more env steps from it on the analytic backend, {BUDGET['n_envs']} worlds, "
        "seed 0 (one seed per policy); randomisation +- {SIGMAS:g} sigma of sysid's "
        "reported uncertainty. The machine was shared (2 cores, several jobs); lock-step makes the scores "
        "independent of that.",
        "",
    ]
    out: dict = {"budget": BUDGET, "sigmas": SIGMAS, "models": {}}
    for name, s in models.items():
        em, sim = s["scores"]["emulator"], s["scores"]["sim"]
        fit = s["fit"]
        lines += [f"## {name}", "", f"Hidden physics: `{json.dumps(s['hidden'])}`.", ""]
        lines += [
            "Fit: "
            + ", ".join(f"{k} {_f(v)} +- {_f(fit['sigma'].get(k))}" for k, v in fit["values"].items())
            + f". Randomised: `{json.dumps(s['randomization'])}`.",
            "",
            "| policy | emulator success | emulator held | simulated success | simulated held |",
            "|---|---|---|---|---|",
        ]
        for key, label in LABELS.items():
            lines.append(
                f"| {label} | {_f(em[key]['success_rate'])} | {_f(_held(em[key]))} | "
                f"{_f(sim[key]['success_rate'])} | {_f(_held(sim[key]))} |"
            )
        gaps = {
            "(c) - (b)": em["fitted"]["success_rate"] - em["default"]["success_rate"],
            "(d) - (c)": em["randomised"]["success_rate"] - em["fitted"]["success_rate"],
        }
        d_em, d_sim, apf = (
            em["randomised"]["success_rate"],
            sim["randomised"]["success_rate"],
            em["apf"]["success_rate"],
        )
        within = d_sim > 0 and abs(d_em - d_sim) <= 0.1 * d_sim
        target = {"d_within_10pct_of_sim": bool(within), "d_at_least_apf": bool(d_em >= apf)}
        lines += [
            "",
            "Emulator success gained by each step: identification (c) - (b) "
            f"{gaps['(c) - (b)']:+.2f}; randomisation (d) - (c) {gaps['(d) - (c)']:+.2f}. "
            f"Target: (d) within 10 % of its simulated score: {'met' if within else 'not met'} "
            f"({_f(d_em)} vs {_f(d_sim)}); (d) at least the APF: {'met' if target['d_at_least_apf'] else 'not met'} "
            f"({_f(d_em)} vs {_f(apf)}). Wall: {json.dumps({k: round(v) for k, v in s['wall_s'].items()})} s.",
            "",
        ]
        out["models"][name] = {**s, "gaps": gaps, "target": target}
    missing = [n for n in MODELS if n not in models]
    if missing:
        lines += [f"Not run yet: {', '.join(missing)}.", ""]
    (RESULTS / "sim_to_real.md").write_text("\n".join(lines))
    (RESULTS / "sim_to_real.json").write_text(json.dumps(out, indent=1) + "\n")
    print("\n".join(lines))


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("what", choices=["model", "report"])
    ap.add_argument("name", nargs="?", choices=sorted(MODELS))
    args = ap.parse_args(argv)
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    os.environ.setdefault("NUMBA_NUM_THREADS", "1")
    if args.what == "model":
        if args.name is None:
            ap.error(f"model needs a NAME, one of {sorted(MODELS)}")
        run_model(args.name)
    else:
        report()


if __name__ == "__main__":
    main()
