"""The paper's experiments as pass/fail criteria, and all of them at once on the batched analytic backend.

``criteria(values)`` turns measured values into the list ``[{name, bound, value, pass}]`` that
``benchmarks/reproduce_paper.py`` writes to ``summary.json`` (PyBullet) and the calibration
(``benchmarks/calibrate_paper.py``) scores (analytic). The bounds are the paper's (Sec. IV, Figs. 4-6);
where the paper gives a qualitative statement the bound makes it a number:

==========================  ===========================================================  =========
name                        measured                                                     bound
==========================  ===========================================================  =========
rise_time_v{2..8}           median 10-90 % rise time of the speed along the field to v   <= 0.5 s
                            (s; 6 trials; a trial never reaching 90 % counts as its      (v = 8:
                            4 s length)                                                   <= 0.9)
direction_error_deg         worst |direction error| of the mean trajectory, n_theta 0-4  <= 5 deg
position_reached            trials within 0.5 pixel of the goal (fraction of 10)         1
position_held               trials staying within 1 pixel after reaching (fraction)      1
position_spread_px          path spread of the bundle up to the goal (pixel)             <= 1.5
obstacle_clearance          trials with clearance >= 1 pixel to the obstacle (fraction)  1
obstacle_reached            trials reaching the goal past the obstacle (fraction)        1
limit_cycle_in_band         time in the band 2.5-3.5 pixel (fraction, 4 trials)          >= 0.95
limit_cycle_orbits          orbits in 4 trials of 90 s (scaled to shorter trials)        >= 20
formation_time_s            median time to formation (s; 7 trials; never: 10 s)          <= 2.5
==========================  ===========================================================  =========

``shortfall(values)`` is each criterion's violation relative to its bound (0 when it passes); the
calibration minimises their sum.
"""

from __future__ import annotations

import math
from typing import Any, cast

import numpy as np

from ..fields import direction
from ..plugins import BATCHED_POLICIES
from . import metrics as M

SPEEDS = (2, 3, 4, 5, 6, 7, 8)
N_THETAS = (0, 1, 2, 3, 4)
PAPER_TRIALS = {"step": 6, "position": 10, "obstacle": 10, "limit_cycle": 4, "formation": 7}
STEP_S, GOAL_S, ORBIT_S = 4.0, 10.0, 90.0
START, GOAL = (2.0, 8.0), (8.0, 2.0)


def rise_bound(v: float) -> float:
    return 0.5 if v < 8 else 0.9


# name -> (bound text, kind, bound): kind "max" passes value <= bound, "min" value >= bound
CRITERIA: dict[str, tuple[str, str, float]] = {
    **{f"rise_time_v{v}": (f"<= {rise_bound(v)} s (Fig. 4a)", "max", rise_bound(v)) for v in SPEEDS},
    "direction_error_deg": ("<= 5 deg (Fig. 4b: the mean paths follow the field)", "max", 5.0),
    "position_reached": ("10/10 (Fig. 5a)", "min", 1.0),
    "position_held": ("10/10 stay within 1 pixel (Fig. 5a: the ball settles)", "min", 1.0),
    "position_spread_px": ("<= 1.5 pixel (Fig. 5a: ~1)", "max", 1.5),
    "obstacle_clearance": (">= 1 pixel in 10/10 (Fig. 5b)", "min", 1.0),
    "obstacle_reached": ("10/10 (Fig. 5b)", "min", 1.0),
    "limit_cycle_in_band": (">= 0.95 of the time in 2.5-3.5 pixel (Fig. 5c)", "min", 0.95),
    "limit_cycle_orbits": (">= 20 orbits in 4 x 90 s (Fig. 5c)", "min", 20.0),
    "formation_time_s": ("<= 2.5 s (Fig. 6)", "max", 2.5),
}


def criteria(values: dict[str, float]) -> list[dict]:
    """``[{name, bound, value, pass}]`` for every criterion in ``values``."""
    out = []
    for name, (text, kind, bound) in CRITERIA.items():
        if name in values:
            v = float(values[name])
            ok = v <= bound + 1e-12 if kind == "max" else v >= bound - 1e-12
            out.append({"name": name, "bound": text, "value": v, "pass": bool(ok)})
    return out


