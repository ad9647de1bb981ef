"""System identification over a grid of hidden physics: PyBullet recordings with camera noise fitted back.

For each of 8 hidden combinations (rolling resistance 0.03-0.5 mm, damping 0.05-2 /s, actuator lag
0.01-0.1 s, actuator delay 0-3 periods, camera latency 0-4 periods) three episodes are recorded on
PyBullet (the default preset: 10 skin vertices per pixel at 4160 Hz; camera noise 0.01 pixel at 260 Hz,
velocities from the paper's filter of the camera samples, Eqs. 26-28, as a camera tracker gives them;
seed 17), ``shapeball_env.sysid.fit`` fits them (each window's start velocity fitted, its
default), and the fitted config is run again on the
backend it names, the same seeded episodes, for the path error. Per parameter: the fitted value, its
1-sigma and (value - hidden) / sigma. Targets: delays exact; lag, rolling resistance and damping within
15 %; the hidden value within 3 sigma in at
least 90 % of the cases.

The episodes (``--design``, ``DESIGNS``): ``field_and_coasts`` (default) the APF on a uniform velocity
field at 5 pixel/s, and launched by it at 2 and 8 pixel/s for 1 s, then coasting on a flat skin
(``apf-coast``); ``three_speeds`` the APF on fields at 2, 5 and 8 pixel/s; ``two_speeds`` fields at 2
and 7 pixel/s and a position run; ``two_fields`` those two fields alone; ``one_speed`` a field at
5 pixel/s twice and a position run.

With ``--converged`` the recordings come from PyBullet at its converged settings instead (8320 Hz,
16 skin vertices per pixel: the reference of ``validate_analytic.py``), which tells the fit's own bias
from the ``default`` preset's discretisation (``sysid_backend_gap.py``). With ``--true-velocities``
the recordings carry the simulator's true velocities instead (no filter; each window's start velocity
still fitted: the true one jitters on the skin's contacts).

    python benchmarks/sysid_grid.py                  # resumable: each grid point cached in --cache
    python benchmarks/sysid_grid.py --points 0 1     # those two computed; the table has every cached point
    python benchmarks/sysid_grid.py --design one_speed  # cached in --cache + "_one_speed"
    python benchmarks/sysid_grid.py --converged      # cached in --cache + "_converged"
    python benchmarks/sysid_grid.py --true-velocities  # cached in --cache + "_true_velocities"

Writes benchmarks/results/sysid_grid.md and .json (a design other than the default adds "_<design>" to
the name, ``--converged`` "_converged", ``--true-velocities`` "_true_velocities").
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import numpy as np

from shapeball_env.evaluation import evaluate
from shapeball_env.evaluation.trajectory import load_all, save_all
from shapeball_env.sysid import fit

RESULTS = Path(__file__).parent / "results"
T = 1 / 26
# (rolling resistance mm, damping 1/s, lag s, delay periods, camera latency periods)
GRID = [
    (0.03, 0.05, 0.01, 0, 0),
    (0.05, 2.0, 0.1, 3, 4),
    (0.1, 0.3, 0.03, 1, 2),
    (0.2, 1.0, 0.06, 2, 1),
    (0.5, 0.1, 0.045, 1, 3),
    (0.3, 0.6, 0.02, 3, 0),
    (0.09, 1.5, 0.08, 0, 4),
    (0.15, 0.8, 0.06, 2, 2),
]
NOISE_PX = 0.01
# The episodes recorded per grid point (env id, count, reset options, policy), by name (--design), and what they
# are. At one steady speed u the damping's c u and the rolling resistance's constant deceleration act alike (only
# their sum is seen); fields at several speeds tell them apart. Under a driving policy the losses are read from
# how much the skin's push falls short, twenty times the smallest losses; a ball coasting on a flat skin shows
# them alone ("apf-coast": the APF for 1 s, then a flat skin). A position run's windows (the ball held near its
# goal, below 1 pixel/s half the time) put the rolling resistance up to 50 % high on PyBullet.
FIELD = "ShapeBallVelocityField-v2"
DESIGNS = {
    "field_and_coasts": (
        (FIELD, 1, {"speed": 5.0}, "apf"),
        *((FIELD, 1, {"speed": v}, "apf-coast") for v in (2.0, 8.0)),
    ),
    "three_speeds": tuple((FIELD, 1, {"speed": v}, "apf") for v in (2.0, 5.0, 8.0)),
    "two_speeds": (
        (FIELD, 1, {"speed": 2.0}, "apf"),
        (FIELD, 1, {"speed": 7.0}, "apf"),
        ("ShapeBall-v2", 1, None, "apf"),
    ),
    "two_fields": ((FIELD, 1, {"speed": 2.0}, "apf"), (FIELD, 1, {"speed": 7.0}, "apf")),
    "one_speed": ((FIELD, 2, {"speed": 5.0}, "apf"), ("ShapeBall-v2", 1, None, "apf")),
}
DESIGN_TEXT = {
    "field_and_coasts": "the APF on a uniform velocity field at 5 pixel/s, and launched by it on fields at 2 and "
    "8 pixel/s for 1 s, then coasting on a flat skin (`apf-coast`), one episode each",
    "three_speeds": "a uniform velocity field at 2, 5 and 8 pixel/s, one episode each",
    "two_speeds": "a uniform velocity field at 2 and at 7 pixel/s and a position run",
    "two_fields": "a uniform velocity field at 2 and at 7 pixel/s",
    "one_speed": "a uniform velocity field at 5 pixel/s twice and a position run",
}
DEFAULT_DESIGN = "field_and_coasts"
SEED = 17
CONVERGED = {"physics_hz": 8320.0, "skin_vertices_per_pixel": 16}  # validate_analytic.py's reference
FITTED = ("rolling_resistance_mm", "damping_per_s", "actuator_tau_s")
REL_TARGET = 0.15


def hidden_config(point, velocity_filter: bool = True) -> dict:
    b, c, tau, d, L = point
    return {
        "display": {
            "actuator_delay_s": d * T,
            "actuator_tau_s": tau,
            "dissipation": {"rolling_resistance_mm": b, "damping_per_s": c},
        },
        "sensing": {"latency_s": L * T, "noise_px": NOISE_PX, "velocity_filter": velocity_filter},
    }


def record(config: dict, design: str = DEFAULT_DESIGN) -> list:
    """The design's episodes under ``config`` (seed SEED, each run of episodes from it)."""
    trajs = []
    for env_id, n, options, policy in DESIGNS[design]:
        r = evaluate(policy, env_id, n, SEED, options=options, env_kwargs={"config": config}, progress=False)
        trajs += r.trajectories[policy]
    return trajs


