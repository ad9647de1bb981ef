"""Sim-to-real on the emulator: three hidden physical models, the loop of ``agents.sim2real`` on each.

Each hidden model (``MODELS``) differs from the default physics the way the paper's display does: a
camera latency, the paper's fast actuator with almost no rolling losses, a spread of actuator gains
with a slower lag. The latency is 0.115 s, under the APF's alpha (0.25 s): from a loop delay of
0.15 s on, the APF lost the ball on every paper trial we ran (PyBullet and analytic), leaving nothing
to compare. The emulator (lock-step, so the machine's load does not matter) simulates it on
PyBullet and tells the host nothing of it. Per model: record the APF, fit with sysid, then score on
the emulator, over the paper's position trials (Fig. 5a), (a) the APF, (b) PPO trained on the default
physics (benchmarks/results/sim_to_real_base, a 3M-step ShapeBall-v0 run), (c) (b) trained on under the
fitted physics, (d) (b) trained on with randomisation +- 2 sigma around the fit and camera noise as
large as the position error the fit left unexplained (``agents.sim2real.fit_noise``); (b)-(d) are also
scored in simulation (PyBullet) on the physics they were trained for (the fitted point for (d)).

    python benchmarks/sim_to_real.py model NAME [--steps N] # one hidden model's loop, (c) and (d) N steps on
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
DEFAULT_MODEL = RESULTS / "sim_to_real_base" / "model.zip"  # (b): default physics, 3M steps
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
    record_episodes=1,  # of each kind in agents.sim2real.RECORD_DESIGN
    record_s=4.0,
    fit_evals=60,
    train_timesteps=2_000_000,  # on top of (b)'s 2.1M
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


def run_model(name: str, steps: int, oracle: bool = False) -> None:
    """One hidden model: record, fit, train (c) and (d) ``steps`` env steps on from (b), score (a)-(d)
    on the emulator and in simulation; ``oracle``: also (e), trained on the hidden physics itself (what
    a perfect fit would give; not part of the loop)."""
    import gymnasium as gym

    from agents import sim2real as S
    from shapeball_env.hardware.emulator.device import DeviceEmulator, EmulatorConfig, host_config

    log, out, cfg = _log(name), WORK / name, _cfg(train_timesteps=steps)
    tuned = out / f"ft{steps}"
    emu = DeviceEmulator(EmulatorConfig(lockstep=True, physics=MODELS[name], seed=7, watchdog_s=2.0))
    place_url = emu.server.url + "/place"
    walls_file = out / "wall_s.json"
    walls: dict[str, float] = json.loads(walls_file.read_text()) if walls_file.exists() else {}

    def timed(key: str, t0: float) -> None:  # kept from the run that did the work
        if time.monotonic() - t0 > 1.0:
            walls[key] = time.monotonic() - t0
            walls_file.write_text(json.dumps(walls, indent=1))

    try:
        hw = host_config(emu)
        t = time.monotonic()
        env = S.display_env(hw, place_url, env_id=S.RECORD_ENV_ID)
        try:
            S.record(env, out / "record", cfg, log)
        finally:
            env.close()
        timed("record", t)
        t = time.monotonic()
        fit_dir = out / "fit"
        fitted = (
            S.load_fit(fit_dir) if (fit_dir / "fit.json").exists() else S.fit_recordings(out / "record", fit_dir, cfg)
        )
        timed("fit", t)
        log("fit: " + json.dumps(S._finite(fitted["values"])))
        sensing = S.host_sensing(hw)
        randomised, ranges = S.randomised_config(fitted, sensing, SIGMAS)  # what the loop's (d) trains under
        configs = {"fitted": S.train_config(fitted["config"], sensing), "randomised": randomised}
        truth = S.train_config(MODELS[name], sensing)  # the hidden physics, which the loop never sees
        if oracle:
            configs["oracle"] = truth
        runs = {}
        for key, config in configs.items():
            t = time.monotonic()
            runs[key] = S.train_policy(config, tuned / f"train_{key}", cfg, log, init=DEFAULT_MODEL)
            timed(f"train_{key}_{steps}", t)
        policies = {"apf": "apf", "default": str(DEFAULT_MODEL), **{k: str(v) for k, v in runs.items()}}
        where = {"apf": out, "default": out, "fitted": tuned, "randomised": tuned, "oracle": tuned}
        scores: dict = {"emulator": {}, "sim": {}}
        task = {k: v for k, v in configs["fitted"].items() if k in S.TASK_KEYS}
        t = time.monotonic()
        env = S.display_env(hw, place_url, task)
        try:
            for key, spec in policies.items():
                folder = where[key] / "scores" / f"emulator_{key}"
                scores["emulator"][key] = S.scored(folder, lambda s=spec, f=folder, k=key: S.score(s, env, cfg, f, k))
                log(f"emulator {key}: success {scores['emulator'][key]['success_rate']}")
        finally:
            env.close()
        timed(f"score_emulator_{steps}", t)
        fitted_sim = S.on_pybullet(configs["fitted"])  # on PyBullet, as the emulator
        sim_physics = {
            "default": S.train_config(None, sensing),
            "fitted": fitted_sim,
            "randomised": fitted_sim,  # its simulated score: on the fitted point it is centred on
            "apf": fitted_sim,
            "oracle": truth,
        }
        for place, physics in (("sim", sim_physics), ("sim_hidden", dict.fromkeys(policies, truth))):
            scores[place] = {}
            for key, spec in policies.items():
                folder = where[key] / "scores" / f"{place}_{key}"
                sim = gym.make(S.ENV_ID, config=physics[key])
                try:
                    scores[place][key] = S.scored(
                        folder, lambda s=spec, f=folder, k=key, e=sim: S.score(s, e, cfg, f, k)
                    )
                finally:
                    sim.close()
                log(f"{place} {key}: success {scores[place][key]['success_rate']}")
    finally:
        emu.close()
    summary = {"hidden": MODELS[name], "fit": fitted, "randomization": ranges, "scores": scores, "steps": steps}
    (tuned / "summary.json").write_text(json.dumps(S._finite(summary), indent=1) + "\n")
    log(f"done ({steps} fine-tuning steps)")


# -- the report -------------------------------------------------------------------------------------
LABELS = {
    "apf": "(a) APF",
    "default": "(b) PPO, default physics",
    "fitted": "(c) (b) + the fitted physics",
    "randomised": "(d) (b) + randomised around the fit",
    "oracle": "(e) (b) + the hidden physics (oracle, outside the loop)",
}


def _held(score: dict) -> float:
    return next((c["value"] for c in score["paper"] if c["name"] == "position_held"), math.nan)


def _f(x) -> str:
    return "n/a" if x is None or (isinstance(x, float) and not math.isfinite(x)) else f"{x:.2f}"


def _budgets(name: str) -> dict[int, dict]:
    """fine-tuning steps -> that run's summary, for the budgets run on model ``name``."""
    found = {}
    for path in (WORK / name).glob("ft*/summary.json"):
        found[int(path.parent.name[2:])] = json.loads(path.read_text())
    return dict(sorted(found.items()))