def shortfall(values: dict[str, float]) -> dict[str, float]:
    """Per criterion max(0, violation) / |bound| (0 where it passes)."""
    out = {}
    for name, (_, kind, bound) in CRITERIA.items():
        v = float(values[name])
        out[name] = max(0.0, (v - bound) if kind == "max" else (bound - v)) / abs(bound)
    return out


# -- measures from recorded arrays (shared by the batched run and reproduce_paper) ---------------------
def censored_median(xs, limit: float) -> float:
    """Median with never-reached (nan) entries counted as ``limit``."""
    return float(np.median(np.where(np.isfinite(xs), xs, limit)))


def held(positions: np.ndarray, goal, radius: float = 0.5, hold: float = 1.0) -> bool:
    """Reached ``radius`` of the goal and never left ``hold`` afterwards."""
    d = M.distance_to_goal(positions, np.asarray(goal, float))
    k = np.flatnonzero(d < radius)
    return bool(len(k) and d[k[0] :].max() <= hold)


def position_start_options(seed: int, trials: int, jitter_px: float = 0.1) -> list[dict]:
    """The position trials' reset options: start (2, 8) jittered by +- jitter_px, goal (8, 2)."""
    rng = np.random.default_rng(seed)
    starts = np.array(START) + rng.uniform(-jitter_px, jitter_px, (trials, 2))
    return [{"start": [s.tolist()], "goal": [list(GOAL)]} for s in starts]


# -- the batched run ------------------------------------------------------------------------------------
def _rollout(env, policy, obs, steps: int, balls: int = 1):
    """Step every world ``steps`` times from observations ``obs``; (t (T+1,), positions (T+1, N, balls, 2),
    velocities, lost (T+1, N))."""
    batch = env.unwrapped.core.display
    s = batch.state()
    pos, vel, lost = [s.positions[:, :balls].copy()], [s.velocities[:, :balls].copy()], [~s.on_surface[:, 0]]
    gone = lost[0].copy()
    for _ in range(steps):
        # a ball far off the surface can overflow the batched APF's Gaussian into 0 * inf (NaN, in
        # baselines/apf/batched.py); such a world is lost already: command it flat
        heights = np.nan_to_num(policy.predict(obs)[0], nan=0.0)
        obs, _, term, _, _ = env.step(heights)
        s = batch.state()
        gone |= term | ~s.on_surface[:, :balls].all(1)
        pos.append(np.where(gone[:, None, None], pos[-1], s.positions[:, :balls]))
        vel.append(np.where(gone[:, None, None], vel[-1], s.velocities[:, :balls]))
        lost.append(gone.copy())
    t = np.arange(steps + 1) * env.unwrapped.dcfg.control_period_s
    return t, np.stack(pos), np.stack(vel), np.stack(lost)


def _reset_groups(env, groups: list[tuple[np.ndarray, dict]], seed: int):
    """Reset each group's worlds (mask) with its options; the observations of every world after the last."""
    n = env.num_envs
    obs = None
    for k, (mask, options) in enumerate(groups):
        seeds = [seed + 1000 * k + w for w in range(n)]
        obs, _ = env.reset(seed=seeds, options={**options, "reset_mask": mask})
    return obs


