"""The APF for B worlds x n balls in one call, reading observations only through ``ObservationSpec``.

PPF layer, ``BatchedAPF``: ``APFController.surface`` batched over worlds. Per ball (pixel, pixel/s,
mm): Eq. (6) x_req = x_des - x_ball; Eq. (7) h_req = k_h |x_req|^2 capped at h_req_max_mm; Eq. (10)
h_rep = 1.5 h_req; Eq. (11) x_rep = x_ball - offset x_req / |x_req| + alpha x_ball_dot; Eq. (9) the
Gaussian h_rep exp(-|x - x_rep|^2 / (2 sigma^2)) at the actuator centres; Eq. (23) the world's surface
is the maximum over its balls, clipped to max_height_mm. A ball off the surface or with nothing to
correct (h_req = 0) contributes nothing. Same operations in the same order as
``APFController.surface``, so each world equals it to rounding.

KPF layer, ``kpf_desired``: each ball attracted to its goal (Eq. 19), driven by the task's field in
the observation (Eq. 18 or 29), or attracted to the centroid of itself and the other balls on the
surface (formation, Eqs. 24-25); plus repulsion from the other balls on the surface and the
obstacles (Eqs. 20-21).

``BatchedAPFPolicy`` (one ball: ``ShapeBallEnv``, ``ShapeBallGoalEnv``, ``ShapeBallVectorEnv``) and
``BatchedCentralAPFPolicy`` (every ball from the global vector: ``MultiBallEnv``,
``MultiBallVectorEnv``) give heights in mm: ``APFController.surface`` for one observation, one
``BatchedAPF`` call for a batch. ``policy.APFPolicy`` and ``multi_policy.CentralAPFPolicy`` add SB3's
action space to them, ``multi_policy.APFAgents`` reads PettingZoo agent vectors.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from shapeball_env.display import on_surface
from shapeball_env.envs.batch_core import core_of
from shapeball_env.observation import ObservationParts, ObservationSpec

from . import kpf, ppf
from .controller import APFController, Geometry
from .params import PRESETS, TABLE_I, TABLE_II, APFParams

KPF_MODES = ("goal", "field", "formation")


class Repulsors(NamedTuple):
    """Every ball's APF bump (``BatchedAPF.repulsors``): centres (B, n, 2) pixel, peaks (B, n) mm,
    ``active`` (B, n) where the ball is on the surface and its bump is on."""

    centres: np.ndarray
    peaks_mm: np.ndarray
    active: np.ndarray


def is_formation(env) -> bool:
    """Whether a shapeball env's task asks the APF for a formation (``Task.formation``: its
    observation carries no goal or field)."""
    return bool(core_of(env).task.formation)


def is_batch(spec: ObservationSpec, observation) -> bool:
    """Whether ``observation`` is a batch (leading B) rather than one observation."""
    return np.ndim(observation["observation"] if spec.goal_dict else observation) == 2


def kpf_mode(spec: ObservationSpec, formation: bool) -> str:
    """The ``kpf_desired`` mode of a multi-ball env's observations: "formation", else what the
    task block carries ("goal" for goals, "field" for desired velocities)."""
    if formation:
        return "formation"
    if spec.task_block is None:
        raise ValueError("this task gives the APF neither a goal, a field nor a formation")
    return {"goals": "goal", "desired": "field"}[spec.task_block]


def resolve_params(params: APFParams | str | None, formation: bool) -> APFParams:
    """A preset name or APFParams; None: Table II for formation, Table I otherwise."""
    if params is None:
        return TABLE_II if formation else TABLE_I
    return PRESETS[params] if isinstance(params, str) else params


class BatchedAPF:
    """Surfaces (B, rows, cols) mm from positions, velocities, desired velocities (B, n, 2)."""

    def __init__(self, geometry: Geometry | None = None, params: APFParams = TABLE_I):
        geometry = geometry or Geometry()
        self.geometry, self.params = geometry, params
        self.controller = c = APFController(geometry, params)  # the constants, computed once in one place
        self._k_h, self._k_g = c._k_h, c._k_g
        self._ex, self._mx, self._ey, self._my = c._ex, c._mx, c._ey, c._my
        self._offset, self._reach = c._offset, c._reach

    def repulsors(self, positions: np.ndarray, velocities: np.ndarray, desired: np.ndarray) -> Repulsors:
        """Each ball's bump, Eqs. (6), (7), (10), (11): centre (B, n, 2) pixel and peak (B, n) mm from
        positions, velocities, desired velocities (B, n, 2); ``active`` where the ball is on the surface
        with something to correct (elsewhere the peak is 0 and the centre a neutral 0)."""
        g, p = self.geometry, self.params
        pos, vel, des = (
            np.asarray(a, dtype=float).reshape(len(positions), -1, 2) for a in (positions, velocities, desired)
        )
        with np.errstate(over="ignore", invalid="ignore"):  # a sum is finite unless an entry is not (or it overflows)
            suspect = not np.isfinite(pos.sum() + vel.sum() + des.sum())
        if suspect:
            finite = np.isfinite(pos).all(-1) & np.isfinite(vel).all(-1) & np.isfinite(des).all(-1)
            if not finite.all():
                bad = np.argwhere(~finite)[:5].tolist()
                raise ValueError(
                    f"APF got non-finite input (positions, velocities, desired velocities) at (world, ball) {bad}"
                )
        x, y = pos[..., 0], pos[..., 1]
        on = (x >= 0.0) & (x <= g.rows) & (y >= 0.0) & (y <= g.cols)
        rx, ry = des[..., 0] - vel[..., 0], des[..., 1] - vel[..., 1]  # Eq. (6)
        speed = np.hypot(rx, ry)
        h_req = np.minimum(self._k_h * speed * speed, p.h_req_max_mm)  # Eq. (7), capped
        active = on & (h_req > 0.0)
        h_rep = p.h_rep_ratio * h_req  # Eq. (10)
        if self._offset is not None:
            offset = self._offset
        else:
            offset = ppf.repulsor_offset_px(np.where(active, h_req, p.literal_reference_mm / np.e), p)
        back = offset / np.where(active, speed, 1.0)  # Eq. (11)
        xr, yr = x - back * rx + p.alpha * vel[..., 0], y - back * ry + p.alpha * vel[..., 1]
        # inactive balls: a neutral centre (their peak is 0); active ones clamped as in APFController
        xr = np.where(active, np.clip(xr, -self._reach, g.rows + self._reach), 0.0)
        yr = np.where(active, np.clip(yr, -self._reach, g.cols + self._reach), 0.0)
        return Repulsors(np.stack([xr, yr], axis=-1), np.where(active, h_rep, 0.0), active)

    def bumps(self, centres: np.ndarray, peaks_mm: np.ndarray) -> np.ndarray:
        """Eq. (9) at the actuator centres: (B, n, rows, cols) mm of bumps centred at ``centres``
        (B, n, 2) pixel with peaks ``peaks_mm`` (B, n) (variance sigma2 of the params)."""
        xr, yr = centres[..., 0], centres[..., 1]
        scale = peaks_mm * np.exp(self._k_g * (xr * xr + yr * yr))
        gx = scale[..., None] * self._ex * np.exp(self._mx * xr[..., None])  # (B, n, rows)
        gy = self._ey * np.exp(self._my * yr[..., None])  # (B, n, cols)
        return np.einsum("bni,bnj->bnij", gx, gy)  # the outer products (exact; numpy's broadcast is slower)

    def compose(self, bumps: np.ndarray) -> np.ndarray:
        """Eq. (23): the surface (B, rows, cols) mm is the maximum of the balls' bumps (B, n, rows,
        cols), clipped to max_height_mm."""
        out = bumps[:, 0] if bumps.shape[1] == 1 else bumps.max(axis=1)
        return np.minimum(out, self.geometry.max_height_mm, out=out)

    def surface(self, positions: np.ndarray, velocities: np.ndarray, desired: np.ndarray) -> np.ndarray:
        r = self.repulsors(positions, velocities, desired)
        return self.compose(self.bumps(r.centres, r.peaks_mm))

    def heights(self, positions: np.ndarray, velocities: np.ndarray, desired: np.ndarray, batch: bool) -> np.ndarray:
        """(B, rows, cols) mm in one ``surface`` call for a batch; for one world (B = 1, ``batch``
        False) ``APFController.surface``'s (rows, cols)."""
        if batch:
            return self.surface(positions, velocities, desired)
        return self.controller.surface(positions[0], velocities[0], desired[0])


