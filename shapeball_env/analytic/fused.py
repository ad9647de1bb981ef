"""The env's whole step for every analytic world in one compiled call (numba, worlds in parallel).

``transition`` runs per world, in this order: the commanded heights validated (finite; clipped to
[0, max_height_mm] mm, the clipped entries counted; a non-finite entry anywhere stops it before any
world moves), the actuators (``models.actuators``: the latched and delayed target, then at each skin
update the lag and rate limit), the padded skin (``surface.padded_heights``), the physics substeps
(``kernel_numba.roll_worlds``), the balls' state in pixels, the balls lost (centre off
[0, rows] x [0, cols]), and from ``task_kernels`` the field's desired velocities, the observation
vector, the task's rewards and success and the core's penalties. The worlds go in blocks of ``BLOCK``
(a block's substeps interleaved, which keeps the core busy while one world's substep waits on its
last); each world is computed alone, so its numbers do not depend on the batch size, the blocks or the
number of threads.

With camera sensing on, the substeps stop at each camera frame and ``camera_numba.sample_block``
takes it on the batch's ``BatchCamera`` arrays; the observation, rewards and balls lost then read the
camera's delivered state, as on the staged path.

``CompiledTransition`` binds the kernel to an ``AnalyticBatch`` and the episode arrays of a
``BatchCore`` (``BatchCore.transition`` uses it where the batch offers one: the numba backend without
the skin push or the actuators' second order, on a task ``task_kernels`` covers); everything else keeps
the numpy path, which it equals to rounding. Units: pixel, pixel/s, mm outside; SI in the physics.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit, prange

from ..observation import ObservationSpec
from ..tasks import Task
from . import task_kernels as tk
from .camera_numba import sample_block
from .kernel_numba import PARALLEL_MIN_WORLDS, roll_worlds, serial_twin
from .surface import PAD

BLOCK = 32  # worlds stepped together, their substeps interleaved


class FusedStep(NamedTuple):
    """What one compiled step returns (leading B): the validated ``heights`` (mm), ``n_clipped``
    entries, ``newly_lost`` balls, the ``observations`` (vector, or the goal Dict), per-ball
    ``rewards``, ``success``, ``desired`` velocities (pixel/s), ``clearance`` (pixel) and a copy of
    the ``actual`` actuator heights after the period (mm)."""

    heights: np.ndarray
    n_clipped: np.ndarray
    newly_lost: np.ndarray
    observations: np.ndarray | dict[str, np.ndarray]
    rewards: np.ndarray
    success: np.ndarray
    desired: np.ndarray
    clearance: np.ndarray
    actual: np.ndarray


@njit(cache=True, inline="always")
def all_finite(actions):
    """Whether every action is a finite number (checked before any world moves)."""
    for w in range(actions.shape[0]):
        for i in range(actions.shape[1]):
            for j in range(actions.shape[2]):
                if not math.isfinite(actions[w, i, j]):
                    return False
    return True


@njit(cache=True, inline="always")
def validate(actions, heights, n_clipped, lo, hi, max_h):
    """Worlds lo .. hi - 1's actions clipped to [0, max_h] into ``heights``, the clipped entries counted."""
    for w in range(lo, hi):
        count = 0
        for i in range(actions.shape[1]):
            for j in range(actions.shape[2]):
                a = np.float64(actions[w, i, j])
                h = min(max(a, 0.0), max_h)
                count += h != a
                heights[w, i, j] = h
        n_clipped[w] = count


@njit(cache=True, inline="always")
def latch_target(lo, hi, command, gains, history, count, delay, target, max_h):
    """``Actuators.begin_period`` for worlds lo .. hi - 1: clip(gain command) latched, the delayed one in force."""
    q = history.shape[0]
    rows, cols = command.shape[1], command.shape[2]
    for w in range(lo, hi):
        if q == 1:
            for i in range(rows):
                for j in range(cols):
                    target[w, i, j] = min(max(gains[w, i, j] * command[w, i, j], 0.0), max_h)
        else:
            slot = count[w] % q
            for i in range(rows):
                for j in range(cols):
                    history[slot, w, i, j] = min(max(gains[w, i, j] * command[w, i, j], 0.0), max_h)
            old = (count[w] - delay[w]) % q
            for i in range(rows):
                for j in range(cols):
                    target[w, i, j] = history[old, w, i, j]
            count[w] += 1