def batched_paper_values(config: dict, seed: int = 0, orbit_s: float = ORBIT_S, trials: dict | None = None) -> dict:
    """Every criterion's value for the env ``config`` (forced onto the analytic backend), the APF of
    Tables I/II (the "apf" of ``plugins.BATCHED_POLICIES``, which the baselines package provides), the
    paper's trial counts (``trials`` overrides), limit-cycle trials of ``orbit_s``."""
    from ..envs.vector import MultiBallVectorEnv, ShapeBallVectorEnv

    make_apf = BATCHED_POLICIES.factory("apf")
    tr = {**PAPER_TRIALS, **(trials or {})}
    cfg = {**config, "backend": "analytic"}
    dt = 1.0 / 26.0
    values: dict[str, float] = {}

    # Fig. 4: speeds at n_theta = 0 and directions at v = 4, one batch
    conds = [(v, 0) for v in SPEEDS] + [(4, n) for n in N_THETAS]
    k = tr["step"]
    env: ShapeBallVectorEnv | MultiBallVectorEnv = ShapeBallVectorEnv(len(conds) * k, "velocity_field", cfg)
    groups = []
    for c, (v, n) in enumerate(conds):
        mask = np.zeros(env.num_envs, bool)
        mask[c * k : (c + 1) * k] = True
        groups.append((mask, {"speed": v, "n_theta": n}))
    obs = _reset_groups(env, groups, seed)
    t, pos, vel, lost = _rollout(env, make_apf(env), obs, int(round(STEP_S / dt)))
    env.close()
    for c, (v, n) in enumerate(conds):
        e = direction(n)
        worlds = range(c * k, (c + 1) * k)
        if n == 0:
            rises = [M.rise_time(t, M.speed_along(vel[:, w, 0], e), v) for w in worlds]
            values[f"rise_time_v{v}"] = censored_median(rises, STEP_S)
            values[f"peak_ratio_v{v}"] = float(
                np.median([M.speed_along(vel[:, w, 0][~lost[:, w]], e).max() / v for w in worlds])
            )
        if v == 4:
            paths = [pos[:, w, 0][~lost[:, w]] for w in worlds]
            err = abs(M.direction_error_deg(paths, e))
            values["direction_error_deg"] = max(values.get("direction_error_deg", 0.0), err)

    # Fig. 5a, 5b: position, and with the obstacle at (5, 5)
    for task, name in (("position", "position"), ("obstacle", "obstacle")):
        k = tr[name]
        env = ShapeBallVectorEnv(k, task, cfg)
        opts = position_start_options(seed, k)
        obs = _reset_groups(env, [(np.arange(k) == w, opts[w]) for w in range(k)], seed)
        t, pos, _, lost = _rollout(env, make_apf(env), obs, int(round(GOAL_S / dt)))
        obstacles = env.unwrapped.task.obstacles
        env.close()
        paths = [pos[:, w, 0] for w in range(k)]
        reached = [np.isfinite(M.time_to_goal(t, p, np.array(GOAL))) and not lost[-1, w] for w, p in enumerate(paths)]
        values[f"{name}_reached"] = float(np.mean(reached))
        if name == "position":
            values["position_held"] = float(np.mean([held(p, GOAL) and not lost[-1, w] for w, p in enumerate(paths)]))
            values["position_spread_px"] = M.path_spread([M.path_until(p, np.array(GOAL)) for p in paths])
        else:
            values["obstacle_clearance"] = float(np.mean([M.min_clearance(p, obstacles) >= 1.0 for p in paths]))

    # Fig. 5c: the limit cycle
    k = tr["limit_cycle"]
    env = ShapeBallVectorEnv(k, "limit_cycle", cfg)
    obs = _reset_groups(env, [(np.ones(k, bool), {})], seed)
    band = cast(Any, env.unwrapped.task)  # the limit-cycle task
    centre, r_in, r_out = band.centre, band.r_inner, band.r_outer
    t, pos, _, lost = _rollout(env, make_apf(env), obs, int(round(orbit_s / dt)))
    env.close()
    values["limit_cycle_in_band"] = float(
        np.mean([time_in_band_alive(pos[:, w, 0], lost[:, w], centre, r_in, r_out) for w in range(k)])
    )
    orbits = sum(abs(M.orbits_completed(pos[:, w, 0], centre)) for w in range(k))
    values["limit_cycle_orbits"] = float(orbits * (ORBIT_S / orbit_s) * (PAPER_TRIALS["limit_cycle"] / k))

    # Fig. 6: formation, three balls, Table II
    k = tr["formation"]
    env = MultiBallVectorEnv(k, "formation", 3, cfg)
    obs = _reset_groups(env, [(np.ones(k, bool), {})], seed)
    side = cast(Any, env.unwrapped.task).target_side_px  # the formation task
    t, pos, _, lost = _rollout(env, make_apf(env), obs, int(round(GOAL_S / dt)), balls=3)
    env.close()
    times = [M.time_to_formation(t, pos[:, w], side) if not lost[-1, w] else math.nan for w in range(k)]
    values["formation_time_s"] = censored_median(times, GOAL_S)
    return values


def time_in_band_alive(positions, lost, centre, r_inner, r_outer) -> float:
    """Fraction of the trial in the band, the time after a loss counted outside."""
    r = M.orbit_radius(positions, centre)
    return float(np.mean((r >= r_inner) & (r <= r_outer) & ~np.asarray(lost)))
