"""Calibrate the physical model to the paper's experiments, all figures at once.

    python benchmarks/calibrate_paper.py --generations 25            # CMA-ES, resumable (--out folder)
    python benchmarks/calibrate_paper.py --report                     # tables and the Pareto plot only

Each candidate is a set of physical parameters (``PARAMS``: unit, range); it is scored on the batched
analytic backend with the APF of Tables I/II unchanged and the paper's trial counts (6 per speed and
direction, 10 position, 10 obstacle, 4 x 90 s limit cycle, 7 formation), every trial of every
criterion of ``shapeball_env.evaluation.paper`` in a few batches. Objective: the sum of the
criteria's relative shortfalls (0 = every criterion passes), split into the step-response group
(Fig. 4a rise times) and the holding group (everything else) for the Pareto view. Same seed for
every candidate (common random numbers). Writes ``<out>/history.jsonl`` (every candidate),
``<out>/cma.pkl`` (the optimiser, to resume), and with ``--report`` ``calibration_paper.md``,
``calibration_paper.json`` (the best candidate's config) and ``calibration_paper.png``.
"""

from __future__ import annotations

import argparse
import json
import pickle
import sys
import time
from pathlib import Path

import numpy as np

from shapeball_env.evaluation.paper import batched_paper_values, criteria, shortfall

ROOT = Path(__file__).resolve().parent
OUT = ROOT / "results" / "calibration_paper"

# name: (section, field, low, high, unit / meaning)
PARAMS = {
    "latency_s": ("sensing", "latency_s", 0.0, 0.3, "camera-to-controller latency (s)"),
    "actuator_delay_s": ("display", "actuator_delay_s", 0.0, 0.15, "command-to-motion delay (s, whole periods)"),
    "actuator_tau_s": ("display", "actuator_tau_s", 0.005, 0.15, "actuator first-order lag (s)"),
    "actuator_max_rate_mm_s": ("display", "actuator_max_rate_mm_s", 20.0, 500.0, "actuator top speed (mm/s)"),
    "rolling_resistance_mm": ("display", "rolling_resistance_mm", 0.0, 0.5, "rolling-resistance arm (mm)"),
    "damping_per_s": ("display", "damping_per_s", 0.0, 3.0, "viscous damping (1/s)"),
    "skin_transition_px": ("display", "skin_transition_px", 0.25, 1.0, "square pads' edge width (pixel)"),
}
FIXED = {"sensing": {"velocity_filter": True, "camera_hz": 260.0}, "display": {}}
RISE = [f"rise_time_v{v}" for v in (2, 3, 4, 5, 6, 7, 8)]


def config_of(params: dict[str, float], skin: str) -> dict:
    """An EnvConfig dict (display and sensing sections) for a candidate's physical parameters."""
    display = {**FIXED["display"], "skin_interpolation": skin}
    sensing = dict(FIXED["sensing"])
    diss = {}
    for name, value in params.items():
        section, field = PARAMS[name][:2]
        if skin != "square" and name == "skin_transition_px":
            continue
        if field in ("rolling_resistance_mm", "damping_per_s"):
            diss[field] = float(value)
        elif section == "sensing":
            sensing[field] = float(value)
        else:
            display[field] = float(value)
    display["dissipation"] = diss
    return {"display": display, "sensing": sensing}


def searched(skin: str) -> list[str]:
    """The parameters searched for a skin kernel (the edge width only for square pads)."""
    return [n for n in PARAMS if skin == "square" or n != "skin_transition_px"]


def decode(x: np.ndarray, skin: str) -> dict[str, float]:
    x = np.clip(x, 0.0, 1.0)
    return {n: PARAMS[n][2] + xi * (PARAMS[n][3] - PARAMS[n][2]) for xi, n in zip(x, searched(skin))}


def score(values: dict) -> tuple[float, float, float]:
    """(J, J_rise, J_hold): summed relative shortfalls, all, Fig. 4a and the rest. A speed whose median
    trial never reaches 90 % of v adds 10 (0.9 - median peak / v), so that the search sees how close it got."""
    s = shortfall(values)
    rise = sum(s[n] + 10.0 * max(0.0, 0.9 - values[f"peak_ratio_v{n[11:]}"]) for n in RISE)
    hold = sum(v for n, v in s.items() if n not in RISE)
    return rise + hold, rise, hold


def evaluate_candidate(params: dict[str, float], skin: str, seed: int, orbit_s: float) -> dict:
    t0 = time.perf_counter()
    values = batched_paper_values(config_of(params, skin), seed=seed, orbit_s=orbit_s)
    j, jr, jh = score(values)
    return {
        "params": params,
        "skin": skin,
        "values": values,
        "J": j,
        "J_rise": jr,
        "J_hold": jh,
        "passed": sum(c["pass"] for c in criteria(values)),
        "wall_s": time.perf_counter() - t0,
    }


