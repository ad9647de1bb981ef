"""The two-stage fit of ``shapeball_env.sysid`` (see the package docstring). Units: mm, s, pixel."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..analytic import AnalyticBatch
from ..analytic.config import AnalyticConfig
from ..config import Dissipation, SensingConfig, SimConfig, rates_for_period
from ..display import BallSpec
from ..evaluation.trajectory import Trajectory
from ..sim.actuators import Actuators

DEFAULT_PERIOD_S = SimConfig().control_period_s  # 1/26 s, the paper's display

MAX_TAU_S, MAX_INV_RATE = 0.5, 0.05  # search bounds: lag (s); 1 / top speed (s/mm; 0 = no limit)
MAX_ROLLING_MM, MAX_DAMPING = 2.0, 10.0


@dataclass
class SysIdResult:
    """Fitted values, their 1-sigma uncertainty (same keys) and the fit's residuals."""

    values: dict[str, float]
    sigma: dict[str, float]
    residuals: dict[str, float] = field(default_factory=dict)
    control_period_s: float = DEFAULT_PERIOD_S  # of the recordings

    def config(self) -> dict:
        """An env config (``gym.make(id, config=...)``) with the fitted physics; for recordings at a
        control period other than 1/26 s also that period and simulation rates that fit it
        (``config.rates_for_period``)."""
        v = self.values
        out: dict[str, Any] = {
            "display": {
                "actuator_delay_s": v["actuator_delay_s"],
                "actuator_tau_s": v["actuator_tau_s"],
                "actuator_max_rate_mm_s": v["actuator_max_rate_mm_s"],
                "gain_spread": v["gain_spread"],
                "dissipation": {
                    "rolling_resistance_mm": v["rolling_resistance_mm"],
                    "damping_per_s": v["damping_per_s"],
                },
            },
            "sensing": {"latency_s": v["latency_s"]},
        }
        if not math.isclose(self.control_period_s, DEFAULT_PERIOD_S):
            rates = rates_for_period(self.control_period_s)
            out["display"].update(control_period_s=self.control_period_s, physics_hz=rates["physics_hz"])
            out["sensing"]["camera_hz"] = rates["camera_hz"]
            out["analytic"] = {"physics_hz": rates["analytic_hz"]}
        return out

    def table(self) -> str:
        rows = [f"{k:24s} {self.values[k]:10.4g} +- {self.sigma.get(k, math.nan):.2g}" for k in self.values]
        rows += [f"{k:24s} {v:10.4g}" for k, v in self.residuals.items()]
        return "\n".join(rows)


def _minimise(f, x0, lo, hi, evals: int = 120, seed: int = 1):
    """Bounded minimum of f over a box (CMA-ES in unit coordinates)."""
    import cma

    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    u0 = (np.asarray(x0, float) - lo) / (hi - lo)
    es = cma.CMAEvolutionStrategy(
        u0, 0.3, {"bounds": [0, 1], "maxfevals": evals, "seed": seed, "verbose": -9, "popsize": 8}
    )
    es.optimize(lambda u: f(lo + np.clip(u, 0, 1) * (hi - lo)))
    u = np.clip(es.result.xbest, 0, 1)
    return lo + u * (hi - lo), float(es.result.fbest)


def _sigma(residual_fn, x, scale) -> np.ndarray:
    """1-sigma of x from the Gauss-Newton covariance of residual_fn at x (central differences)."""
    r0 = residual_fn(x)
    cols = []
    for i, h in enumerate(scale):
        e = np.zeros_like(x)
        e[i] = h
        cols.append((residual_fn(x + e) - residual_fn(np.maximum(x - e, 0.0))) / (x[i] + h - max(x[i] - h, 0.0)))
    J = np.stack(cols, axis=1)
    s2 = float(r0 @ r0) / max(len(r0) - len(x), 1)
    seen = np.abs(J).max(axis=0) > 0  # a parameter the residuals do not depend on: sigma inf
    out = np.full(len(x), math.inf)
    try:
        out[seen] = np.sqrt(np.diag(np.linalg.inv(J[:, seen].T @ J[:, seen])) * s2)
    except np.linalg.LinAlgError:
        pass
    return out


