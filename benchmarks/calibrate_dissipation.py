"""Fit the simulator's ball dissipation (and actuator lag) to the paper's step-response rise times.

    python benchmarks/calibrate_dissipation.py             # grid fit, then the acceptance checks
    python benchmarks/calibrate_dissipation.py --latency 0 0.2   # also with a sensing delay

Model parameters: ``Dissipation.rolling_resistance_mm`` b (mm), ``Dissipation.damping_per_s`` c (1/s),
``DisplayConfig.actuator_tau_s`` tau (s); optionally ``SensingConfig.latency_s`` L (s), reported
separately (the paper's alpha = 0.25 s compensates a loop delay that the plain simulator lacks).

Target (the paper, Sec. IV-A; only bounds are stated): the median 10-90 % rise time of the speed
along the field toward v (Eq. 29, n_theta = 0) is below b_v = 0.5 s for v = 2..7 pixel/s and below
0.9 s for v = 8. Per trial the rise time is t_90 - t_10; a trial that never reaches 90 % of v is
censored at (t_end - t_10), t_end its last on-surface sample. Residual per speed
e_v = max(0, median_v - b_v) (s); the fit minimises J = sqrt(mean_v e_v^2) over the grid (ties: the
larger b, then the larger c). The steady-speed ratio u_ss / v is reported beside it.

Acceptance checks of a candidate (the conditions for making it the default): APF position control
(2, 8) -> (8, 2) reaches 0.5 pixel and then stays within 1 pixel (10 s, 2 trials); the limit cycle
stays in the band 2.5-3.5 pixel (20 s); the v = 4 step reaches 90 % of v.
Writes ``benchmarks/results/calibration.md``, ``calibration.json`` and ``calibration.png``.
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

from shapeball_env.config import display_config
from shapeball_env.evaluation import evaluate
from shapeball_env.evaluation import metrics as M

OUT = Path(__file__).resolve().parent / "results"
SPEEDS = [2, 3, 4, 5, 6, 7, 8]
BOUND = {v: (0.5 if v < 8 else 0.9) for v in SPEEDS}


def config(b_mm: float, c_per_s: float, tau_s: float, latency_s: float, preset: str | None = None) -> dict:
    cfg = {
        "display": {"dissipation": {"rolling_resistance_mm": b_mm, "damping_per_s": c_per_s}, "actuator_tau_s": tau_s}
    }
    if latency_s:
        cfg["sensing"] = {"latency_s": latency_s}
    if preset:
        cfg["preset"] = preset
    return cfg


def censored_rise_times(result) -> list[float]:
    """Rise time t_90 - t_10 per trial (s), or t_end - t_10 where 90 % of v is never reached."""
    out = []
    for traj in result.trajectories["apf"]:
        on = ~traj.lost[:, 0]
        t = traj.time_s[on]
        e, v = np.asarray(traj.task["field_direction"]), traj.task["field_speed"]
        s = M.speed_along(traj.agent_velocities[on, 0], e)
        r = M.rise_time(t, s, v)
        if not math.isfinite(r):
            t10 = M.first_crossing(t, s, 0.1 * v)
            r = (t[-1] - t10) if math.isfinite(t10) else t[-1]
        out.append(float(r))
    return out


def step_fit(cfg: dict, trials: int, seed: int, speeds=SPEEDS) -> dict:
    """Medians over ``trials`` of the censored rise time and of u_ss / v for each speed; J."""
    med, ratio, reached = {}, {}, {}
    for k, v in enumerate(speeds):
        r = evaluate(
            "apf",
            "ShapeBallVelocityField-v2",
            trials,
            seed=seed + 100 * k,
            options={"speed": v, "n_theta": 0},
            env_kwargs={"config": cfg},
            progress=False,
        )
        med[v] = float(np.median(censored_rise_times(r)))
        ratio[v] = float(np.median([row["steady_speed_ratio"] for row in r.rows]))
        reached[v] = int(sum(math.isfinite(row["rise_time"]) for row in r.rows))
    e = [max(0.0, med[v] - BOUND[v]) for v in speeds]
    return {"J": float(np.sqrt(np.mean(np.square(e)))), "median_rise": med, "ratio": ratio, "reached": reached}


def checks(cfg: dict, seed: int) -> dict:
    """The three conditions for making ``cfg`` the default."""
    opts = [{"start": [[2.0, 8.0]], "goal": [[8.0, 2.0]]}, {"start": [[2.05, 7.95]], "goal": [[8.0, 2.0]]}]
    r = evaluate("apf", "ShapeBall-v2", 2, seed=seed, options=opts, env_kwargs={"config": cfg}, progress=False)
    holds, worst_after = [], []
    for t in r.trajectories["apf"]:
        d = M.distance_to_goal(t.agent_positions[:, 0], t.goals[0])
        k = np.flatnonzero(d < 0.5)
        worst_after.append(float(d[k[0] :].max()) if len(k) else math.inf)
        holds.append(bool(len(k)) and worst_after[-1] <= 1.0)
    lc = evaluate("apf", "ShapeBallLimitCycle-v2", 1, seed=seed, env_kwargs={"config": cfg}, progress=False)
    band = lc.rows[0]["time_in_band"]
    st = evaluate(
        "apf",
        "ShapeBallVelocityField-v2",
        2,
        seed=seed,
        options={"speed": 4, "n_theta": 0},
        env_kwargs={"config": cfg},
        progress=False,
    )
    peak = max(row["peak_speed"] for row in st.rows) / 4.0
    return {
        "position_holds": all(holds),
        "position_max_distance_after_reaching": worst_after,
        "limit_cycle_time_in_band": band,
        "limit_cycle_in_band": band >= 0.999,
        "step_v4_peak_ratio": peak,
        "step_v4_reaches_90": peak >= 0.9,
        "passes": all(holds) and band >= 0.999 and peak >= 0.9,
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument(
        "--b", type=float, nargs="+", default=[0.0, 0.02, 0.05, 0.1, 0.2, 0.5], help="rolling resistance (mm)"
    )
    ap.add_argument("--c", type=float, nargs="+", default=[0.0, 0.1, 0.3, 0.5], help="damping (1/s)")
    ap.add_argument("--tau", type=float, nargs="+", default=[0.03, 0.1], help="actuator lag (s)")
    ap.add_argument("--latency", type=float, nargs="+", default=[0.0], help="sensing latency (s), fitted separately")
    ap.add_argument("--trials", type=int, default=2)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--preset", default=None)
    ap.add_argument("--out", default=str(OUT))
    ap.add_argument("--from-json", action="store_true", help="re-render calibration.md from calibration.json")
    ap.add_argument("--check-all", action="store_true", help="run the acceptance checks on every grid point")
    ap.add_argument("--checks-only", action="store_true", help="only the current default's fit and checks")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    if args.from_json:  # re-render the report of an earlier run
        rep = json.loads((out / "calibration.json").read_text())
        (out / "calibration.md").write_text(_markdown(rep, args))
        return 0
    t0 = time.perf_counter()
    grid = []
    if args.checks_only:
        args.b = args.c = args.tau = args.latency = []
    for lat, tau, b, c in itertools.product(args.latency, args.tau, args.b, args.c):
        fit = step_fit(config(b, c, tau, lat, args.preset), args.trials, args.seed)
        grid.append({"b_mm": b, "c_per_s": c, "tau_s": tau, "latency_s": lat, **fit})
        if args.check_all:
            grid[-1]["checks"] = checks(config(b, c, tau, lat, args.preset), args.seed)
        print(
            f"L={lat:.2f} tau={tau:.2f} b={b:.3f} c={c:.2f}  J={fit['J']:.3f}  "
            + " ".join(f"{v}:{fit['median_rise'][v]:.2f}/{fit['ratio'][v]:.2f}" for v in SPEEDS),
            flush=True,
        )
    best = {}
    for lat in args.latency:
        cands = sorted([g for g in grid if g["latency_s"] == lat], key=lambda g: (g["J"], -g["b_mm"], -g["c_per_s"]))
        top = cands[0]
        top["checks"] = checks(config(top["b_mm"], top["c_per_s"], top["tau_s"], lat, args.preset), args.seed)
        best[lat] = top
    d = display_config(args.preset or "default")
    now = (d.dissipation.rolling_resistance_mm, d.dissipation.damping_per_s, d.actuator_tau_s)
    current = step_fit(config(*now, 0.0, args.preset), args.trials, args.seed)
    current.update(b_mm=now[0], c_per_s=now[1], tau_s=now[2], checks=checks(config(*now, 0.0, args.preset), args.seed))
    wall = time.perf_counter() - t0
    report = {
        "physics": f"skin {d.skin_vertices_per_pixel} vertices/pixel, {d.physics_hz:g} Hz",
        "grid": grid,
        "best": {str(k): v for k, v in best.items()},
        "current_default": current,
        "trials": args.trials,
        "seed": args.seed,
        "wall_s": wall,
        "bound_s": BOUND,
    }
    (out / "calibration.json").write_text(json.dumps(report, indent=1))
    if grid:
        _figure(grid, args, out / "calibration.png")
    (out / "calibration.md").write_text(_markdown(report, args))
    print(_markdown(report, args))
    return 0


def _row(name, g) -> str:
    g = {**g, "median_rise": _int_keys(g["median_rise"]), "ratio": _int_keys(g["ratio"])}
    med = " / ".join(f"{g['median_rise'][v]:.2f}" for v in SPEEDS)
    rat = " / ".join(f"{g['ratio'][v]:.2f}" for v in SPEEDS)
    return f"| {name} | {med} | {rat} | {g['J']:.3f} |"


def _int_keys(d: dict) -> dict:
    """Speeds as int keys again after a JSON round trip."""
    return {int(float(k)): v for k, v in d.items()}


def _markdown(rep, args) -> str:
    lines = [
        "# Dissipation calibration (APF step response vs the paper's rise times)",
        "",
        f"Generated by `benchmarks/calibrate_dissipation.py` ({rep['trials']} trials per speed, "
        f"{len(rep['grid'])} grid points, {rep['wall_s']:.0f} s). Paper: median rise time < 0.5 s for "
        "v = 2..7, < 0.9 s for v = 8. Rise times of trials that never reach 90 % are censored at the "
        f"trial's end. J = RMS of the medians' excess over the bounds (s). Physics: {rep['physics']}.",
        "",
        "| model | median rise time v = 2..8 (s) | u_ss / v, v = 2..8 | J (s) |",
        "|---|---|---|---|",
    ]
    cur = rep["current_default"]
    lines.append(
        _row(f"current default b = {cur['b_mm']:g} mm, c = {cur['c_per_s']:g} /s, tau = {cur['tau_s']:g} s", cur)
    )
    for lat, g in rep["best"].items():
        lines.append(
            _row(
                f"best fit, latency {float(lat):g} s: b = {g['b_mm']:g} mm, c = {g['c_per_s']:g} /s, "
                f"tau = {g['tau_s']:g} s",
                g,
            )
        )
    checked = [g for g in rep["grid"] if "checks" in g]
    if checked:
        lines += [
            "",
            "Every grid point with its checks (position holds / time in band / v = 4 peak ratio):",
            "",
            "| latency (s) | tau (s) | b (mm) | c (1/s) | J (s) | position holds | time in band | v = 4 peak / v "
            "| all pass |",
            "|---|---|---|---|---|---|---|---|---|",
        ]
        lines += [
            f"| {g['latency_s']:g} | {g['tau_s']:g} | {g['b_mm']:g} | {g['c_per_s']:g} | {g['J']:.3f} | "
            f"{g['checks']['position_holds']} | {g['checks']['limit_cycle_time_in_band']:.3f} | "
            f"{g['checks']['step_v4_peak_ratio']:.2f} | {g['checks']['passes']} |"
            for g in checked
        ]
    lines += [
        "",
        "Acceptance checks (position (2,8)->(8,2) reaches 0.5 then stays within 1 pixel; limit cycle in band; "
        "v = 4 step reaches 90 %):",
        "",
        "| model | position holds (max distance after reaching, pixel) | "
        "limit cycle time in band | v = 4 peak / v | all pass |",
        "|---|---|---|---|---|",
    ]
    for name, g in [("current default", cur)] + [
        (f"best fit, latency {float(k):g} s", v) for k, v in rep["best"].items()
    ]:
        c = g["checks"]
        lines.append(
            f"| {name} | {c['position_holds']} "
            f"({', '.join(f'{x:.2f}' for x in c['position_max_distance_after_reaching'])}) | "
            f"{c['limit_cycle_time_in_band']:.3f} | {c['step_v4_peak_ratio']:.2f} | {c['passes']} |"
        )
    passing = [n for n, g in [("current default", cur)] + list(rep["best"].items()) if g["checks"]["passes"]]
    lines += [
        "",
        "Reading: "
        + ("no candidate passes every check, so the fit is not made the default. " if not passing else "")
        + "Without a sensing delay no grid point brings the APF's ball to 90 % of v at most speeds: the PPF's "
        "bump height is Eq. (7) of (v - u), so the push fades as the speed u nears v, and with alpha = 0.25 s "
        "(Eq. 11) the bump moves ahead of the ball when the loop delay is shorter than alpha; any dissipation "
        "then lowers the steady speed further. A sensing delay near alpha brings the rise times for v = 4..8 "
        "close to the paper's, but without dissipation the ball no longer settles on a goal or stays in the "
        "limit cycle's band.",
        "",
        "![calibration](calibration.png)",
        "",
    ]
    return "\n".join(lines)


def _figure(grid, args, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    combos = sorted({(g["latency_s"], g["tau_s"]) for g in grid})
    fig, axes = plt.subplots(1, len(combos), figsize=(4 * len(combos), 3.6), squeeze=False)
    for ax, (lat, tau) in zip(axes[0], combos):
        J = np.array(
            [
                [
                    next(
                        g["J"]
                        for g in grid
                        if g["latency_s"] == lat and g["tau_s"] == tau and g["b_mm"] == b and g["c_per_s"] == c
                    )
                    for b in args.b
                ]
                for c in args.c
            ]
        )
        im = ax.imshow(J, origin="lower", aspect="auto", cmap="viridis")
        ax.set_xticks(range(len(args.b)), [f"{b:g}" for b in args.b])
        ax.set_yticks(range(len(args.c)), [f"{c:g}" for c in args.c])
        ax.set_xlabel("rolling resistance b (mm)")
        ax.set_ylabel("damping c (1/s)")
        ax.set_title(f"J (s): latency {lat:g} s, tau {tau:g} s", fontsize=9)
        for i in range(J.shape[0]):
            for j in range(J.shape[1]):
                ax.text(j, i, f"{J[i, j]:.2f}", ha="center", va="center", color="w", fontsize=7)
        fig.colorbar(im, ax=ax)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    sys.exit(main())
