"""The tasks' scores and the observation vector of one world, compiled (numba) for ``fused``.

The same numbers as the numpy path, in the same precision: ``PositionTask`` and ``ObstacleTask``
(goal distance, dense or sparse, the obstacle's collision term; one-ball envs score the float32
goals of their Dict observation, as ``BatchCore.rewards``), ``VelocityFieldTask`` (Eq. 29),
``LimitCycleTask`` (Eq. 18 and the band) and ``FormationTask`` (the triangle's sides); then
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


def task_params(task: Task) -> TaskParams | None:
    """``task``'s ``TaskParams``, or None where the compiled scores do not cover its class."""
    kind = type(task)
    values: dict[str, Any] = dict.fromkeys(TaskParams._fields, 0.0)
    values.update(lost_is_failure=bool(task.lost_is_failure), sparse=False)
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
        )
    elif kind is FormationTask:
        f: FormationTask = task  # type: ignore[assignment]
        values.update(
            code=FORMATION, target_side_px=float(f.target_side_px), side_tolerance_px=float(f.side_tolerance_px)
        )
    else:
        return None
    values["code"] = int(values["code"])
    return TaskParams(**values)


def block_kind(spec: ObservationSpec) -> int:
    """The vector's task block as an int: none, goals or desired velocities."""
    return {None: NO_BLOCK, "goals": GOALS_BLOCK, "desired": DESIRED_BLOCK}[spec.task_block]


@njit(cache=True, inline="always")
def desired_velocity(t, pos, speed, direction, out):
    """The field tasks' desired velocities (n, 2) at ``pos`` into ``out``: Eq. (29) or Eq. (18)."""
    for i in range(pos.shape[0]):
        if t.code == VELOCITY_FIELD:
            out[i, 0], out[i, 1] = speed * direction[0], speed * direction[1]
        elif t.code == LIMIT_CYCLE:
            xd, yd = pos[i, 0] - t.centre_x, pos[i, 1] - t.centre_y
            rho2 = xd * xd + yd * yd
            v_i, v_o = t.r_inner**2 - rho2, t.r_outer**2 - rho2
            radial = v_i - 1.0 if v_i > 0 else (v_o - 1.0 if v_o < 0 else 0.0)
            out[i, 0], out[i, 1] = t.gamma * (-yd + xd * radial), t.gamma * (xd + yd * radial)


@njit(cache=True, inline="always")
def _goal_distance32(ax, ay, gx, gy):
    """|achieved - desired| in float32 arithmetic, as numpy on the float32 Dict goals."""
    dx, dy = np.float32(ax - gx), np.float32(ay - gy)
    return np.float32(math.sqrt(np.float32(dx * dx + dy * dy)))