# -- stage 1: actuators ---------------------------------------------------------------------------------
class _ActuatorData:
    """The episodes' commands and heights, padded to one length (mask marks the recorded steps)."""

    def __init__(self, trajs: Sequence[Trajectory], base: SimConfig):
        T = max(t.n_steps for t in trajs)
        self.base = base
        self.C = np.zeros((T, len(trajs), *base.shape))
        self.H = np.zeros((T, len(trajs), *base.shape))
        self.mask = np.zeros((T, len(trajs)), bool)
        for i, t in enumerate(trajs):
            self.C[: t.n_steps, i] = t.commands_mm
            self.H[: t.n_steps, i] = t.heights_mm[1:]
            self.mask[: t.n_steps, i] = True

    def replay(self, delay_steps: int, tau: float, inv_rate: float, gains=None) -> np.ndarray:
        """Heights (T, N, rows, cols) the shared actuator model gives for the recorded commands."""
        cfg = dataclasses.replace(
            self.base,
            actuator_tau_s=float(tau),
            actuator_delay_s=delay_steps * self.base.control_period_s,
            actuator_max_rate_mm_s=0.0 if inv_rate <= 1e-9 else 1.0 / inv_rate,
            gain_spread=0.0,
        )
        act = Actuators(self.C.shape[1], cfg)
        if gains is not None:
            act.gains[:] = gains
        out = np.empty_like(self.H)
        for k in range(len(self.C)):
            act.command[:] = self.C[k]
            act.begin_period()
            for _ in range(cfg.skin_updates_per_step):
                act.update()
            out[k] = act.actual
        return out

    def residual(self, delay_steps, x, gains=None) -> np.ndarray:
        return (self.replay(delay_steps, x[0], x[1], gains) - self.H)[self.mask].ravel()


def fit_actuators(
    trajs: Sequence[Trajectory], base: SimConfig, max_delay_steps: int = 6, evals: int = 120
) -> SysIdResult:
    """Stage 1. The top speed is only seen where the recordings drove an actuator at it: a fitted speed
    above 1.2x the fastest recorded motion (``max_observed_rate_mm_s``) is reported as 0 (no limit seen)."""
    data = _ActuatorData(trajs, base)
    best = None
    for d in range(max_delay_steps + 1):
        x, f = _minimise(
            lambda x, d=d: float(np.mean(data.residual(d, x) ** 2)),
            [0.05, 0.005],
            [0, 0],
            [MAX_TAU_S, MAX_INV_RATE],
            evals,
        )
        if best is None or f < best[2]:
            best = (d, x, f)
    assert best is not None  # max_delay_steps >= 0: at least one delay was fitted
    d, x, _ = best
    unit = data.replay(d, x[0], x[1])[data.mask]  # (samples, rows, cols)
    H = data.H[data.mask]
    den = (unit * unit).sum(0)
    strong = den > 1e-3 * max(den.max(), 1e-12)
    gains = np.where(strong, (H * unit).sum(0) / np.where(strong, den, 1.0), 1.0)
    spread = float(gains[strong].std()) if strong.sum() > 1 else 0.0
    sig = _sigma(lambda y: data.residual(d, y), np.asarray(x, float), [1e-3, 1e-4])
    dt = base.control_period_s / base.skin_updates_per_step
    observed = float(np.abs(np.diff(np.concatenate([np.zeros((1, *data.H.shape[1:])), data.H]), axis=0)).max() / dt)
    rate = 0.0 if x[1] <= 1e-4 else 1.0 / x[1]
    if rate > 1.2 * observed:
        rate = 0.0
    rate_sigma = 0.0 if rate == 0.0 else sig[1] / x[1] ** 2
    rms = float(np.sqrt(np.mean(data.residual(d, x) ** 2)))
    T = base.control_period_s
    return SysIdResult(
        {
            "actuator_delay_s": d * T,
            "actuator_tau_s": float(x[0]),
            "actuator_max_rate_mm_s": rate,
            "gain_spread": spread,
        },
        {"actuator_delay_s": T / 2, "actuator_tau_s": float(sig[0]), "actuator_max_rate_mm_s": float(rate_sigma)},
        {"heights_rms_mm": rms, "max_observed_rate_mm_s": observed},
    )


