"""The footprint contact against PyBullet on skins the offset surface cannot judge, and its cost.

Each case is a static skin held from the start, a ball released at rest (lossless, no lag), on
PyBullet with a skin fine enough to resolve the shape (16 vertices per pixel, 4160 Hz) and on the
analytic backend (2080 Hz) with the offset surface and with the footprint contact. PyBullet's ball is
placed touching its skin (centre at the maximum over the skin vertices within its radius of vertex
height + cap), as the analytic contact places it:

  step_rest      square pads (0.25 pixel edge), x >= 5 raised 10 mm; ball at (4.8, 5.3): its centre on the
                 flat, its footprint over the step's edge
  groove_motion  square pads, rows 3 and 5 raised 20 mm: a groove 45 mm wide at the bottom; ball released
                 at (4.25, 5.3), its centre on the groove's flat bottom, rolls between the walls
  stairs_motion  square pads descending 2 mm per pad along x; ball from the middle of an edge (2.0, 5.3)
                 rolls down the stairs
  ridge_motion   bilinear skin: a plane falling 1.5 mm per pixel along x plus a 5 mm ridge on row 5 (a
                 crest with a kink, narrower than the ball); ball from (1.5, 5.3) rolls over it

Per case and contact: the largest distance (pixel) between the analytic and the PyBullet path over the
run. Cost: one control step (1/26 s, 520 Hz) of 64 worlds under APF-like skins, numba, per contact;
the machine is shared, so the ratio is the figure.

    python benchmarks/bench_footprint.py        # writes benchmarks/results/footprint.json and .md
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from shapeball_env.analytic import AnalyticBatch, AnalyticDisplay
from shapeball_env.config import NO_DISSIPATION, display_config
from shapeball_env.display import BallSpec

RESULTS = Path(__file__).parent / "results"
CX = np.arange(10) + 0.5


def cases() -> dict[str, tuple[dict, np.ndarray, tuple[float, float], float]]:
    """name -> (display overrides, heights (10, 10) mm, start (pixel), duration (s))."""
    step = np.zeros((10, 10))
    step[5:] = 10.0
    groove = np.zeros((10, 10))
    groove[[3, 5]] = 20.0
    stairs = np.repeat((18.0 - 2.0 * np.arange(10))[:, None], 10, 1)
    ridge = np.repeat((14.0 - 1.5 * (CX - 0.5))[:, None], 10, 1)
    ridge[5] += 5.0
    square = {"skin_interpolation": "square", "skin_transition_px": 0.25}
    return {
        "step_rest": (square, step, (4.8, 5.3), 1.5),
        "groove_motion": (square, groove, (4.25, 5.3), 2.0),
        "stairs_motion": (square, stairs, (2.0, 5.3), 2.0),
        "ridge_motion": ({"skin_interpolation": "bilinear"}, ridge, (1.5, 5.3), 2.0),
    }


def place_touching(bullet, start) -> None:
    """Put PyBullet's ball where it touches its skin above ``start`` (pixel), at rest."""
    import pybullet as p

    c = bullet.config
    r_mm, vert = c.ball_diameter_mm / 2, bullet.skin_vertices_mm()
    gx, gy = np.meshgrid(bullet.skin.x_px * c.pitch_mm, bullet.skin.y_px * c.pitch_mm, indexing="ij")
    d2 = (gx - start[0] * c.pitch_mm) ** 2 + (gy - start[1] * c.pitch_mm) ** 2
    z_mm = np.max(np.where(d2 < r_mm**2, vert + np.sqrt(np.maximum(r_mm**2 - d2, 0.0)), -np.inf))
    xy = [start[0] * c.pitch_mm * 1e-3, start[1] * c.pitch_mm * 1e-3]
    (ball,) = bullet._ball_ids
    p.resetBasePositionAndOrientation(ball, [*xy, z_mm * 1e-3 + 1e-5], [0, 0, 0, 1], physicsClientId=bullet._cid)
    p.resetBaseVelocity(ball, [0, 0, 0], [0, 0, 0], physicsClientId=bullet._cid)