def _brief(scores: dict) -> dict:
    """place -> policy -> success, time to goal (s), final distance (pixel) and the paper's criteria."""
    keep = ("success_rate", "time_to_goal_s", "final_distance_px")
    return {
        place: {p: {**{k: v[k] for k in keep}, **{c["name"]: c["value"] for c in v["paper"]}} for p, v in by.items()}
        for place, by in scores.items()
    }


def _met(ok: bool) -> str:
    return "met" if ok else "not met"


def _target(em: dict, sim: dict) -> dict:
    d_em, d_sim, apf = em["randomised"]["success_rate"], sim["randomised"]["success_rate"], em["apf"]["success_rate"]
    return {
        "d_emulator": d_em,
        "d_simulated": d_sim,
        "apf_emulator": apf,
        "d_within_10pct_of_sim": bool(abs(d_em - d_sim) <= 0.1 * max(d_sim, 1e-9)),
        "d_at_least_apf": bool(d_em >= apf),
        "gain_c_minus_b": em["fitted"]["success_rate"] - em["default"]["success_rate"],
        "gain_d_minus_c": em["randomised"]["success_rate"] - em["fitted"]["success_rate"],
    }


def report() -> None:
    models = {n: _budgets(n) for n in MODELS if _budgets(n)}
    lines = [
        "# Sim-to-real on the emulator: record, identify, train, deploy",
        "",
        "`python benchmarks/sim_to_real.py model NAME --steps N` (each of "
        + ", ".join(MODELS)
        + "), then `... report`. The emulator runs in lock-step (the host's commands are its clock) on PyBullet "
        "(fast preset) under a physical model the host is not told. Scores: the paper's position trials "
        f"(Fig. 5a: start (2, 8) +- 0.1 pixel, goal (8, 2); {BUDGET['eval_trials']} trials of "
        f"{BUDGET['eval_s']:g} s, the same for every policy): success (within 0.5 pixel at the end) and the "
        "paper's criterion position_held (reached 0.5 pixel and stayed within 1 pixel), fractions of trials. "
        "Simulated: the same trials on PyBullet (default preset) under the physics the policy was trained "
        "for ((b): the default; (c), (d): the fitted point; the APF: the fitted point); simulated on the "
        "hidden physics: the same on PyBullet under the emulator's hidden model, which the loop never sees "
        "(it tells whether a gap is the fit's or the rest of the way: camera, tracker, skin resolution). "
        "The latency model's 0.115 s is under the APF's alpha (0.25 s): from a loop delay of 0.15 s on, the "
        "APF lost the ball on every paper trial we ran.",
        "",
        f"Budgets: APF recording {BUDGET['record_episodes']} episode of each kind of agents/sim2real.RECORD_DESIGN "
        f"x {BUDGET['record_s']:g} s; sysid with "
        f"{BUDGET['fit_evals']} objective evaluations per delay / camera shift; PPO (repulsor action, "
        "agents/hyperparams/ppo_batched.yml, analytic backend, 256 worlds, seed 0, one seed per policy): (b) "
        "the default-physics model of benchmarks/results/sim_to_real_base (the best of a 3M-step ShapeBall-v0 run, "
        "at 2.1M steps), "
        "(c) and (d) trained on from it for the fine-tuning steps given; randomisation +- "
        f"{SIGMAS:g} sigma of sysid's reported uncertainty, with camera noise at the fit's unexplained position "
        "error (`positions_rms_px`). The machine was shared (2 cores, several jobs); "
        "lock-step makes the scores independent of that.",
        "",
        "| hidden model | fine-tuning steps | (a) APF | (b) | (c) | (d) | (d) simulated | (d) within 10 % of simulated "
        "| (d) >= APF | (e) oracle | (e) simulated |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    out: dict = {"budget": BUDGET, "sigmas": SIGMAS, "models": {}}
    details: list[str] = []
    earlier = _earlier_models(set(models))
    for name, budgets in models.items():
        first = next(iter(budgets.values()))
        fit = first["fit"]
        details += [f"## {name}", "", f"Hidden physics: `{json.dumps(first['hidden'])}`.", ""]
        details += [
            "Fit: "
            + ", ".join(f"{k} {_f(v)} +- {_f(fit['sigma'].get(k))}" for k, v in fit["values"].items())
            + f". Randomised: `{json.dumps(first['randomization'])}`.",
            "",
            "| policy | fine-tuning steps | emulator success | emulator held | simulated success | simulated held "
            "| success simulated on the hidden physics |",
            "|---|---|---|---|---|---|---|",
        ]
        out["models"][name] = {
            "hidden": first["hidden"],
            "fit": {k: fit[k] for k in ("values", "sigma", "residuals")},
            "randomization": first["randomization"],
        }
        for key in ("apf", "default"):
            em, sim = first["scores"]["emulator"][key], first["scores"]["sim"][key]
            hidden = first["scores"].get("sim_hidden", {}).get(key, {}).get("success_rate")
            details.append(
                f"| {LABELS[key]} | - | {_f(em['success_rate'])} | {_f(_held(em))} | "
                f"{_f(sim['success_rate'])} | {_f(_held(sim))} | {_f(hidden)} |"
            )
        for steps, s in budgets.items():
            em, sim = s["scores"]["emulator"], s["scores"]["sim"]
            for key in [k for k in ("fitted", "randomised", "oracle") if k in em]:
                hidden = s["scores"].get("sim_hidden", {}).get(key, {}).get("success_rate")
                details.append(
                    f"| {LABELS[key]} | {steps:,} | {_f(em[key]['success_rate'])} | {_f(_held(em[key]))} | "
                    f"{_f(sim[key]['success_rate'])} | {_f(_held(sim[key]))} | {_f(hidden)} |"
                )
            t = _target(em, sim)
            lines.append(
                f"| {name} | {steps:,} | {_f(t['apf_emulator'])} | {_f(em['default']['success_rate'])} | "
                f"{_f(em['fitted']['success_rate'])} | {_f(t['d_emulator'])} | {_f(t['d_simulated'])} | "
                f"{_met(t['d_within_10pct_of_sim'])} | {_met(t['d_at_least_apf'])} | "
                f"{_f(em.get('oracle', {}).get('success_rate'))} | {_f(sim.get('oracle', {}).get('success_rate'))} |"
            )
            out["models"][name][f"ft{steps}"] = {"scores": _brief(s["scores"]), "target": t}
        details += [""]
        for steps in budgets:
            t = out["models"][name][f"ft{steps}"]["target"]
            details.append(
                f"- {steps:,} steps: emulator success gained by identification (c) - (b) {t['gain_c_minus_b']:+.2f}, "
                f"by randomisation (d) - (c) {t['gain_d_minus_c']:+.2f}."
            )
        walls = WORK / name / "wall_s.json"
        if walls.exists():
            w = json.loads(walls.read_text())
            details.append("- Wall (s, shared machine): " + ", ".join(f"{k} {v:.0f}" for k, v in w.items()) + ".")
            out["models"][name]["wall_s"] = w
        details.append("")
    for name, kept in earlier.items():  # not rerun here: the rows of the run that wrote the results last
        out["models"][name] = {**kept, "earlier_run": True}
        for key, run in kept.items():
            if key.startswith("ft"):
                em, t = run["scores"]["emulator"], run["target"]
                lines.append(
                    f"| {name} (earlier run) | {int(key[2:]):,} | {_f(t['apf_emulator'])} | "
                    f"{_f(em['default']['success_rate'])} | {_f(em['fitted']['success_rate'])} | "
                    f"{_f(t['d_emulator'])} | {_f(t['d_simulated'])} | {_met(t['d_within_10pct_of_sim'])} | "
                    f"{_met(t['d_at_least_apf'])} | {_f(em.get('oracle', {}).get('success_rate'))} | "
                    f"{_f(run['scores']['sim'].get('oracle', {}).get('success_rate'))} |"
                )
        fit = kept["fit"]
        details += [
            f"## {name} (earlier run)",
            "",
            f"Hidden physics: `{json.dumps(kept['hidden'])}`. Not rerun since the loop records sysid's design and "
            "sysid fits each window's start velocity (this run recorded 8 position episodes of 6 s and its fit "
            "started from the tracker's filtered velocity). Fit: "
            + ", ".join(f"{k} {_f(v)} +- {_f(fit['sigma'].get(k))}" for k, v in fit["values"].items())
            + ".",
            "",
        ]
    missing = [n for n in MODELS if n not in models and n not in earlier]
    lines += [
        "",
        "(a)-(e): emulator success; (e), outside the loop: (b) trained on under the hidden physics itself, what "
        "a perfect fit would give. Per model below: the paper's criterion, the fit, each policy on the hidden "
        "physics in simulation.",
        "",
    ]
    if missing:
        lines += [f"Not run yet: {', '.join(missing)}.", ""]
    (RESULTS / "sim_to_real.md").write_text("\n".join(lines + details))
    (RESULTS / "sim_to_real.json").write_text(json.dumps(out, indent=1) + "\n")
    print("\n".join(lines + details))


def _earlier_models(rerun: set[str]) -> dict:
    """The models of the results file's last run that have no run folder here (kept in the report)."""
    path = RESULTS / "sim_to_real.json"
    if not path.exists():
        return {}
    kept = json.loads(path.read_text()).get("models", {})
    return {n: m for n, m in kept.items() if n in MODELS and n not in rerun}


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("what", choices=["model", "report"])
    ap.add_argument("name", nargs="?", choices=sorted(MODELS))
    ap.add_argument(
        "--steps", type=int, default=BUDGET["train_timesteps"], help="fine-tuning env steps of (c) and (d) from (b)"
    )
    ap.add_argument("--oracle", action="store_true", help="also (e): (b) trained on under the hidden physics")
    args = ap.parse_args(argv)
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    os.environ.setdefault("NUMBA_NUM_THREADS", "1")
    if args.what == "model":
        if args.name is None:
            ap.error(f"model needs a NAME, one of {sorted(MODELS)}")
        run_model(args.name, args.steps, args.oracle)
    else:
        report()


if __name__ == "__main__":
    main()