@njit(cache=True, inline="always")
def lag_update(lo, hi, actual, target, lag, rate_step):
    """``Actuators.update`` for worlds lo .. hi - 1: one skin update of the lag, at most ``rate_step`` mm."""
    for w in range(lo, hi):
        k, limit = lag[w, 0, 0], rate_step[w, 0, 0]
        for i in range(actual.shape[1]):
            for j in range(actual.shape[2]):
                if limit > 0.0:
                    actual[w, i, j] += min(max(k * (target[w, i, j] - actual[w, i, j]), -limit), limit)
                else:
                    actual[w, i, j] += k * (target[w, i, j] - actual[w, i, j])


@njit(cache=True, inline="always")
def pad_worlds(lo, hi, actual, padded, width):
    """``surface.padded_heights`` of worlds lo .. hi - 1 (m) into the flat ``padded`` array, edges repeated."""
    rows, cols = actual.shape[1], actual.shape[2]
    for w in range(lo, hi):
        base = w * (rows + 2 * PAD) * width
        for i in range(rows + 2 * PAD):
            src, row = min(max(i - PAD, 0), rows - 1), base + i * width
            for j in range(cols):
                padded[row + PAD + j] = actual[w, src, j] * 1e-3
            for j in range(PAD):
                padded[row + j] = padded[row + PAD]
                padded[row + PAD + cols + j] = padded[row + PAD + cols - 1]


@njit(cache=True, inline="always")
def read_worlds(lo, hi, p, v, moving, static_p, n_dyn, pitch_m, positions, velocities, on):
    """Worlds lo .. hi - 1's balls in pixel and pixel/s (dynamic ones, then the static ones) and which are on."""
    for w in range(lo, hi):
        for j in range(n_dyn):
            m = w * n_dyn + j
            positions[w, j, 0], positions[w, j, 1] = p[0, m] / pitch_m, p[1, m] / pitch_m
            velocities[w, j, 0], velocities[w, j, 1] = v[0, m] / pitch_m, v[1, m] / pitch_m
            on[w, j] = moving[m]
        for k in range(static_p.shape[1]):
            positions[w, n_dyn + k, 0] = static_p[w, k, 0] / pitch_m
            positions[w, n_dyn + k, 1] = static_p[w, k, 1] / pitch_m
            velocities[w, n_dyn + k, 0] = velocities[w, n_dyn + k, 1] = 0.0
            on[w, n_dyn + k] = True


@njit(cache=True, inline="always")
def count_lost(lo, hi, positions, rows, cols, lost, newly_lost):
    """Balls whose centre is off [0, rows] x [0, cols] pixel: ``lost`` so far, ``newly_lost`` now."""
    for w in range(lo, hi):
        for i in range(lost.shape[1]):
            x, y = positions[w, i, 0], positions[w, i, 1]
            off = not (x >= 0 and x <= rows and y >= 0 and y <= cols)
            newly_lost[w, i] = off and not lost[w, i]
            lost[w, i] = lost[w, i] or off