def _repulsion(d: np.ndarray, weight: np.ndarray | None, p: APFParams) -> np.ndarray:
    """Eqs. (20)-(21): sum over m of d R / sigma_v^2, R = r_v exp(-|d|^2 / (2 sigma_v^2)), for the
    differences d = x_ball - x_other (B, n, m, 2) pixel, each pair weighted by ``weight`` (B, n, m) or 1."""
    r = p.r_v * np.exp(-(d * d).sum(-1) / (2.0 * p.sigma_v2))
    if weight is not None:
        r = r * weight
    return (r[..., None] * d).sum(axis=2) / p.sigma_v2


def kpf_desired(
    params: APFParams,
    mode: str,
    positions: np.ndarray,
    block: np.ndarray | None = None,
    others: np.ndarray | None = None,
    weight: np.ndarray | None = None,
    obstacles: np.ndarray | None = None,
) -> np.ndarray:
    """Desired velocities (B, n, 2) pixel/s of the balls at ``positions`` (B, n, 2) pixel.

    ``mode`` "goal": Eq. (19) -2 a_v (x - x_goal), ``block`` the goals (B, n, 2) pixel; "field":
    ``block``, the task's desired velocities (B, n, 2) pixel/s (Eq. 18 or 29); "formation": Eqs.
    (24)-(25) -2 c_v (x - x_c), x_c the mean of the ball and its ``others`` of weight 1. Plus Eqs.
    (20)-(21): repulsion from ``others`` (B, n, m, 2) pixel (or broadcastable), pair weights
    ``weight`` (B, n, m) (1 repels and counts in the centroid, 0 not), and from ``obstacles`` (B, k, 2)."""
    p, pos = params, np.asarray(positions, float)
    if mode == "formation":
        w = np.asarray(weight, float)
        centre = (pos + (w[..., None] * others).sum(axis=2)) / (1.0 + w.sum(axis=2))[..., None]  # Eq. (24)
        desired = -2.0 * p.c_v * (pos - centre)  # Eq. (25)
    elif mode == "goal":
        desired = kpf.attractor(pos, block, p.a_v)  # Eq. (19)
    elif mode == "field":
        desired = np.asarray(block, float)
    else:
        raise ValueError(f"mode must be one of {KPF_MODES}, got {mode!r}")
    if others is not None and others.shape[-2]:
        desired = desired + _repulsion(pos[:, :, None, :] - others, weight, p)
    if obstacles is not None and obstacles.shape[1]:
        desired = desired + _repulsion(pos[:, :, None, :] - obstacles[:, None], None, p)
    return desired


