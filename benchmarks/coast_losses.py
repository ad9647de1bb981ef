"""A coasting ball's speed lost to rolling resistance and damping, on every backend and preset, against the model.

``evaluation.coasting.loss_ratio``: a ball launched at 3 pixel/s coasts 1 s on a flat skin and down a
1 degree plane, with and without the losses; measured / model speed loss (1 = the model of
``models.rolling_losses``). Both loss models of PyBullet (``Dissipation.model``): ``"applied"`` (the
formula, the default) and ``"pybullet"`` (its own rolling friction and damping, the v0 env ids).
Target: within 2 % of the model at every preset. Also three PyBullet settings that are not presets (a
finer skin at 2080 Hz, the v1 ids' default), which show why the presets run at 4160 Hz.

    python benchmarks/coast_losses.py

Writes benchmarks/results/coast_losses.md and .json.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

from shapeball_env.config import Dissipation
from shapeball_env.evaluation.coasting import loss_ratio

RESULTS = Path(__file__).parent / "results"
LOSSES = ((0.05, 0.05), (0.3, 0.5))  # (rolling resistance mm, damping 1/s): the default and heavy losses
SLOPES_DEG = (0.0, 1.0)
TARGET = 0.02
RUNS = [("pybullet", p, m) for m in ("applied", "pybullet") for p in ("fast", "default", "precise")] + [
    ("analytic", "default", "applied")
]
# Settings that are not presets, for why the presets are what they are: PyBullet over the default preset.
SETTINGS = {
    "10 vertices per pixel, 2080 Hz": dict(skin_vertices_per_pixel=10, physics_hz=2080.0),
    "12 vertices per pixel, 2080 Hz": dict(skin_vertices_per_pixel=12, physics_hz=2080.0),
    "4 vertices per pixel, 2080 Hz (v1 default)": dict(skin_vertices_per_pixel=4, physics_hz=2080.0),
}
RUNS += [("pybullet", name, "applied") for name in SETTINGS]


def main() -> None:
    rows, t0 = [], time.perf_counter()
    for backend, preset, model in RUNS:
        for b, c in LOSSES:
            for slope in SLOPES_DEG:
                fields = SETTINGS.get(preset, {})
                r = loss_ratio(
                    backend,
                    "default" if fields else preset,
                    Dissipation(b, c, model),
                    slope,
                    speed_px_s=-3.0,
                    duration_s=1.0,
                    **fields,
                )
                rows.append(
                    dict(backend=backend, preset=preset, model=model, b_mm=b, c_per_s=c, slope_deg=slope, ratio=r)
                )
                print(rows[-1], flush=True)
    wall = time.perf_counter() - t0
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "coast_losses.json").write_text(json.dumps({"wall_s": wall, "rows": rows}, indent=1))
    md = [
        "# A coasting ball's loss of speed against the loss model",
        "",
        f"`python benchmarks/coast_losses.py` ({wall:.0f} s): launched at 3 pixel/s, 1 s coasting on a flat skin and "
        "down a 1 degree plane; measured / model speed lost to the losses (the lossless run of the same backend "
        f"subtracted). Target: within {100 * TARGET:.0f} % of 1.",
        "",
        "| backend | preset or settings | losses applied by | b (mm), c (1/s) | flat | 1 degree | within 2 % |",
        "|---|---|---|---|---|---|---|",
    ]
    for i in range(0, len(rows), 2):
        flat, slope = rows[i], rows[i + 1]
        ok = all(abs(r["ratio"] - 1) <= TARGET for r in (flat, slope))
        who = "PyBullet's own" if flat["model"] == "pybullet" else "the formula"
        md.append(
            f"| {flat['backend']} | {flat['preset']} | {who} | {flat['b_mm']:g}, {flat['c_per_s']:g} "
            f"| {flat['ratio']:.3f} | {slope['ratio']:.3f} | {'yes' if ok else 'no'} |"
        )
    (RESULTS / "coast_losses.md").write_text("\n".join(md) + "\n")
    print("\n".join(md))


if __name__ == "__main__":
    main()