@njit(cache=True, inline="always")
def step_block(lo, hi, actions, heights, n_clipped, max_h, actuators, balls, c, steps, t, task, core, obs, camera, cam):
    """One control period of worlds lo .. hi - 1 from their ``actions`` (``transition``'s tuples). Each helper
    runs the whole block and indexes the arrays itself (no per-world views): numba's reference counts on
    the arrays then come once per block, not per world."""
    gains, history, count, delay, lag, rate_step, actual, target, max_h = actuators
    p, v, moving, dt, damp, k_roll, inv_w, padded, offsets, static_p, state, n_dyn, pitch_m = balls
    n_updates, n_up = steps
    per_frame, n_sub, period_s, done_steps, frame_t = camera
    goal_dict, goals, speed, direction, obstacles = task
    positions, velocities, on, lost, newly, desired, reward, success, clearance, penalty, clear_px, coll = core
    vec, achieved, desired32, block, observe_heights, low, high, actual_out = obs
    validate(actions, heights, n_clipped, lo, hi, max_h)
    latch_target(lo, hi, heights, gains, history, count, delay, target, max_h)
    k = 0  # substeps of this period so far
    for _ in range(n_updates):
        lag_update(lo, hi, actual, target, lag, rate_step)
        pad_worlds(lo, hi, actual, padded, c.width)
        rolled = 0
        while rolled < n_up:  # up to the next camera frame (or the next skin update), as AnalyticBatch.advance
            n = n_up - rolled if per_frame == 0 else min(n_up - rolled, per_frame - k % per_frame)
            roll_worlds(p, v, moving, dt, damp, k_roll, inv_w, padded, offsets, static_p, state, lo, hi, n_dyn, n, c)
            rolled, k = rolled + n, k + n
            if per_frame > 0 and k % per_frame == 0:
                for w in range(lo, hi):
                    frame_t[w] = (done_steps[w] + k / n_sub) * period_s
                sample_block(lo, hi, frame_t, p, v, static_p, n_dyn, pitch_m, cam)
    actual_out[lo:hi] = actual[lo:hi]
    read_worlds(lo, hi, p, v, moving, static_p, n_dyn, pitch_m, positions, velocities, on)
    if per_frame > 0:  # the env sees the camera's delivered state (AnalyticBatch._read_state)
        cam_positions, cam_velocities = cam[10], cam[11]
        positions[lo:hi] = cam_positions[lo:hi]
        velocities[lo:hi] = cam_velocities[lo:hi]
    count_lost(lo, hi, positions, c.rows, c.cols, lost, newly)
    n = lost.shape[1]
    tk.desired_velocity(t, lo, hi, n, positions, speed, direction, desired)
    tk.observe(
        lo, hi, n, vec, positions, velocities, block, goals, desired, obstacles, actual, observe_heights, low, high
    )
    if goal_dict:
        for w in range(lo, hi):
            achieved[w, 0], achieved[w, 1] = vec[w, 0], vec[w, 1]
            desired32[w, 0], desired32[w, 1] = np.float32(goals[w, 0, 0]), np.float32(goals[w, 0, 1])
    tk.task_scores(
        t, lo, hi, n, goal_dict, positions, velocities, goals, speed, achieved, desired32, obstacles, desired, reward,
        success,
    )  # fmt: skip
    tk.penalties(t, lo, hi, n, newly, lost, positions, penalty, clear_px, coll, reward, clearance)


