"""Where sysid's bias on PyBullet recordings comes from: the two backends' ball physics compared.

The ball fit replays windows on the analytic backend; PyBullet recordings came back with the rolling
resistance high and the damping low. Measured here, each on APF episodes (a v = 5 field, seed 17):

1. Normal force: the N / (M g) PyBullet's solver gives the applied rolling resistance, per substep
   in contact (the analytic model: 1 + v^T Hess H v / g over sqrt(1 + |grad H|^2), about 1).
2. Inertia and slope: a ball released on a static 1.8 mm-per-pixel ramp, both backends, no losses
   (closed form cos(theta) (3/5) g sin(theta)), once rolling along a line of skin vertices and once
   between them.
3. Numerical loss: PyBullet recordings without losses (no camera noise) fitted by the ball stage at
   the right camera shift: the losses PyBullet's own numerics look like to the analytic model, and the
   path gap of the windows, split by how fast the skin moved under them.
4. Skin resolution: that path gap on PyBullet ``default`` (4 skin vertex intervals per pixel, 2080 Hz),
   with 16 vertex intervals, and at the converged settings (16 and 8320 Hz).
5. Window selection: grid point 5 of ``sysid_grid.py`` (0.3 mm, 0.6 /s, camera noise 0.01 pixel)
   fitted from windows every 6 steps (the earlier fit) and from windows every step.
6. Filtered velocities: analytic recordings with almost no losses (0.003 mm,
   0.011 /s, the sim-to-real benchmark's low_losses model) whose velocities are the true ones, and the
   same with the paper's velocity filter (Eqs. 26-28, what a tracker reports), fitted by the ball stage
   from the recorded start velocities and with each window's start velocity fitted.

    python benchmarks/sysid_backend_gap.py      # about 2 min; writes benchmarks/results/sysid_backend_gap.md
"""

from __future__ import annotations

import contextlib
import json
import math
from pathlib import Path

import numpy as np
import pybullet as p

from shapeball_env.analytic.display import AnalyticDisplay
from shapeball_env.config import Dissipation, SimConfig
from shapeball_env.display import BallSpec
from shapeball_env.evaluation import evaluate
from shapeball_env.sim import sim_display
from shapeball_env.sysid.fit import _BallData, _minimise, _sigma, fit_ball

RESULTS = Path(__file__).parent / "results"
T = 1 / 26
G = 9.81


def config(b: float, c: float, tau_s: float = 0.06, delay_steps: int = 0, noise_px: float = 0.0) -> dict:
    display = {"actuator_tau_s": tau_s, "actuator_delay_s": delay_steps * T}
    display["dissipation"] = {"rolling_resistance_mm": b, "damping_per_s": c}
    return {"backend": "pybullet", "display": display, "sensing": {"noise_px": noise_px}}


def record(cfg: dict, fields: int = 2, positions: int = 0) -> list:
    """APF episodes on PyBullet: ``fields`` on a v = 5 field, then ``positions`` position runs."""
    kwargs = {"env_kwargs": {"config": cfg}, "progress": False}
    trajs = evaluate("apf", "ShapeBallVelocityField-v2", fields, 17, options={"speed": 5.0}, **kwargs)
    out = trajs.trajectories["apf"]
    if positions:
        out += evaluate("apf", "ShapeBall-v2", positions, 17, **kwargs).trajectories["apf"]
    return out


@contextlib.contextmanager
def logged_normal_force(log: list):
    """PyBullet's applied losses, each substep first logging N / (M g) summed over the skin contacts."""
    original = sim_display.SimDisplay._apply_losses

    def apply(self):
        for b in self._dynamic_ids:
            contacts = p.getContactPoints(bodyA=b, bodyB=self._skin_body, physicsClientId=self._cid)
            if contacts:
                log.append((sum(c[9] for c in contacts) / (self._mass_kg * G), len(contacts)))
        original(self)

    sim_display.SimDisplay._apply_losses = apply
    try:
        yield
    finally:
        sim_display.SimDisplay._apply_losses = original


def ramp_acceleration(cls, y_px: float) -> float:
    """Mean acceleration (pixel/s^2) down a static ramp (rising along x) from x = 7.5 over 1.15 s, no losses."""
    heights = np.tile(np.linspace(2.0, 18.0, 10)[:, None], (1, 10))
    d = cls(SimConfig(dissipation=Dissipation(0.0, 0.0)), [BallSpec()])
    d.reset(np.array([[7.5, y_px]]), seed=0)
    d.set_actual_heights_mm(heights)
    d.command(heights)
    v = [d.advance().velocities[0].copy() for _ in range(30)]
    d.close()
    t = np.arange(1, 31) * T
    return float(np.hypot(*(np.polyfit(t[3:], np.array(v)[3:, k], 1)[0] for k in (0, 1))))