class SpecAPF:
    """What the observation-reading APFs share: the spec, the display geometry, the params, both PPF paths."""

    def __init__(self, spec: ObservationSpec, geometry: Geometry, params: APFParams):
        g = geometry
        if (spec.rows, spec.cols, spec.max_height_mm) != (g.rows, g.cols, g.max_height_mm):
            raise ValueError(
                f"the observation spec ({spec.rows} x {spec.cols}, {spec.max_height_mm} mm) and the geometry "
                f"({g.rows} x {g.cols}, {g.max_height_mm} mm) describe different displays"
            )
        self.spec, self.geometry, self.params = spec, geometry, params
        self.apf = BatchedAPF(geometry, params)  # batches; one observation: its APFController
        self.controller = self.apf.controller

    def _on_surface(self, pos: np.ndarray) -> np.ndarray:
        return on_surface(pos, self.geometry.rows, self.geometry.cols)

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        """Heights in mm (float32; (B, rows, cols) for a batch) and ``state`` unchanged (SB3's interface)."""
        return self.surface(observation).astype(np.float32), state


class BatchedAPFPolicy(SpecAPF):
    """The APF on one ball's observations (``spec.n_balls`` = 1), heights in mm.

    Goal tasks: attractor to the goal (Eq. 19) plus repulsion from the observed obstacles (Eqs.
    20-21); field tasks: the observed desired velocity; ``field`` (a ``kpf.Field``) overrides either
    (keeping a goal task's obstacle repulsion)."""

    def __init__(
        self,
        spec: ObservationSpec,
        geometry: Geometry,
        params: APFParams | str = TABLE_I,
        field: kpf.Field | None = None,
    ):
        super().__init__(spec, geometry, resolve_params(params, False))
        if spec.n_balls != 1:
            raise ValueError(f"the single-ball APF drives one ball, not {spec.n_balls}: use CentralAPFPolicy")
        self.goal_task = spec.goal_dict or spec.task_block == "goals"
        if field is None and not self.goal_task and spec.task_block != "desired":
            raise ValueError("a field task's observation must carry the desired velocity, or pass field=")
        self.field = field

    @classmethod
    def from_vector_env(cls, env, params: APFParams | str = TABLE_I) -> BatchedAPFPolicy:
        """Build for a shapeball env (a vector env's worlds, or a single env), Table I by default."""
        return cls(ObservationSpec.of(env), Geometry.of(core_of(env).cfg), params)

    def desired(self, parts: ObservationParts) -> np.ndarray:
        """(B, 1, 2) desired velocities (pixel/s) of the KPF layer."""
        pos = parts.positions
        if self.field is not None:
            mode, block = "field", np.asarray(self.field(pos.reshape(-1, 2)), float).reshape(pos.shape)
        elif self.goal_task:
            mode, block = "goal", parts.goals
        else:
            mode, block = "field", parts.desired
        obstacles = parts.obstacles if self.goal_task else None
        return kpf_desired(self.params, mode, pos, block, obstacles=obstacles)

    def surface(self, observation, velocities: np.ndarray | None = None) -> np.ndarray:
        """Heights in mm: (rows, cols) for one observation, (B, rows, cols) for a batch (one
        ``BatchedAPF`` call); ``velocities`` (B, 1, 2) pixel/s replace the observed ones."""
        parts = self.spec.split(observation)
        vel = parts.velocities if velocities is None else velocities
        return self.apf.heights(parts.positions, vel, self.desired(parts), is_batch(self.spec, observation))


