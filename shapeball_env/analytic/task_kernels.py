"""The tasks' scores and the observation vector of one world, compiled (numba) for ``fused``.

The same numbers as the numpy path, in the same precision: ``PositionTask`` and ``ObstacleTask``
(goal distance, dense or sparse, the obstacle's collision term; one-ball envs score the float32
goals of their Dict observation, as ``BatchCore.rewards``), ``VelocityFieldTask`` (Eq. 29),
``LimitCycleTask`` (Eq. 18 and the band; its ``"band"`` reward too) and ``FormationTask`` (the triangle's
sides, each ball's own or, ``"side_error"``, the largest for all); then
``BatchCore.rewards``' loss and collision penalties, and ``ObservationSpec.build``'s vector (each
entry float32, clipped to its bounds). ``task_params`` packs a task's constants into one
``TaskParams`` tuple, or returns None for a task it does not know (a subclass included: its own
methods may differ), which then keeps the numpy path. Positions in pixels, velocities pixel/s.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np
from numba import njit

from ..observation import ObservationSpec
from ..tasks import FormationTask, LimitCycleTask, ObstacleTask, PositionTask, Task, VelocityFieldTask

POSITION, OBSTACLE, VELOCITY_FIELD, LIMIT_CYCLE, FORMATION = range(5)
NO_BLOCK, GOALS_BLOCK, DESIRED_BLOCK = range(3)


class TaskParams(NamedTuple):
    """A task's constants for the compiled scores (pixel, pixel/s; unused fields 0)."""

    code: int
    lost_is_failure: bool
    sparse: bool  # position: -1 until within success_radius
    success_radius: float
    clearance_px: float  # obstacle: collision term below this gap to an obstacle
    collision_penalty: float
    centre_x: float  # limit cycle
    centre_y: float
    r_inner: float
    r_outer: float
    gamma: float
    band_tolerance_px: float
    target_side_px: float  # formation
    side_tolerance_px: float
    alternative_reward: bool  # limit cycle: "band"; formation: "side_error" (the tasks' other reward_type)
    tangential_weight_s_per_px: float  # limit cycle's band reward
    formation_bonus: float  # formation's side-error reward


def task_params(task: Task) -> TaskParams | None:
    """``task``'s ``TaskParams``, or None where the compiled scores do not cover its class."""
    kind = type(task)
    values: dict[str, Any] = dict.fromkeys(TaskParams._fields, 0.0)
    values.update(lost_is_failure=bool(task.lost_is_failure), sparse=False, alternative_reward=False)
    if kind in (PositionTask, ObstacleTask):
        t: PositionTask = task  # type: ignore[assignment]
        values.update(
            code=POSITION if kind is PositionTask else OBSTACLE,
            sparse=t.reward_type == "sparse",
            success_radius=float(t.success_radius),
        )
        if isinstance(task, ObstacleTask):
            values.update(clearance_px=float(task.clearance_px), collision_penalty=float(task.collision_penalty))
    elif kind is VelocityFieldTask:
        values.update(code=VELOCITY_FIELD)
    elif kind is LimitCycleTask:
        lc: LimitCycleTask = task  # type: ignore[assignment]
        values.update(
            code=LIMIT_CYCLE,
            centre_x=float(lc.centre[0]),
            centre_y=float(lc.centre[1]),
            r_inner=float(lc.r_inner),
            r_outer=float(lc.r_outer),
            gamma=float(lc.gamma),
            band_tolerance_px=float(lc.band_tolerance_px),
            alternative_reward=lc.reward_type == "band",
            tangential_weight_s_per_px=float(lc.tangential_weight_s_per_px),
        )
    elif kind is FormationTask:
        f: FormationTask = task  # type: ignore[assignment]
        values.update(
            code=FORMATION,
            target_side_px=float(f.target_side_px),
            side_tolerance_px=float(f.side_tolerance_px),
            alternative_reward=f.reward_type == "side_error",
            formation_bonus=float(f.formation_bonus),
        )
    else:
        return None
    values["code"] = int(values["code"])
    return TaskParams(**values)


def block_kind(spec: ObservationSpec) -> int:
    """The vector's task block as an int: none, goals or desired velocities."""
    return {None: NO_BLOCK, "goals": GOALS_BLOCK, "desired": DESIRED_BLOCK}[spec.task_block]