def search(args) -> None:
    import cma

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    state, hist = out / f"cma_{args.skin}.pkl", out / "history.jsonl"
    if state.exists():
        es = pickle.loads(state.read_bytes())
        print(f"resumed at generation {es.countiter}", flush=True)
    else:
        x0 = np.full(len(searched(args.skin)), 0.5) if args.x0 is None else np.array(json.loads(args.x0), float)
        es = cma.CMAEvolutionStrategy(
            x0, args.sigma, {"bounds": [0, 1], "popsize": args.popsize, "seed": args.seed + 1, "verbose": -9}
        )
    while es.countiter < args.generations and not es.stop():
        xs = es.ask()
        rows = [evaluate_candidate(decode(x, args.skin), args.skin, args.seed, args.orbit_s) for x in xs]
        es.tell(xs, [r["J"] for r in rows])
        with hist.open("a") as f:
            for x, r in zip(xs, rows):
                f.write(json.dumps({"generation": es.countiter, "x": list(map(float, x)), **r}) + "\n")
        state.write_bytes(pickle.dumps(es))
        best = min(rows, key=lambda r: r["J"])
        print(
            f"gen {es.countiter}: best J {best['J']:.3f} (rise {best['J_rise']:.3f}, hold {best['J_hold']:.3f}, "
            f"{best['passed']}/{len(criteria(best['values']))} pass) "
            + json.dumps({k: round(v, 3) for k, v in best["params"].items()}),
            flush=True,
        )


def pareto(rows: list[dict]) -> list[dict]:
    """Rows not dominated in (J_rise, J_hold)."""
    pts = sorted(rows, key=lambda r: (r["J_rise"], r["J_hold"]))
    front, best_hold = [], float("inf")
    for r in pts:
        if r["J_hold"] < best_hold:
            front.append(r)
            best_hold = r["J_hold"]
    return front


def report(args) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(args.out)
    rows = [json.loads(line) for line in (out / "history.jsonl").read_text().splitlines()]
    best = min(rows, key=lambda r: r["J"])
    front = pareto(rows)
    fig, ax = plt.subplots(figsize=(6, 4.5))
    for skin, marker in (("square", "o"), ("catmull-rom", "s"), ("bilinear", "^")):
        rs = [r for r in rows if r["skin"] == skin]
        if rs:
            ax.scatter([r["J_rise"] for r in rs], [r["J_hold"] for r in rs], s=8, alpha=0.4, marker=marker, label=skin)
    ax.plot([r["J_rise"] for r in front], [r["J_hold"] for r in front], "k.-", label="Pareto front")
    ax.scatter([best["J_rise"]], [best["J_hold"]], c="red", s=40, label="best J", zorder=3)
    ax.set_xlabel("Fig. 4a shortfall (sum over v of (median rise - bound) / bound)")
    ax.set_ylabel("holding shortfall (Figs. 4b, 5a-c, 6)")
    ax.set_xscale("symlog", linthresh=0.1)
    ax.set_yscale("symlog", linthresh=0.1)
    ax.legend(fontsize=8)
    ax.set_title(f"CMA-ES on the analytic backend, {len(rows)} candidates")
    fig.tight_layout()
    fig.savefig(ROOT / "results" / "calibration_paper.png", dpi=120)
    names = [c["name"] for c in criteria(best["values"])]

    def line(r):
        p = " / ".join(f"{r['params'][n]:.3g}" if n in r["params"] else "–" for n in PARAMS)
        v = " / ".join(f"{r['values'][n]:.2f}" for n in RISE)
        return f"| {r['skin']} | {p} | {v} | {r['J_rise']:.2f} | {r['J_hold']:.2f} | {r['passed']}/{len(names)} |"

    md = [
        "# Calibration to the paper, all figures at once (CMA-ES, analytic backend)",
        "",
        f"Generated by `benchmarks/calibrate_paper.py`: {len(rows)} candidates, "
        f"{sum(r['wall_s'] for r in rows) / 60:.0f} min of compute, the paper's trial counts per candidate,"
        " the APF of Tables I/II unchanged, camera at 260 Hz with the paper's velocity filter (Eqs. 26-28).",
        "Objective: the sum of the criteria's relative shortfalls (`shapeball_env/evaluation/paper.py`).",
        "",
        "Parameters (range searched): "
        + "; ".join(f"{n} {lo:g}-{hi:g} ({u})" for n, (_, _, lo, hi, u) in PARAMS.items()),
        "",
        "| skin | " + " / ".join(PARAMS) + " | median rise v = 2..8 (s) | J rise | J hold | criteria passed |",
        "|---|---|---|---|---|---|",
        line(best) + " best J",
        "",
        "Pareto front (rise-time shortfall vs holding shortfall):",
        "",
        "| skin | " + " / ".join(PARAMS) + " | median rise v = 2..8 (s) | J rise | J hold | criteria passed |",
        "|---|---|---|---|---|---|",
        *[line(r) for r in front],
        "",
        "The best candidate's criteria (analytic backend):",
        "",
        "| criterion | bound | value | pass |",
        "|---|---|---|---|",
        *[f"| {c['name']} | {c['bound']} | {c['value']:.3g} | {c['pass']} |" for c in criteria(best["values"])],
        "",
        "![Pareto view](calibration_paper.png)",
        "",
    ]
    (ROOT / "results" / "calibration_paper.md").write_text("\n".join(md))
    (ROOT / "results" / "calibration_paper.json").write_text(
        json.dumps({"best": best, "config": config_of(best["params"], best["skin"]), "pareto": front}, indent=1)
    )
    print("\n".join(md))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default=str(OUT))
    ap.add_argument("--skin", default="square", choices=["square", "catmull-rom", "bilinear"])
    ap.add_argument("--generations", type=int, default=25)
    ap.add_argument("--popsize", type=int, default=12)
    ap.add_argument("--sigma", type=float, default=0.3)
    ap.add_argument("--x0", default=None, help="JSON start point in [0, 1]^d (default the centre)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--orbit-time", dest="orbit_s", type=float, default=90.0)
    ap.add_argument("--report", action="store_true", help="only write the tables and the plot from the history")
    args = ap.parse_args(argv)
    if args.report:
        report(args)
    else:
        search(args)
    return 0


if __name__ == "__main__":
    sys.exit(main())