def path_error_px(a: list, b: list) -> float:
    return max(
        float(np.linalg.norm(x.positions[: len(y.positions), 0] - y.positions[: len(x.positions), 0], axis=-1).max())
        for x, y in zip(a, b)
    )


def recordings(
    k: int,
    design: str = DEFAULT_DESIGN,
    converged: bool = False,
    velocity_filter: bool = True,
    cache: Path | None = None,
) -> list:
    """Grid point k's PyBullet recordings (kept under ``cache``/point<k>_recordings when given): the
    default preset or, ``converged``, ``CONVERGED``."""
    kept = cache / f"point{k}_recordings" if cache is not None else None
    if kept is not None and (kept / "done").exists():
        return load_all(kept)
    hidden = hidden_config(GRID[k], velocity_filter)
    hidden["display"].update(CONVERGED if converged else {})
    trajs = record({"backend": "pybullet", **hidden}, design)
    if kept is not None:
        kept.mkdir(parents=True, exist_ok=True)
        save_all(trajs, kept, "episode")
        (kept / "done").write_text("")
    return trajs


def run_point(
    k: int,
    design: str = DEFAULT_DESIGN,
    converged: bool = False,
    cache: Path | None = None,
    velocity_filter: bool = True,
) -> dict:
    """One grid point: record (``recordings``), fit, rerun the fitted config on the backend it names."""
    point = GRID[k]
    t0 = time.perf_counter()
    trajs = recordings(k, design, converged, velocity_filter, cache)
    t_fit = time.perf_counter()
    r = fit(trajs, max_delay_steps=4, max_shift_steps=5, evals=64)
    fit_s = time.perf_counter() - t_fit
    cfg = r.config()
    cfg["sensing"].update(noise_px=NOISE_PX, velocity_filter=velocity_filter)  # the same camera and seeds
    again = record(cfg, design)
    return {
        "point": k,
        "design": design,
        "hidden": dict(
            zip(("rolling_resistance_mm", "damping_per_s", "actuator_tau_s", "delay_steps", "latency_steps"), point)
        ),
        "values": r.values,
        "sigma": r.sigma,
        "residuals": r.residuals,
        "velocity_filter": velocity_filter,
        "backend": cfg.get("backend"),
        "path_error_px": path_error_px(trajs, again),
        "fit_s": fit_s,
        "wall_s": time.perf_counter() - t0,
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--points", type=int, nargs="+", default=list(range(len(GRID))))
    ap.add_argument("--cache", default="runs/sysid_grid")
    ap.add_argument("--design", default=DEFAULT_DESIGN, choices=sorted(DESIGNS), help="the episodes recorded per point")
    ap.add_argument("--converged", action="store_true", help="record on PyBullet at 8320 Hz, 16 vertices per pixel")
    ap.add_argument("--true-velocities", action="store_true", help="record the true velocities (no filter)")
    args = ap.parse_args(argv)
    suffix = (
        ("" if args.design == DEFAULT_DESIGN else f"_{args.design}")
        + ("_converged" if args.converged else "")
        + ("_true_velocities" if args.true_velocities else "")
    )
    cache = Path(args.cache + suffix)
    cache.mkdir(parents=True, exist_ok=True)
    for k in args.points:
        f = cache / f"point{k}.json"
        if not f.exists():
            row = run_point(k, args.design, args.converged, cache, not args.true_velocities)
            f.write_text(json.dumps(row, indent=1))
        print(f"point {k}: {json.loads(f.read_text())['wall_s']:.0f} s", flush=True)
    kept = [cache / f"point{k}.json" for k in range(len(GRID))]
    rows = [json.loads(f.read_text()) for f in kept if f.exists()]
    write(rows, suffix, args.design)  # every point in the cache, not only --points
    if len(rows) < len(GRID):
        print(f"{len(rows)} of {len(GRID)} points in {cache}: the table is partial", flush=True)
    return 0


def write(rows: list, suffix: str = "", design: str = DEFAULT_DESIGN) -> None:
    """benchmarks/results/sysid_grid<suffix>.md and .json (suffix "_<design>", "_converged", "_true_velocities")."""
    converged, filtered = "_converged" in suffix, "_true_velocities" not in suffix
    cases, within, lines = 0, 0, []
    for r in rows:
        h, v, s = r["hidden"], r["values"], r["sigma"]
        delays_ok = (
            round(v["actuator_delay_s"] / T) == h["delay_steps"] and round(v["latency_s"] / T) == h["latency_steps"]
        )
        cells = []
        for name in FITTED:
            rel = (v[name] - h[name]) / h[name]
            z = (v[name] - h[name]) / s[name] if s[name] > 0 else math.inf
            cases += 1
            within += abs(z) <= 3
            cells.append(f"{h[name]:g} -> {v[name]:.3g} ± {s[name]:.2g} ({100 * rel:+.0f} %, {z:+.1f} σ)")
        lines.append(
            f"| {r['point']} | {h['delay_steps']} -> {round(v['actuator_delay_s'] / T)} "
            f"| {h['latency_steps']} -> {round(v['latency_s'] / T)} | {' | '.join(cells)} "
            f"| {'yes' if delays_ok else 'no'} | {r['path_error_px']:.3f} |"
        )
    rel_ok = sum(abs(r["values"][n] - r["hidden"][n]) <= REL_TARGET * r["hidden"][n] for r in rows for n in FITTED)
    rel_sigma = {
        n: float(np.median([r["sigma"][n] / r["values"][n] for r in rows if r["values"][n] > 0])) for n in FITTED
    }
    out = {
        "rows": rows,
        "within_3_sigma": within / max(cases, 1),
        "within_15_percent": rel_ok / max(cases, 1),
        "median_sigma_relative": rel_sigma,
    }
    RESULTS.mkdir(exist_ok=True)
    name = "sysid_grid" + suffix
    where = (
        "converged: 8320 Hz, 16 skin vertices per pixel"
        if converged
        else "default preset: 10 skin vertices per pixel, 4160 Hz"
    )
    velocities = (
        "velocities from the paper's filter of the camera samples (Eqs. 26-28), each window's start velocity fitted"
        if filtered
        else "the simulator's true velocities, each window's start velocity fitted"
    )
    (RESULTS / f"{name}.json").write_text(json.dumps(out, indent=1))
    md = [
        f"# System identification over a grid of hidden physics (PyBullet {where.split(':')[0]}, camera noise"
        f"{', filtered velocities' if filtered else ', true velocities'})",
        "",
        f"`python benchmarks/sysid_grid.py{'' if design == DEFAULT_DESIGN else ' --design ' + design}"
        f"{' --converged' if converged else ''}{'' if filtered else ' --true-velocities'}`: per grid point APF "
        f"episodes ({DESIGN_TEXT[design]}) on PyBullet ({where}, camera "
        f"noise {NOISE_PX} pixel, {velocities}), fitted by `shapeball sysid`'s `fit`; the fitted config run "
        "again (same seeds) for the largest path distance to the recordings. Hidden -> fitted ± 1 sigma "
        "(error, error in sigma).",
        "",
        f"Fitted within 15 %: {rel_ok} of {cases}; hidden within 3 sigma: {within} of {cases} "
        f"({100 * within / max(cases, 1):.0f} %). Median 1-sigma relative to the fitted value: "
        + ", ".join(f"{n} {100 * v:.0f} %" for n, v in rel_sigma.items())
        + ".",
        "",
        "| point | delay (periods) | camera latency (periods) | rolling resistance (mm) | damping (1/s) | lag (s) "
        "| delays exact | path error of a rerun (pixel) |",
        "|---|---|---|---|---|---|---|---|",
        *lines,
    ]
    (RESULTS / f"{name}.md").write_text("\n".join(md) + "\n")
    print("\n".join(md))


if __name__ == "__main__":
    raise SystemExit(main())