@njit(cache=True, inline="always")
def desired_velocity(t, lo, hi, n, positions, speed, direction, out):
    """The field tasks' desired velocities of worlds lo .. hi - 1's n balls at ``positions`` into ``out``
    (B, n, 2): Eq. (29) or Eq. (18)."""
    for w in range(lo, hi):
        for i in range(n):
            if t.code == VELOCITY_FIELD:
                out[w, i, 0], out[w, i, 1] = speed[w] * direction[w, 0], speed[w] * direction[w, 1]
            elif t.code == LIMIT_CYCLE:
                xd, yd = positions[w, i, 0] - t.centre_x, positions[w, i, 1] - t.centre_y
                rho2 = xd * xd + yd * yd
                v_i, v_o = t.r_inner**2 - rho2, t.r_outer**2 - rho2
                radial = v_i - 1.0 if v_i > 0 else (v_o - 1.0 if v_o < 0 else 0.0)
                out[w, i, 0], out[w, i, 1] = t.gamma * (-yd + xd * radial), t.gamma * (xd + yd * radial)


@njit(cache=True, inline="always")
def _goal_distance32(ax, ay, gx, gy):
    """|achieved - desired| in float32 arithmetic, as numpy on the float32 Dict goals."""
    dx, dy = np.float32(ax - gx), np.float32(ay - gy)
    return np.float32(math.sqrt(np.float32(dx * dx + dy * dy)))


@njit(cache=True, inline="always")
def task_scores(
    t, lo, hi, n, goal_dict, positions, velocities, goals, speed, achieved32, desired32, obstacles, desired, reward,
    success,
):  # fmt: skip
    """The task's reward (B, n) and success (B, n) of worlds lo .. hi - 1 (``Task.reward`` / ``Task.success``);
    ``speed`` (B,) the uniform field's episode speed, ``achieved32``, ``desired32`` (B, 2) the float32 Dict
    goals (one-ball goal tasks), ``desired`` (B, n, 2) the field's velocities (``desired_velocity``)."""
    for w in range(lo, hi):
        if t.code == POSITION or t.code == OBSTACLE:
            for i in range(n):
                if goal_dict:  # PositionTask.goal_reward on the float32 goals (ObstacleTask's in float64)
                    ax, ay = achieved32[w, 0], achieved32[w, 1]
                    if t.code == POSITION:
                        d32 = _goal_distance32(ax, ay, desired32[w, 0], desired32[w, 1])
                        r = -(1.0 if d32 >= np.float32(t.success_radius) else 0.0) if t.sparse else -float(d32)
                    else:
                        dx = np.float64(ax) - np.float64(desired32[w, 0])
                        dy = np.float64(ay) - np.float64(desired32[w, 1])
                        d = math.sqrt(dx * dx + dy * dy)
                        r = -(1.0 if d >= t.success_radius else 0.0) if t.sparse else -d
                else:
                    ax, ay = positions[w, i, 0], positions[w, i, 1]
                    dx, dy = ax - goals[w, i, 0], ay - goals[w, i, 1]
                    d = math.sqrt(dx * dx + dy * dy)
                    r = -(1.0 if d >= t.success_radius else 0.0) if t.sparse else -d
                if t.code == OBSTACLE:
                    gap = np.inf
                    for k in range(obstacles.shape[0]):
                        ox, oy = np.float64(ax) - obstacles[k, 0], np.float64(ay) - obstacles[k, 1]
                        gap = min(gap, math.sqrt(ox * ox + oy * oy))
                    r = r - t.collision_penalty * np.float64(gap < t.clearance_px)
                reward[w, i] = r
                dx, dy = positions[w, i, 0] - goals[w, i, 0], positions[w, i, 1] - goals[w, i, 1]
                success[w, i] = math.sqrt(dx * dx + dy * dy) < t.success_radius
        elif t.code == VELOCITY_FIELD or t.code == LIMIT_CYCLE:
            for i in range(n):
                ex, ey = velocities[w, i, 0] - desired[w, i, 0], velocities[w, i, 1] - desired[w, i, 1]
                err = math.sqrt(ex * ex + ey * ey)
                if t.code == VELOCITY_FIELD:
                    reward[w, i] = -err / speed[w]
                else:
                    xd, yd = positions[w, i, 0] - t.centre_x, positions[w, i, 1] - t.centre_y
                    rho = math.sqrt(xd * xd + yd * yd)
                    tol = t.band_tolerance_px
                    inside = rho >= t.r_inner - tol and rho <= t.r_outer + tol
                    if t.alternative_reward:  # "band": in the band, plus the speed along the orbit (clipped)
                        r_safe = max(rho, 1e-9)
                        v_t = (velocities[w, i, 0] * (-yd / r_safe) + velocities[w, i, 1] * (xd / r_safe)) * np.sign(
                            t.gamma
                        )
                        cap = abs(t.gamma) * t.r_outer
                        v_t = min(max(v_t, -cap), cap)
                        reward[w, i] = np.float64(inside) + t.tangential_weight_s_per_px * v_t
                    else:
                        reward[w, i] = -err - np.float64(not inside)
                success[w, i] = False
        elif t.code == FORMATION:  # side k joins balls k and k + 1; ball i owns sides i and i - 1
            worst, formed = 0.0, True
            if t.alternative_reward:  # "side_error": the largest side error, and whether all are in tolerance
                for k in range(n):
                    e_k = _side_error(positions, w, k, n, t.target_side_px)
                    worst, formed = max(worst, e_k), formed and e_k < t.side_tolerance_px
            for i in range(n):
                e_i = _side_error(positions, w, i, n, t.target_side_px)
                e_before = _side_error(positions, w, (i - 1) % n, n, t.target_side_px)
                if t.alternative_reward:  # "side_error": every ball -the largest side error, + the bonus in formation
                    reward[w, i] = -worst + t.formation_bonus * np.float64(formed)
                else:
                    reward[w, i] = -0.5 * (e_i + e_before)
                success[w, i] = e_i < t.side_tolerance_px and e_before < t.side_tolerance_px