class BatchedCentralAPFPolicy(SpecAPF):
    """Every ball from the global vector of a multi-ball env, heights in mm; ``formation``: the
    formation task's KPF (Eqs. 24-25) rather than the goals or the field in the observation.
    Params: Table II for formation, Table I otherwise, unless given."""

    def __init__(
        self, spec: ObservationSpec, geometry: Geometry, params: APFParams | str | None = None, formation: bool = False
    ):
        super().__init__(spec, geometry, resolve_params(params, formation))
        if spec.goal_dict:
            raise ValueError("a goal Dict observation is a single-ball env's, not a multi-ball env's: use APFPolicy")
        self.formation, self.mode = formation, kpf_mode(spec, formation)

    @classmethod
    def from_vector_env(cls, env, params: APFParams | str | None = None):
        """Build for a multi-ball shapeball env (a vector env's worlds, or ``MultiBallEnv``)."""
        return cls(ObservationSpec.of(env), Geometry.of(core_of(env).cfg), params, is_formation(env))

    def desired(self, parts: ObservationParts) -> np.ndarray:
        """(B, n, 2) desired velocities (pixel/s) of the KPF layer; balls off the surface neither
        repel nor count in the centroid."""
        pos, n = parts.positions, self.spec.n_balls
        weight = ~np.eye(n, dtype=bool)[None] & self._on_surface(pos)[:, None, :]  # (B, n, n): j acts on i
        block = parts.goals if self.mode == "goal" else parts.desired
        return kpf_desired(self.params, self.mode, pos, block, pos[:, None], weight, parts.obstacles)

    def surface(self, observation) -> np.ndarray:
        """Heights in mm, Eqs. (6)-(11), (9), (23): (rows, cols) for one global observation,
        (B, rows, cols) for a batch (one ``BatchedAPF`` call)."""
        parts, batch = self.spec.split(observation), is_batch(self.spec, observation)
        return self.apf.heights(parts.positions, parts.velocities, self.desired(parts), batch)