def _transition(actions, heights, n_clipped, max_h, actuators, balls, c, steps, t, task, core, obs, camera, cam):
    """One control period of every world; False (and nothing moved) where an action is not finite.

    ``actuators`` (gains, history, count, delay, lag, rate_step, actual, target, max_h), ``balls``
    (p, v, moving, dt, damp, k_roll, inv_w, padded, offsets, static_p, state, n_dyn, pitch_m), ``c``
    (``kernel_numba.Physics``), ``steps`` (skin updates, substeps per update), ``t`` (``TaskParams``),
    ``task`` (goal_dict, goals, speed, direction, obstacles), ``core`` (outputs and penalties), ``obs``
    (vector, achieved and desired goals, block kind, observe_heights, low, high, the actual heights' copy)
    ``camera`` (substeps per frame, 0 without camera sensing; substeps per period; the control period s;
    each world's steps so far; a scratch array of frame times) and ``cam`` (``camera_numba.sample_block``'s
    arrays) as tuples (flat: numba's parallel loop takes no tuple of arrays inside a tuple)."""
    if not all_finite(actions):  # on this thread: one parallel region per call
        return False
    b = actions.shape[0]
    for k in prange((b + BLOCK - 1) // BLOCK):
        step_block(
            k * BLOCK,
            min(b, (k + 1) * BLOCK),
            actions,
            heights,
            n_clipped,
            max_h,
            actuators,
            balls,
            c,
            steps,
            t,
            task,
            core,
            obs,
            camera,
            cam,
        )
    return True


transition = njit(cache=True, parallel=True)(_transition)
transition_serial = njit(cache=True)(
    serial_twin(_transition)
)  # the same steps on this thread (prange as range): small batches


class CompiledTransition:
    """``transition`` bound to ``batch`` (an ``AnalyticBatch``) for a core of ``task`` observed by ``spec``,
    with the core's ``off_surface_penalty`` and, where given, ``clearance_px`` / ``collision_penalty``."""

    def __init__(
        self,
        batch,
        task: Task,
        params: tk.TaskParams,
        spec: ObservationSpec,
        off_surface_penalty: float,
        clearance_px: float | None,
        collision_penalty: float,
    ):
        self.batch, self.task, self.params, self.spec = batch, task, params, spec
        self.penalties = (float(off_surface_penalty), -1.0 if clearance_px is None else float(clearance_px))
        self.collision_penalty = float(collision_penalty)
        low, high = spec.vector_space().low, spec.vector_space().high
        self._obs_consts = (tk.block_kind(spec), bool(spec.observe_heights), low, high)
        self._obstacles = np.ascontiguousarray(task.obstacles, dtype=float).reshape(-1, 2)
        self.has_desired = params.code in (tk.VELOCITY_FIELD, tk.LIMIT_CYCLE)  # the task has a field
        b = batch.num_worlds
        self._no_goals = np.zeros((b, task.n_agents, 2))  # zeros where the task has no such episode array
        self._no_speed, self._no_direction = np.zeros(b), np.zeros((b, 2))
        self._frame_t = np.zeros(b)
        if batch.camera is None:  # arrays of the camera's types (one compiled signature), never read
            self._no_camera = (
                np.zeros(1, np.uint64), np.zeros(1, np.int64), np.zeros(1, np.int64), np.zeros((1, 1, 1, 2)),
                np.zeros((1, 1, 1, 2)), np.zeros((1, 1)), np.zeros((1, 1, 1, 2)), np.zeros(1, np.int64),
                np.zeros((1, 1, 2)), np.zeros(1), np.zeros((1, 1, 2)), np.zeros((1, 1, 2)), np.zeros(1), 0.0, 0.0,
                False,
            )  # fmt: skip

    def _camera(self) -> tuple:
        """``transition``'s camera tuple: substeps per frame (0: no camera) and per period, the period, the steps so
        far, the frame times' scratch and ``BatchCamera``'s arrays."""
        batch, cam = self.batch, self.batch.camera
        if cam is None:
            return (0, 1, 1.0, batch.steps, self._frame_t), self._no_camera
        arrays = (
            cam._keys, cam._count, cam.delay, cam._qp, cam._qv, cam._qt, cam._diffs, cam._n_diffs, cam._last,
            cam._weights, cam.positions, cam.velocities, cam.timestamps, float(cam.rate),
            float(cam.config.noise_px), bool(cam.config.velocity_filter),
        )  # fmt: skip
        period = float(batch.config.control_period_s)
        return (batch._substeps_per_frame, batch.substeps, period, batch.steps, self._frame_t), arrays

    def __call__(self, actions: np.ndarray, episode: dict[str, np.ndarray], lost: np.ndarray) -> FusedStep | None:
        """One control period of every world from ``actions`` (B, rows, cols) float64, C-ordered;
        ``lost`` (B, n) updated in place. None (nothing moved) where an action is NaN or inf."""
        batch, spec = self.batch, self.spec
        b, n, nt = batch.num_worlds, self.task.n_agents, batch.n_balls
        act = batch.actuators
        heights = np.empty(act.command.shape)
        n_clipped = np.empty(b, np.int64)
        positions, velocities, on = np.empty((b, nt, 2)), np.empty((b, nt, 2)), np.empty((b, nt), np.bool_)
        newly, success = np.empty((b, n), np.bool_), np.empty((b, n), np.bool_)
        desired, reward, clearance = np.zeros((b, n, 2)), np.empty((b, n)), np.full((b, n), np.inf)
        vec = np.empty((b, spec.size), np.float32)
        achieved, desired32 = np.empty((b, 2), np.float32), np.empty((b, 2), np.float32)
        actual = np.empty(act.actual.shape)
        ok = (transition if b >= PARALLEL_MIN_WORLDS else transition_serial)(
            actions,
            heights,
            n_clipped,
            float(batch.config.max_height_mm),
            (act.gains, act._history, act._count, act.delay, act.lag, act.rate_step, act.actual, act._target,
             float(batch.config.max_height_mm)),
            (batch._p, batch._v, batch._moving, batch._dt, batch._damp, batch._k_roll, batch._inv_w, batch._padded,
             batch._offsets, batch._static_p, batch._ball_state, batch._nd, batch._pitch_m),
            batch._physics,
            (batch.config.skin_updates_per_step, batch._steps_per_update),
            self.params,
            (spec.goal_dict, episode.get("goals", self._no_goals), episode.get("speed", self._no_speed),
             episode.get("direction", self._no_direction), self._obstacles),
            (positions, velocities, on, lost, newly, desired, reward, success, clearance, *self.penalties,
             self.collision_penalty),
            (vec, achieved, desired32, *self._obs_consts, actual),
            *self._camera(),
        )  # fmt: skip
        if not ok:
            return None
        act.command = heights
        batch.finish_period(positions, velocities, on)
        obs: np.ndarray | dict[str, np.ndarray] = vec
        if spec.goal_dict:
            obs = {"observation": vec, "achieved_goal": achieved, "desired_goal": desired32}
        return FusedStep(heights, n_clipped, newly, obs, reward, success, desired, clearance, actual)