@njit(cache=True, inline="always")
def _side_error(positions, w, k, n, target):
    """|side k of world ``w``'s formation (balls k and k + 1) - target| pixel."""
    dx, dy = positions[w, k, 0] - positions[w, (k + 1) % n, 0], positions[w, k, 1] - positions[w, (k + 1) % n, 1]
    return abs(math.sqrt(dx * dx + dy * dy) - target)


@njit(cache=True, inline="always")
def penalties(
    t, lo, hi, n, newly_lost, lost, positions, off_surface_penalty, clearance_px, collision_penalty, reward, clearance
):
    """``BatchCore.rewards``' penalties on worlds lo .. hi - 1's ``reward`` (B, n): the loss where it is a
    failure, then (``clearance_px`` >= 0: several balls) the collision term below ``clearance_px`` to another
    controlled ball on the surface; ``clearance`` (B, n) gets each ball's nearest such distance."""
    for w in range(lo, hi):
        if t.lost_is_failure:
            for i in range(n):
                reward[w, i] = reward[w, i] - off_surface_penalty * np.float64(newly_lost[w, i])
        if clearance_px >= 0.0:
            for i in range(n):
                c = np.inf
                for j in range(n):
                    if j != i and not lost[w, i] and not lost[w, j]:
                        dx, dy = positions[w, i, 0] - positions[w, j, 0], positions[w, i, 1] - positions[w, j, 1]
                        c = min(c, math.sqrt(dx * dx + dy * dy))
                clearance[w, i] = c
                reward[w, i] = reward[w, i] - collision_penalty * np.float64(c < clearance_px)


@njit(cache=True, inline="always")
def _clip32(value, low, high):
    """``value`` as float32, clipped to [low, high]."""
    return min(max(np.float32(value), low), high)


@njit(cache=True, inline="always")
def observe(
    lo, hi, n, vec, positions, velocities, block, goals, desired, obstacles, heights, observe_heights, low, high
):
    """Worlds lo .. hi - 1's observation vectors (``ObservationSpec.build``) into ``vec`` (B, size): each ball's
    x, y, vx, vy, the task block (goals or desired velocities), the obstacles, the heights (mm, (B, rows,
    cols)) if observed; float32, clipped."""
    for w in range(lo, hi):
        k = 0
        for i in range(n):
            vec[w, k] = _clip32(positions[w, i, 0], low[k], high[k])
            vec[w, k + 1] = _clip32(positions[w, i, 1], low[k + 1], high[k + 1])
            vec[w, k + 2] = _clip32(velocities[w, i, 0], low[k + 2], high[k + 2])
            vec[w, k + 3] = _clip32(velocities[w, i, 1], low[k + 3], high[k + 3])
            k += 4
        if block == GOALS_BLOCK:
            for i in range(n):
                vec[w, k] = _clip32(goals[w, i, 0], low[k], high[k])
                vec[w, k + 1] = _clip32(goals[w, i, 1], low[k + 1], high[k + 1])
                k += 2
        elif block == DESIRED_BLOCK:
            for i in range(n):
                vec[w, k] = _clip32(desired[w, i, 0], low[k], high[k])
                vec[w, k + 1] = _clip32(desired[w, i, 1], low[k + 1], high[k + 1])
                k += 2
        for j in range(obstacles.shape[0]):
            vec[w, k] = _clip32(obstacles[j, 0], low[k], high[k])
            vec[w, k + 1] = _clip32(obstacles[j, 1], low[k + 1], high[k + 1])
            k += 2
        if observe_heights:
            for a in range(heights.shape[1]):
                for b in range(heights.shape[2]):
                    vec[w, k] = _clip32(heights[w, a, b], low[k], high[k])
                    k += 1