@njit(cache=True, inline="always")
def task_scores(t, goal_dict, pos, vel, goals, speed, achieved32, desired32, obstacles, desired, reward, success):
    """The task's reward (n,) and success (n,) of one world (``Task.reward`` / ``Task.success``);
    ``speed`` the uniform field's episode speed, ``achieved32``, ``desired32`` the float32 Dict goals
    (one-ball goal tasks), ``desired`` the field's velocities (``desired_velocity``)."""
    n = pos.shape[0]
    if t.code == POSITION or t.code == OBSTACLE:
        for i in range(n):
            if goal_dict:  # PositionTask.goal_reward on the float32 goals (ObstacleTask's in float64)
                ax, ay = achieved32[0], achieved32[1]
                if t.code == POSITION:
                    d32 = _goal_distance32(ax, ay, desired32[0], desired32[1])
                    r = -(1.0 if d32 >= np.float32(t.success_radius) else 0.0) if t.sparse else -float(d32)
                else:
                    dx, dy = np.float64(ax) - np.float64(desired32[0]), np.float64(ay) - np.float64(desired32[1])
                    d = math.sqrt(dx * dx + dy * dy)
                    r = -(1.0 if d >= t.success_radius else 0.0) if t.sparse else -d
            else:
                ax, ay = pos[i, 0], pos[i, 1]
                dx, dy = ax - goals[i, 0], ay - goals[i, 1]
                d = math.sqrt(dx * dx + dy * dy)
                r = -(1.0 if d >= t.success_radius else 0.0) if t.sparse else -d
            if t.code == OBSTACLE:
                gap = np.inf
                for k in range(obstacles.shape[0]):
                    ox, oy = np.float64(ax) - obstacles[k, 0], np.float64(ay) - obstacles[k, 1]
                    gap = min(gap, math.sqrt(ox * ox + oy * oy))
                r = r - t.collision_penalty * np.float64(gap < t.clearance_px)
            reward[i] = r
            dx, dy = pos[i, 0] - goals[i, 0], pos[i, 1] - goals[i, 1]
            success[i] = math.sqrt(dx * dx + dy * dy) < t.success_radius
    elif t.code == VELOCITY_FIELD or t.code == LIMIT_CYCLE:
        for i in range(n):
            ex, ey = vel[i, 0] - desired[i, 0], vel[i, 1] - desired[i, 1]
            err = math.sqrt(ex * ex + ey * ey)
            if t.code == VELOCITY_FIELD:
                reward[i] = -err / speed
            else:
                xd, yd = pos[i, 0] - t.centre_x, pos[i, 1] - t.centre_y
                rho = math.sqrt(xd * xd + yd * yd)
                tol = t.band_tolerance_px
                inside = rho >= t.r_inner - tol and rho <= t.r_outer + tol
                reward[i] = -err - np.float64(not inside)
            success[i] = False
    elif t.code == FORMATION:  # side k joins balls k and k + 1; ball i owns sides i and i - 1
        e = np.empty(n)
        for k in range(n):
            dx, dy = pos[k, 0] - pos[(k + 1) % n, 0], pos[k, 1] - pos[(k + 1) % n, 1]
            e[k] = abs(math.sqrt(dx * dx + dy * dy) - t.target_side_px)
        for i in range(n):
            reward[i] = -0.5 * (e[i] + e[i - 1])
            success[i] = e[i] < t.side_tolerance_px and e[i - 1] < t.side_tolerance_px


@njit(cache=True, inline="always")
def penalties(t, newly_lost, lost, pos, off_surface_penalty, clearance_px, collision_penalty, reward, clearance):
    """``BatchCore.rewards``' penalties on one world's ``reward`` (n,): the loss where it is a failure,
    then (``clearance_px`` >= 0: several balls) the collision term below ``clearance_px`` to another
    controlled ball on the surface; ``clearance`` (n,) gets each ball's nearest such distance."""
    n = pos.shape[0]
    if t.lost_is_failure:
        for i in range(n):
            reward[i] = reward[i] - off_surface_penalty * np.float64(newly_lost[i])
    if clearance_px >= 0.0:
        for i in range(n):
            c = np.inf
            for j in range(n):
                if j != i and not lost[i] and not lost[j]:
                    dx, dy = pos[i, 0] - pos[j, 0], pos[i, 1] - pos[j, 1]
                    c = min(c, math.sqrt(dx * dx + dy * dy))
            clearance[i] = c
            reward[i] = reward[i] - collision_penalty * np.float64(c < clearance_px)


@njit(cache=True, inline="always")
def _put(vec, k, value, low, high):
    vec[k] = min(max(np.float32(value), low[k]), high[k])


@njit(cache=True, inline="always")
def observe(vec, pos, vel, block, goals, desired, obstacles, heights, observe_heights, low, high):
    """One world's observation vector (``ObservationSpec.build``): each ball's x, y, vx, vy, the task
    block (goals or desired velocities), the obstacles, the heights (mm) if observed; float32, clipped."""
    n, k = pos.shape[0], 0
    for i in range(n):
        for value in (pos[i, 0], pos[i, 1], vel[i, 0], vel[i, 1]):
            _put(vec, k, value, low, high)
            k += 1
    if block != NO_BLOCK:
        src = goals if block == GOALS_BLOCK else desired
        for i in range(n):
            _put(vec, k, src[i, 0], low, high)
            _put(vec, k + 1, src[i, 1], low, high)
            k += 2
    for j in range(obstacles.shape[0]):
        _put(vec, k, obstacles[j, 0], low, high)
        _put(vec, k + 1, obstacles[j, 1], low, high)
        k += 2
    if observe_heights:
        for a in range(heights.shape[0]):
            for b in range(heights.shape[1]):
                _put(vec, k, heights[a, b], low, high)
                k += 1