def path(display, heights: np.ndarray, start, steps: int, bullet: bool = False) -> np.ndarray:
    display.reset(np.array([start]))
    display.set_actual_heights_mm(heights)
    if bullet:
        place_touching(display, start)
    out = [np.asarray(start, float)]
    for _ in range(steps):
        display.command(heights)
        out.append(display.advance().positions[0].copy())
    return np.array(out)


def until_off(p: np.ndarray) -> np.ndarray:
    """The path up to the step before the ball leaves [0, 10]^2 (then positions freeze or fall)."""
    inside = np.all((p > 0.0) & (p < 10.0), axis=1)
    return p[: int(np.argmin(inside)) if not inside.all() else len(p)]


def validate() -> dict:
    from shapeball_env.sim.sim_display import SimDisplay

    out = {}
    for name, (over, heights, start, dur) in cases().items():
        base = dict(dissipation=NO_DISSIPATION, actuator_tau_s=0.0, **over)
        steps = int(round(dur * 26))
        bullet = SimDisplay(display_config(skin_vertices_per_pixel=16, physics_hz=4160.0, **base), [BallSpec()])
        ref = until_off(path(bullet, heights, start, steps, bullet=True))
        bullet.close()
        row = {"pybullet_end_px": ref[-1].round(3).tolist(), "steps_on_surface": len(ref) - 1}
        for contact in ("offset", "footprint"):
            d = AnalyticDisplay(
                display_config(physics_hz=2080.0, **base),
                [BallSpec()],
                analytic={"physics_hz": 2080.0, "contact": contact},
            )
            p = path(d, heights, start, steps)[: len(ref)]
            k = min(len(p), len(ref))
            row[contact] = {
                "max_path_distance_px": float(np.linalg.norm(p[:k] - ref[:k], axis=1).max()),
                "end_px": p[k - 1].round(3).tolist(),
            }
        out[name] = row
        print(name, json.dumps(row), flush=True)
    return out


def cost(worlds: int = 64, steps: int = 52) -> dict:
    from baselines.apf.batched import BatchedAPF

    rng = np.random.default_rng(0)
    apf = BatchedAPF()
    pos = rng.uniform(2, 8, (worlds, 1, 2))
    skins = apf.surface(pos, rng.normal(0, 1, (worlds, 1, 2)), rng.normal(0, 3, (worlds, 1, 2)))
    out = {}
    for contact in ("offset", "footprint"):
        b = AnalyticBatch(worlds, display_config(), [BallSpec()], analytic={"contact": contact, "backend": "numba"})
        b.reset(np.arange(worlds), pos, np.arange(worlds))
        b.step(skins)  # compile
        best = np.inf
        for _ in range(3):
            b.reset(np.arange(worlds), pos, np.arange(worlds))
            t0 = time.perf_counter()
            for _ in range(steps):
                b.step(skins)
            best = min(best, (time.perf_counter() - t0) / steps)
        out[contact] = {"s_per_step": best, "us_per_world_step": best / worlds * 1e6}
    out["ratio_footprint_to_offset"] = out["footprint"]["s_per_step"] / out["offset"]["s_per_step"]
    print("cost", json.dumps(out), flush=True)
    return out


def main() -> int:
    res = {"validation": validate(), "cost": cost()}
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "footprint.json").write_text(json.dumps(res, indent=1))
    md = [
        "# The footprint contact against PyBullet (16 vertices per pixel, 4160 Hz), lossless",
        "",
        "Generated by `benchmarks/bench_footprint.py`. Largest distance between the analytic and the PyBullet",
        "path while the ball is on the surface (pixel):",
        "",
        "| case | steps on surface | offset surface | footprint |",
        "|---|---|---|---|",
        *[
            f"| {n} | {r['steps_on_surface']} | {r['offset']['max_path_distance_px']:.3f} | "
            f"{r['footprint']['max_path_distance_px']:.3f} |"
            for n, r in res["validation"].items()
        ],
        "",
        f"Cost (64 worlds, 520 Hz, numba, shared machine): offset {res['cost']['offset']['us_per_world_step']:.1f} us, "
        f"footprint {res['cost']['footprint']['us_per_world_step']:.1f} us per world and control step "
        f"({res['cost']['ratio_footprint_to_offset']:.1f}x).",
        "",
    ]
    (RESULTS / "footprint.md").write_text("\n".join(md))
    print("\n".join(md))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
