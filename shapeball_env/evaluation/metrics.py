"""The paper's performance measures as pure functions of recorded arrays.

Units: t in s, positions p(t) in pixel, velocities v(t) in pixel/s, heights in mm. Functions return
``nan`` where a quantity is undefined (a goal never reached, a speed never attained). The task of a
recorded :class:`~shapeball_env.evaluation.trajectory.Trajectory` picks the ones that fit it
(``Task.trajectory_metrics``, called by ``trajectory_metrics``); the columns of the harness's tables are:

==================== ===========================================================================
column               definition (g goal, s start, e field direction, c orbit centre)
==================== ===========================================================================
success / success_rate  the task's success flag at the last step, no ball lost (fraction of episodes)
reached              ever within 0.5 pixel of g
time_to_goal         first t with |p - g| < 0.5 (s)
settling_error       mean |p - g| over the last second (pixel)
final_distance       |p(t_end) - g| (pixel)
overshoot            max(0, max_t (p - g) . (g - s)/|g - s|) (pixel)
path_spread          max over trial pairs of the Hausdorff distance of their paths up to the goal
min_clearance        min_t,k |p - o_k| to static obstacles o_k, centre to centre (pixel)
min_ball_gap         min_t |p_i - p_j| between controlled balls (pixel)
rise_time            t(speed along e >= 0.9 v) - t(>= 0.1 v) (s), the paper's definition
rise_time_ss         the same toward the steady speed u_ss (median of the second half) (s)
steady_speed_ratio   u_ss / v; peak_speed max_t v . e (pixel/s)
direction_error_deg  angle from e to the end of the normalised mean trajectory (deg)
radius_*, time_in_band  |p - c| mean/std/min/max (pixel); fraction of samples in [r_i, r_o]
orbits               net turns about c, (unwrapped angle change) / 2 pi
time_to_formation    first t with all three sides within 0.5 pixel of the target side (s)
side_error, area_error  mean |s_k - s*| (pixel), |A - A*| (pixel^2) over the last second
effort_mean_mm/_max  mean / max of the applied height command over steps and actuators (mm)
balls_lost           controlled balls that left the surface; return: summed reward per agent
==================== ===========================================================================
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

NAN = float("nan")


# -- goal reaching (Experiment 2) -------------------------------------------------------------------
def distance_to_goal(positions: np.ndarray, goal: np.ndarray) -> np.ndarray:
    """d(t) = |p(t) - g| (pixel), positions (T, 2)."""
    return np.linalg.norm(np.asarray(positions, float) - np.asarray(goal, float), axis=-1)


def time_to_goal(t: np.ndarray, positions: np.ndarray, goal: np.ndarray, radius: float = 0.5) -> float:
    """First t with d(t) < radius (s); nan if never (radius 0.5 pixel = the tasks' success zone)."""
    inside = np.flatnonzero(distance_to_goal(positions, goal) < radius)
    return float(t[inside[0]]) if len(inside) else NAN


def settling_error(t: np.ndarray, positions: np.ndarray, goal: np.ndarray, window_s: float = 1.0) -> float:
    """Mean of d(t) over the last ``window_s`` seconds, t >= t_end - window_s (pixel)."""
    t = np.asarray(t, float)
    sel = t >= t[-1] - window_s - 1e-9
    return float(distance_to_goal(positions, goal)[sel].mean())


def overshoot(positions: np.ndarray, start: np.ndarray, goal: np.ndarray) -> float:
    """max(0, max_t (p(t) - g) . u), u = (g - s)/|g - s|: how far the ball passed the goal along the
    start-to-goal direction (pixel)."""
    s, g = np.asarray(start, float), np.asarray(goal, float)
    u = (g - s) / np.linalg.norm(g - s)
    return float(max(0.0, np.max((np.asarray(positions, float) - g) @ u)))


def path_until(positions: np.ndarray, goal: np.ndarray, radius: float = 0.5) -> np.ndarray:
    """The positions up to and including the first within ``radius`` of ``goal`` (the whole path if
    never): the paper's trials end when the ball reaches the goal."""
    inside = np.flatnonzero(distance_to_goal(positions, goal) < radius)
    return np.asarray(positions, float)[: inside[0] + 1] if len(inside) else np.asarray(positions, float)


def _resample_by_arclength(path: np.ndarray, n: int) -> np.ndarray:
    path = np.asarray(path, float)
    seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    if s[-1] == 0:
        return np.repeat(path[:1], n, axis=0)
    q = np.linspace(0.0, s[-1], n)
    return np.stack([np.interp(q, s, path[:, k]) for k in range(path.shape[1])], axis=1)


def hausdorff(a: np.ndarray, b: np.ndarray) -> float:
    """Symmetric Hausdorff distance between two point sets (pixel):
    max(max_{x in a} min_{y in b} |x - y|, max_{y in b} min_{x in a} |x - y|)."""
    d = np.linalg.norm(np.asarray(a, float)[:, None] - np.asarray(b, float)[None], axis=-1)
    return float(max(d.min(axis=1).max(), d.min(axis=0).max()))


def path_spread(paths: Sequence[np.ndarray], samples: int = 400) -> float:
    """Width of a bundle of paths (pixel): max over pairs (i, j) of the Hausdorff distance between
    paths i and j, each resampled at ``samples`` points evenly spaced in arc length.

    Independent of timing: two parallel straight paths 1 pixel apart have spread 1. nan for < 2 paths."""
    if len(paths) < 2:
        return NAN
    r = [_resample_by_arclength(p, samples) for p in paths]
    return max(hausdorff(r[i], r[j]) for i in range(len(r)) for j in range(i + 1, len(r)))


# -- step response (Experiment 1) -------------------------------------------------------------------
def first_crossing(t: np.ndarray, y: np.ndarray, level: float) -> float:
    """Linearly interpolated first time y(t) >= level; nan if never."""
    idx = np.flatnonzero(y >= level)
    if not len(idx):
        return NAN
    k = idx[0]
    if k == 0:
        return float(t[0])
    y0, y1 = y[k - 1], y[k]
    return float(t[k - 1] + (level - y0) / (y1 - y0) * (t[k] - t[k - 1]))


def rise_time(t: np.ndarray, speed: np.ndarray, target: float, low: float = 0.1, high: float = 0.9) -> float:
    """10-90 % rise time t_90 - t_10 (s) of ``speed`` (pixel/s) toward ``target``: t_x is the first
    time speed >= x * target, interpolated linearly between samples; nan if 90 % is never reached."""
    t, speed = np.asarray(t, float), np.asarray(speed, float)
    return first_crossing(t, speed, high * target) - first_crossing(t, speed, low * target)


def steady_speed(speed: np.ndarray) -> float:
    """u_ss = median of speed(t) over the second half of the record (pixel/s): the level a step
    response settles at, whether or not it reaches the target."""
    speed = np.asarray(speed, float)
    return float(np.median(speed[len(speed) // 2 :]))


def speed_along(velocities: np.ndarray, direction: np.ndarray) -> np.ndarray:
    """v(t) . e / |e| (pixel/s): the component of velocity along the field's direction e."""
    e = np.asarray(direction, float)
    return np.asarray(velocities, float) @ (e / np.linalg.norm(e))


def normalised_mean_trajectory(paths: Sequence[np.ndarray], samples: int = 501) -> np.ndarray:
    """The paper's direction processing (Sec. III-C1): (i) subtract each path's start, (ii) normalise
    time to [0, 1], (iii) resample to ``samples`` points, (iv) average over paths, (v) divide by the
    mean path's largest distance from the origin so that it ends within the unit circle.
    Returns (samples, 2)."""
    res = []
    for p in paths:
        p = np.asarray(p, float) - np.asarray(p, float)[0]
        tau = np.linspace(0.0, 1.0, len(p))
        q = np.linspace(0.0, 1.0, samples)
        res.append(np.stack([np.interp(q, tau, p[:, 0]), np.interp(q, tau, p[:, 1])], axis=1))
    mean = np.mean(res, axis=0)
    scale = np.linalg.norm(mean, axis=1).max()
    return mean / scale if scale > 0 else mean


def direction_error_deg(paths: Sequence[np.ndarray], direction: np.ndarray, samples: int = 501) -> float:
    """Signed angle (degrees, counter-clockwise positive, in (-180, 180]) from the field direction e
    to the end point of the normalised mean trajectory (the mean direction of travel)."""
    end = normalised_mean_trajectory(paths, samples)[-1]
    e = np.asarray(direction, float)
    ang = math.atan2(end[1], end[0]) - math.atan2(e[1], e[0])
    return float(math.degrees((ang + math.pi) % (2 * math.pi) - math.pi))


# -- obstacles -----------------------------------------------------------------------------------
def min_clearance(positions: np.ndarray, obstacles: np.ndarray) -> float:
    """min over t and obstacles k of |p(t) - o_k| (pixel, centre to centre); nan without obstacles."""
    obstacles = np.asarray(obstacles, float).reshape(-1, 2)
    if not len(obstacles):
        return NAN
    return float(np.linalg.norm(np.asarray(positions, float)[:, None] - obstacles[None], axis=-1).min())


# -- limit cycle (Experiment 3) -------------------------------------------------------------------
def orbit_radius(positions: np.ndarray, centre) -> np.ndarray:
    """rho(t) = |p(t) - c| (pixel)."""
    return np.linalg.norm(np.asarray(positions, float) - np.asarray(centre, float), axis=-1)


def orbit_radius_stats(positions: np.ndarray, centre) -> dict[str, float]:
    """Mean, std, min and max of rho(t) (pixel)."""
    r = orbit_radius(positions, centre)
    return {
        "radius_mean": float(r.mean()),
        "radius_std": float(r.std()),
        "radius_min": float(r.min()),
        "radius_max": float(r.max()),
    }


def time_in_band(positions: np.ndarray, centre, r_inner: float, r_outer: float) -> float:
    """Fraction of samples with r_inner <= rho(t) <= r_outer (0..1; equal-spaced samples)."""
    r = orbit_radius(positions, centre)
    return float(np.mean((r >= r_inner) & (r <= r_outer)))


def orbits_completed(positions: np.ndarray, centre) -> float:
    """Net number of turns about ``centre``: (unwrapped angle(t_end) - angle(t_0)) / (2 pi),
    counter-clockwise positive."""
    d = np.asarray(positions, float) - np.asarray(centre, float)
    a = np.unwrap(np.arctan2(d[:, 1], d[:, 0]))
    return float((a[-1] - a[0]) / (2 * math.pi))


# -- formation (Experiment 4) ----------------------------------------------------------------------
def side_lengths(positions: np.ndarray) -> np.ndarray:
    """(T, 3) side lengths |p1-p0|, |p2-p1|, |p0-p2| (pixel) of the triangle of three balls
    positions (T, 3, 2)."""
    p = np.asarray(positions, float)
    return np.stack([np.linalg.norm(p[:, (k + 1) % 3] - p[:, k], axis=-1) for k in range(3)], axis=1)


def triangle_area(positions: np.ndarray) -> np.ndarray:
    """(T,) area (pixel^2) by the shoelace formula, |(p1-p0) x (p2-p0)| / 2."""
    p = np.asarray(positions, float)
    a, b = p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]
    return 0.5 * np.abs(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0])


def time_to_formation(t: np.ndarray, positions: np.ndarray, target_side: float, tolerance_px: float = 0.5) -> float:
    """First t (s) with every side within ``tolerance_px`` of ``target_side``:
    max_k |s_k(t) - s*| <= tolerance_px; nan if never."""
    err = np.abs(side_lengths(positions) - target_side).max(axis=1)
    idx = np.flatnonzero(err <= tolerance_px)
    return float(np.asarray(t)[idx[0]]) if len(idx) else NAN


def equilateral_area(side: float) -> float:
    """Area (pixel^2) of an equilateral triangle of side ``side``: sqrt(3)/4 s^2."""
    return math.sqrt(3.0) / 4.0 * side * side


def formation_errors(
    t: np.ndarray, positions: np.ndarray, target_side: float, target_area: float, window_s: float = 1.0
) -> dict[str, float]:
    """Over the last ``window_s``: mean |s_k - s*| over sides and time (pixel), mean |A - A*| (pixel^2),
    and the mean side length and area."""
    t = np.asarray(t, float)
    sel = t >= t[-1] - window_s - 1e-9
    s, a = side_lengths(positions)[sel], triangle_area(positions)[sel]
    return {
        "side_error": float(np.abs(s - target_side).mean()),
        "area_error": float(np.abs(a - target_area).mean()),
        "side_mean": float(s.mean()),
        "area_mean": float(a.mean()),
    }


# -- any task --------------------------------------------------------------------------------------
def actuator_effort(heights_mm: np.ndarray) -> dict[str, float]:
    """Mean over steps and actuators of h (mm), and max over steps and actuators (mm)."""
    h = np.asarray(heights_mm, float)
    if h.size == 0:
        return {"effort_mean_mm": 0.0, "effort_max_mm": 0.0}
    return {"effort_mean_mm": float(h.mean()), "effort_max_mm": float(h.max())}


def velocity_error(velocities: np.ndarray, desired: np.ndarray) -> np.ndarray:
    """|v(t) - v_des(t)| (pixel/s), the paper's Fig. 5 bottom row before normalisation."""
    return np.linalg.norm(np.asarray(velocities, float) - np.asarray(desired, float), axis=-1)


def balls_lost(lost: np.ndarray) -> int:
    """Number of controlled balls that left the surface at any time; lost (T, m) bool."""
    return int(np.any(np.asarray(lost, bool), axis=0).sum())


# -- per recorded episode ----------------------------------------------------------------------------
# The task of a recorded episode picks which of these apply (``Task.trajectory_metrics``); each takes a
# :class:`~shapeball_env.evaluation.trajectory.Trajectory` and averages over its agents where several.
def trajectory_metrics(traj, success_radius: float | None = None, settle_window_s: float = 1.0) -> dict[str, float]:
    """The scalar metrics of one recorded episode: its task class (``traj.task["name"]`` looked up in
    ``shapeball_env.tasks.TASKS``) computes them from the arrays and its stored parameters
    (``Task.trajectory_metrics``); ``success_radius`` (pixel) overrides a goal task's own."""
    from ..tasks import task_class_of

    return task_class_of(traj.task).trajectory_metrics(
        traj, traj.task, success_radius=success_radius, settle_window_s=settle_window_s
    )


def episode_totals(traj) -> dict[str, float]:
    """Any task: return (summed reward per agent), steps, duration_s (s), balls_lost, effort_mean_mm /
    effort_max_mm (mm, from the applied commands) and, where the task reports success, success."""
    t, m = traj.time_s, traj.n_agents
    out: dict[str, float] = {
        "return": float(np.sum(traj.rewards) / max(m, 1)),
        "steps": float(traj.n_steps),
        "duration_s": float(t[-1] - t[0]),
        "balls_lost": float(balls_lost(traj.lost)),
    }
    out.update(actuator_effort(traj.commands_mm))
    if traj.meta.get("has_success"):
        out["success"] = float(np.all(traj.success[-1] & ~traj.lost[-1]))
    return out


def contact_metrics(traj) -> dict[str, float]:
    """Any task: min_clearance to the static obstacles (where there are any) and min_ball_gap between
    controlled balls (where several), centre to centre (pixel)."""
    t, pos, m = traj.time_s, traj.agent_positions, traj.n_agents
    out: dict[str, float] = {}
    if len(traj.obstacles):
        out["min_clearance"] = float(min(min_clearance(pos[:, i], traj.obstacles) for i in range(m)))
    if m > 1:
        others = [np.delete(pos, i, axis=1).reshape(len(t), -1, 2) for i in range(m)]
        out["min_ball_gap"] = float(min(np.linalg.norm(pos[:, i : i + 1] - others[i], axis=-1).min() for i in range(m)))
    return out


def goal_metrics(traj, radius: float = 0.5, settle_window_s: float = 1.0) -> dict[str, float]:
    """Goal tasks: time_to_goal (s), settling_error, overshoot, final_distance (pixel), averaged over
    the agents, and reached (every agent ever within ``radius`` pixel of its goal)."""
    t, pos = traj.time_s, traj.agent_positions
    per = [
        dict(
            time_to_goal=time_to_goal(t, pos[:, i], traj.goals[i], radius),
            settling_error=settling_error(t, pos[:, i], traj.goals[i], settle_window_s),
            overshoot=overshoot(pos[:, i], pos[0, i], traj.goals[i]),
            final_distance=float(distance_to_goal(pos[-1, i], traj.goals[i])),
        )
        for i in range(traj.n_agents)
    ]
    out = _mean_dicts(per)
    out["reached"] = float(all(np.isfinite(d["time_to_goal"]) for d in per))
    return out


def field_metrics(traj, speed: float, direction) -> dict[str, float]:
    """A uniform field of speed v (pixel/s) along ``direction``: rise_time (toward v, s),
    direction_error_deg (deg), steady_speed_ratio u_ss / v, rise_time_ss (toward u_ss, s), peak_speed
    (pixel/s)."""
    t, pos, vel, m = traj.time_s, traj.agent_positions, traj.agent_velocities, traj.n_agents
    v, e = speed, np.asarray(direction, float)
    out = {
        "rise_time": float(np.mean([rise_time(t, speed_along(vel[:, i], e), v) for i in range(m)])),
        "direction_error_deg": float(np.mean([direction_error_deg([pos[:, i]], e) for i in range(m)])),
    }
    speeds = [speed_along(vel[:, i][~traj.lost[:, i]], e) for i in range(m)]
    ss = [steady_speed(s) for s in speeds]
    out["steady_speed_ratio"] = float(np.mean(ss) / v)
    out["rise_time_ss"] = float(np.mean([rise_time(t[: len(s)], s, u) for s, u in zip(speeds, ss)]))
    out["peak_speed"] = float(np.max(speed_along(vel, e)))
    return out


def band_metrics(traj, centre, r_inner: float, r_outer: float) -> dict[str, float]:
    """An orbit about ``centre`` in the band [r_inner, r_outer] (pixel): radius_mean/std/min/max
    (pixel), time_in_band (0..1), orbits (turns), averaged over the agents."""
    pos, m = traj.agent_positions, traj.n_agents
    out = _mean_dicts([orbit_radius_stats(pos[:, i], centre) for i in range(m)])
    out["time_in_band"] = float(np.mean([time_in_band(pos[:, i], centre, r_inner, r_outer) for i in range(m)]))
    out["orbits"] = float(np.mean([orbits_completed(pos[:, i], centre) for i in range(m)]))
    return out


def formation_metrics(
    traj, target_side: float, target_area: float, tolerance_px: float = 0.5, settle_window_s: float = 1.0
) -> dict[str, float]:
    """Three balls in a triangle of side ``target_side`` (pixel): time_to_formation (s), side_error
    (pixel), area_error (pixel^2), side_mean, area_mean over the last ``settle_window_s``."""
    t, pos = traj.time_s, traj.agent_positions
    out = {"time_to_formation": time_to_formation(t, pos, target_side, tolerance_px)}
    out.update(formation_errors(t, pos, target_side, target_area, settle_window_s))
    return out


def _mean_dicts(ds: list[dict[str, float]]) -> dict[str, float]:
    return {k: float(np.mean([d[k] for d in ds])) for k in ds[0]}