def path_gap(display: dict | None = None) -> tuple:
    """(b, c, sigma b, sigma c, windows, gap by skin motion (pixel), rms gap (pixel)) of lossless PyBullet
    recordings (``display`` overrides) against the analytic ball stage."""
    cfg = config(0.0, 0.0)
    cfg["display"].update(display or {})
    b, c, sb, sc, nw, _, data = ball_fit(record(cfg), 0, 1)
    gap = -data.residual([0.0, 0.0])
    end = gap.reshape(13, nw, 2)[-1]
    motion = np.abs(np.diff(data.heights, axis=0)).mean(axis=(0, 2, 3))
    thirds = np.array_split(np.argsort(motion), 3)
    by_motion = [float(np.sqrt((end[t] ** 2).sum(-1).mean())) for t in thirds]
    return b, c, sb, sc, nw, by_motion, float(np.sqrt(np.mean(gap**2)))


def ball_fit(trajs, shift: int, stride: int) -> tuple:
    """(b, c, sigma b, sigma c, windows, correlation of b and c, data) of the ball stage at a known camera
    shift; the correlation from the Gauss-Newton covariance (J^T J)^-1 at the fit."""
    data = _BallData(trajs, SimConfig(), 13, shift, stride, 512)
    x, _, res = _minimise(lambda y: float(np.mean(data.residual(y) ** 2)), [0.05, 0.2], [0, 0], [2.0, 10.0], 64)
    sig = np.hypot(_sigma(data.residual, np.asarray(x, float), [0.01, 0.02], data.groups), res)
    at = np.maximum(x, [0.01, 0.02])  # central differences inside the bounds
    J = np.stack([data.residual(at + e) - data.residual(at - e) for e in np.diag([0.01, 0.02])], axis=1)
    cov = np.linalg.inv(J.T @ J)
    corr = float(cov[0, 1] / np.sqrt(cov[0, 0] * cov[1, 1]))
    return float(x[0]), float(x[1]), float(sig[0]), float(sig[1]), len(data.starts), corr, data