# -- stage 2: the ball ----------------------------------------------------------------------------------
class _BallData:
    """Windows of ``window`` steps of agent 0 replayed under the recorded heights, camera shift L."""

    def __init__(self, trajs: Sequence[Trajectory], base: SimConfig, window: int, shift: int, stride: int):
        starts = []
        for i, t in enumerate(trajs):
            lost = t.lost[:, 0] if t.lost.size else np.zeros(t.n_steps + 1, bool)
            for j0 in range(0, t.n_steps - window - shift + 1, stride):
                if not lost[j0 : j0 + window + shift + 1].any():
                    starts.append((i, j0))
        self.trajs, self.starts, self.window, self.shift = trajs, starts, window, shift
        self.base = dataclasses.replace(
            base, actuator_tau_s=0.0, actuator_delay_s=0.0, actuator_max_rate_mm_s=0.0, gain_spread=0.0
        )
        n_obs = len(trajs[0].obstacles)
        self.balls = [BallSpec()] + [BallSpec(colour="white", static=True)] * n_obs

    def residual(self, x) -> np.ndarray:
        if not self.starts:
            return np.zeros(0)
        cfg = dataclasses.replace(self.base, dissipation=Dissipation(float(x[0]), float(x[1])))
        n, L, K = len(self.starts), self.shift, self.window
        analytic = AnalyticConfig(physics_hz=rates_for_period(cfg.control_period_s)["analytic_hz"])
        batch = AnalyticBatch(n, cfg, self.balls, SensingConfig(), analytic)
        pos0 = np.stack([np.concatenate([t.positions[j0 + L, :1], t.obstacles]) for t, j0 in self._w()])
        batch.reset(np.arange(n), pos0, seeds=np.zeros(n, int))
        batch.set_ball_velocities(np.arange(n), np.stack([t.velocities[j0 + L, :1] for t, j0 in self._w()]))
        batch.set_actual_heights_mm(np.arange(n), np.stack([t.heights_mm[j0] for t, j0 in self._w()]))
        err = []
        for i in range(K):
            s = batch.step(np.stack([t.heights_mm[j0 + i + 1] for t, j0 in self._w()]))
            rec = np.stack([t.positions[j0 + i + 1 + L, 0] for t, j0 in self._w()])
            err.append(np.where(s.on_surface[:, :1], s.positions[:, 0] - rec, 0.0))
        return np.concatenate(err).ravel()

    def _w(self):
        return [(self.trajs[i], j0) for i, j0 in self.starts]


def fit_ball(
    trajs: Sequence[Trajectory],
    base: SimConfig,
    window_steps: int = 13,
    max_shift_steps: int = 8,
    evals: int = 80,
) -> SysIdResult:
    """Stage 2."""
    best = None
    for L in range(max_shift_steps + 1):
        data = _BallData(trajs, base, window_steps, L, stride=max(window_steps // 2, 1))
        if not data.starts:
            break
        x, f = _minimise(
            lambda x, data=data: float(np.mean(data.residual(x) ** 2)),
            [0.05, 0.2],
            [0, 0],
            [MAX_ROLLING_MM, MAX_DAMPING],
            evals,
        )
        if best is None or f < best[2]:
            best = (L, x, f, data)
    if best is None:
        raise ValueError(f"no window of {window_steps} steps with the ball on the surface in the recordings")
    L, x, f, data = best
    sig = _sigma(data.residual, np.asarray(x, float), [0.01, 0.02])
    T = base.control_period_s
    return SysIdResult(
        {"rolling_resistance_mm": float(x[0]), "damping_per_s": float(x[1]), "latency_s": L * T},
        {"rolling_resistance_mm": float(sig[0]), "damping_per_s": float(sig[1]), "latency_s": T / 2},
        {"positions_rms_px": float(math.sqrt(f)), "windows": float(len(data.starts))},
    )


def fit(
    trajs: Sequence[Trajectory],
    base: SimConfig | None = None,
    window_steps: int = 13,
    max_delay_steps: int = 6,
    max_shift_steps: int = 8,
    evals: int = 100,
) -> SysIdResult:
    """Both stages on ``trajs`` (one display geometry); ``base`` the display the recordings came from
    (skin kernel, size; default ``SimConfig()`` with the recordings' rows, cols, period, max height)."""
    if not trajs:
        raise ValueError("sysid needs at least one recorded episode")
    m = trajs[0].meta
    period = float(m.get("control_period_s", DEFAULT_PERIOD_S))
    base = base or SimConfig(
        rows=int(m.get("rows", 10)),
        cols=int(m.get("cols", 10)),
        control_period_s=period,
        max_height_mm=float(m.get("max_height_mm", 20.0)),
        physics_hz=rates_for_period(period)["physics_hz"],
    )
    a = fit_actuators(trajs, base, max_delay_steps, evals)
    b = fit_ball(trajs, base, window_steps, max_shift_steps, evals)
    values, sigma, residuals = {**a.values, **b.values}, {**a.sigma, **b.sigma}, {**a.residuals, **b.residuals}
    return SysIdResult(values, sigma, residuals, base.control_period_s)