def main() -> int:
    out: dict = {}
    log: list = []
    with logged_normal_force(log):
        record(config(0.2, 1.0), fields=1)
    n = np.array(log)
    out["normal_force"] = {
        "mean": float(n[:, 0].mean()),
        "p10_p50_p90": np.percentile(n[:, 0], [10, 50, 90]).tolist(),
        "contact_points_mean": float(n[:, 1].mean()),
        "substeps": len(n),
    }
    theta = math.atan(16.0 / 9.0 / 60.0)
    out["ramp_px_s2"] = {
        "pybullet_on_vertex_line": ramp_acceleration(sim_display.SimDisplay, 5.0),
        "pybullet_between": ramp_acceleration(sim_display.SimDisplay, 4.3),
        "analytic": ramp_acceleration(AnalyticDisplay, 5.0),
        "closed_form": math.cos(theta) * 0.6 * G * math.sin(theta) / 0.06,
    }
    b, c, sb, sc, nw, by_motion, rms = path_gap()
    out["lossless"] = {"b_mm": b, "c_per_s": c, "sigma": [sb, sc], "windows": nw, "gap_px_by_skin_motion": by_motion}
    out["resolution"] = {
        name: dict(zip(("gap_px_by_skin_motion", "rms_px"), path_gap(display)[5:]))
        for name, display in (
            ("default (4 per pixel, 2080 Hz)", None),
            ("16 per pixel, 2080 Hz", {"skin_vertices_per_pixel": 16}),
            ("16 per pixel, 8320 Hz (converged)", {"skin_vertices_per_pixel": 16, "physics_hz": 8320.0}),
        )
    }
    noisy = record(config(0.3, 0.6, tau_s=0.02, delay_steps=3, noise_px=0.01), fields=2, positions=1)
    out["stride"] = {str(s): ball_fit(noisy, 0, s)[:6] for s in (6, 1)}
    out["velocity_filter"] = {}
    for filtered, fit_v in ((False, False), (True, False), (True, True)):
        cfg = {
            "backend": "analytic",
            "display": {
                "actuator_tau_s": 0.0053,
                "dissipation": {"rolling_resistance_mm": 0.003, "damping_per_s": 0.011},
            },
            "sensing": {"noise_px": 0.01, "velocity_filter": filtered},
        }
        trajs = record(cfg, fields=2, positions=1)
        r = fit_ball(trajs, SimConfig(), max_shift_steps=3, evals=48, fit_start_velocity=fit_v)
        name = ("the paper velocity filter" if filtered else "true velocities") + (
            ", each window's start velocity fitted" if fit_v else ", windows from the recorded velocity"
        )
        out["velocity_filter"][name] = {"values": r.values, "sigma": r.sigma}
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "sysid_backend_gap.json").write_text(json.dumps(out, indent=1))
    nf, lo, st = out["normal_force"], out["lossless"], out["stride"]
    md = [
        "# Where sysid's bias on PyBullet recordings comes from",
        "",
        "`python benchmarks/sysid_backend_gap.py` (APF on a v = 5 field, seed 17; see the script's docstring).",
        "",
        f"1. Normal force under the applied rolling resistance (PyBullet, 0.2 mm / 1 /s, {nf['substeps']} substeps "
        f"in contact): N / (M g) mean {nf['mean']:.4f}, 10/50/90 % {', '.join(f'{v:.3f}' for v in nf['p10_p50_p90'])}, "
        f"{nf['contact_points_mean']:.2f} contact points on average: the loss PyBullet applies is the model's.",
        f"2. Static ramp, no losses: {out['ramp_px_s2']['pybullet_between']:.4f} pixel/s^2 on PyBullet between "
        f"skin vertex lines ({out['ramp_px_s2']['pybullet_on_vertex_line']:.4f} along one), "
        f"{out['ramp_px_s2']['analytic']:.4f} analytic, {out['ramp_px_s2']['closed_form']:.4f} closed form: "
        "the same inertia (3/5) on both; PyBullet's triangulated skin adds up to 1 % where the ball rides "
        "its vertex lines.",
        f"3. PyBullet without losses, fitted by the analytic ball stage ({lo['windows']} windows, no camera noise): "
        f"b = {lo['b_mm']:.4f} +- {lo['sigma'][0]:.4f} mm, c = {lo['c_per_s']:.4f} +- {lo['sigma'][1]:.4f} /s: "
        "PyBullet's numerics add no net loss: the fit lands on zero (its sigma here is the search's resolution "
        "at the bound). The windows' path gap after 13 steps (pixel, rms) by the skin's motion under them, "
        "slowest to fastest third: "
        f"{', '.join(f'{v:.4f}' for v in lo['gap_px_by_skin_motion'])}: the backends part on a fast-moving skin.",
        "4. Skin resolution (the same lossless episodes; path gap after 13 steps by skin motion, and rms over "
        "all steps, pixel): "
        + "; ".join(
            f"{k}: {', '.join(f'{g:.4f}' for g in v['gap_px_by_skin_motion'])}, rms {v['rms_px']:.4f}"
            for k, v in out["resolution"].items()
        )
        + ". The gap is PyBullet default's discretisation (the skin's 15 mm facets, then the rate): converged "
        "PyBullet and the analytic model agree.",
        "5. Window selection (0.3 mm, 0.6 /s hidden, camera noise 0.01 pixel, right camera shift): windows every "
        f"6 steps ({st['6'][4]}) give b = {st['6'][0]:.3f} +- {st['6'][2]:.3f} mm, c = {st['6'][1]:.3f} +- "
        f"{st['6'][3]:.3f} /s; every step ({st['1'][4]}) b = {st['1'][0]:.3f} +- {st['1'][2]:.3f}, c = "
        f"{st['1'][1]:.3f} +- {st['1'][3]:.3f}. b and c correlate at "
        f"{st['1'][5]:.3f} in a 0.5 s window, so the few windows where the backends part move the fit along "
        "that valley; every window averages them.",
        "6. Filtered velocities (analytic recordings, 0.003 mm and 0.011 /s hidden, no camera latency): "
        + "; ".join(
            f"{k}: b = "
            f"{v['values']['rolling_resistance_mm']:.3f} +- {v['sigma']['rolling_resistance_mm']:.3f} mm, c = "
            f"{v['values']['damping_per_s']:.3f} +- {v['sigma']['damping_per_s']:.3f} /s, latency "
            f"{round(v['values']['latency_s'] / T)} periods"
            for k, v in out["velocity_filter"].items()
        )
        + ". Started from the recorded velocity, a filter's lagging estimate biases the fit; the recordings "
        "say their velocities are filtered (meta sensing), and sysid then fits each window's start velocity.",
    ]
    (RESULTS / "sysid_backend_gap.md").write_text("\n".join(md) + "\n")
    print("\n".join(md))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
