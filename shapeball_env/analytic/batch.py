"""N shape displays with n balls each, stepped together as arrays: the batched analytic backend.

``AnalyticBatch(num_worlds, config, balls, sensing, analytic)``:
  reset(worlds (k,), positions_px (k, n, 2), seeds (k,)) flattens those worlds and places their
      balls at rest; each world's seed alone fixes its gains and sensor noise, so world i of a batch
      of N runs bit for bit as the same world in a batch of 1.
  step(heights_mm (N, rows, cols)) = command + advance: one control period of every world.
With ``config.randomization`` each world's seed also draws that world's physical parameters at its
reset (actuator lag, rate and delay, gain spread, dissipation, the square pads' edge, the camera's
latency; the ball's mass cancels out of rolling and of equal-mass contacts).
Per control period and world: the actuators (``models.actuators``, shared with ``SimDisplay``) follow the
command, the skin is
updated ``skin_updates_per_step`` times (``surface``), between updates the balls roll on it at
``analytic.physics_hz`` (``dynamics``), then the edges and ball-ball contacts act (``contacts``); the
camera (``camera``) samples at its own rate when sensing is on.
Units at the interface: pixel, pixel/s, mm, s (SI inside the physics).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .. import units
from ..batch_display import BatchDisplay, BatchState
from ..config import Randomization, SensingConfig, SimConfig, from_dict, require_sim_config
from ..display import BallSpec
from ..models.actuators import Actuators
from .camera import BatchCamera
from .config import AnalyticConfig
from .contacts import BallContacts, Edges, centre_above, rolling_restitution
from .dynamics import HOLLOW_FACTOR, MIN_CONTACT_DET, RollingBall
from .flight import AIRBORNE, HEIGHT, LIFT, STATE_ROWS
from .surface import SurfaceSampler, kernel_shape, padded_heights


class AnalyticBatch(BatchDisplay):
    config: SimConfig  # a simulator's config

    def __init__(
        self,
        num_worlds: int,
        config: SimConfig,
        balls: Sequence[BallSpec],
        sensing: SensingConfig | None = None,
        analytic: AnalyticConfig | dict | None = None,
    ):
        require_sim_config(config, "AnalyticBatch")
        if num_worlds < 1:
            raise ValueError(f"num_worlds must be >= 1, got {num_worlds}")
        if not balls:
            raise ValueError("a display needs at least one ball")
        self.num_worlds, self.config, self.balls = num_worlds, config, tuple(balls)
        self.sensing = sensing or SensingConfig()
        self.analytic = from_dict(AnalyticConfig, analytic)
        c, a = config, self.analytic
        self.substeps = a.substeps(c)
        self._steps_per_update = self.substeps // c.skin_updates_per_step
        self._dt_update = c.control_period_s / c.skin_updates_per_step
        self._pitch_m = units.mm_to_m(c.pitch_mm)
        self._dyn = np.array([i for i, b in enumerate(self.balls) if not b.static], dtype=np.intp)
        self._sta = np.array([i for i, b in enumerate(self.balls) if b.static], dtype=np.intp)
        n, nd, ns = len(self.balls), len(self._dyn), len(self._sta)
        self.n_balls, self._nd = n, nd

        self.ball = RollingBall(c, 1.0 / a.physics_hz, a.footprint_n, a.flight)
        self.sampler = SurfaceSampler(c.rows, c.cols, self._pitch_m, c.skin_interpolation, shape=kernel_shape(c))
        self.randomization = c.randomization
        self.actuators = Actuators(num_worlds, c)
        self.edges = Edges((c.rows * self._pitch_m, c.cols * self._pitch_m), self.ball.r, c.rim)
        self.contacts = BallContacts(
            nd, ns, self.ball.r, c.ball_restitution, a.ball_contact == "3d", c.ball_ball_friction
        )
        self._offsets = self.sampler.world_offsets(np.repeat(np.arange(num_worlds), nd))
        self._p = np.zeros((2, num_worlds * nd))  # dynamic balls (x, y; world-major), m
        self._v = np.zeros((2, num_worlds * nd))  # m/s
        self._moving = np.zeros(num_worlds * nd, dtype=bool)
        self._dt = np.zeros(num_worlds * nd)
        self._damp = np.ones(num_worlds * nd)
        self._k_roll = np.full(num_worlds * nd, self.ball.k_roll)
        self._inv_w = np.full(num_worlds * nd, 1.0 / c.skin_transition_px)  # 1 / square pads' edge (1/pixel)
        self._damp_world = np.full(num_worlds, self.ball.damp)
        self.sampler.transition_px = 1.0 / self._inv_w  # per point: the balls' worlds' edges
        self._w_skin = np.zeros(num_worlds * nd)  # skin vertical velocity under each ball (push option)
        # the contact's slope at the last substep and the flight (``flight``), NaN where not yet known
        self._ball_state = np.full((STATE_ROWS, num_worlds * nd), np.nan)
        self._ball_state[AIRBORNE] = 0.0
        self._static_p = np.zeros((num_worlds, ns, 2))
        # Skin heights (m, padded) now and at the previous update (for the skin push): flat views of two buffers.
        self._pad3, self._pad3_old = padded_heights(self.actuators.actual), padded_heights(self.actuators.actual)
        self._padded = self._pad3.ravel()
        self.steps = np.zeros(num_worlds, dtype=np.int64)
        self.backend = a.resolved_backend()
        self._roll = self._roll_numba if self.backend == "numba" else self._roll_numpy
        if nd == 0:  # only static balls: nothing rolls
            self._roll = lambda n_sub: None
        if self.backend == "numba":
            from . import kernel_numba

            parallel = num_worlds >= kernel_numba.PARALLEL_MIN_WORLDS
            self._kernel = kernel_numba.roll if parallel else kernel_numba.roll_serial
            self._physics = kernel_numba.Physics(
                self.ball.r,
                self.ball.g,
                self.sampler._inv_pitch,
                self.sampler._width,
                c.rows,
                c.cols,
                kernel_numba.MODES[c.skin_interpolation],
                c.rim,
                c.rows * self._pitch_m,
                c.cols * self._pitch_m,
                HOLLOW_FACTOR,
                MIN_CONTACT_DET,
                a.footprint_n,
                kernel_shape(c),
                rolling_restitution(c.ball_restitution),
                a.ball_contact == "3d",
                *self.ball.law,
                ball_friction=self.contacts.mu,
                ball_restitution=c.ball_restitution,
                flight=a.flight,
            )
        self.camera = None
        if self.sensing.enabled or "latency_s" in self.randomization.as_dict():
            self._substeps_per_frame = a.substeps_per_frame(self.sensing)
            self.camera = BatchCamera(
                num_worlds, n, self.sensing, c.randomization.upper("latency_s", self.sensing.latency_s)
            )
        self._state: BatchState | None = None

    # -- batched API ---------------------------------------------------------------------------
    def reset(self, worlds, positions_px: np.ndarray, seeds=None) -> BatchState:
        """Reset ``worlds`` (k,) to rest at ``positions_px`` (k, n, 2) on a flat skin; ``seeds`` (k,) or None."""
        worlds = np.atleast_1d(np.asarray(worlds, dtype=np.intp))
        positions_px = np.asarray(positions_px, dtype=float).reshape(len(worlds), -1, 2)
        if positions_px.shape[1] != self.n_balls:
            raise ValueError(
                f"positions_px must have shape ({len(worlds)}, {self.n_balls}, 2), got {positions_px.shape}"
            )
        if np.any((worlds < 0) | (worlds >= self.num_worlds)) or len(np.unique(worlds)) != len(worlds):
            raise ValueError(f"worlds must be distinct indices in [0, {self.num_worlds}), got {worlds.tolist()}")
        seeds = [None] * len(worlds) if seeds is None else list(np.atleast_1d(seeds))
        if len(seeds) != len(worlds):
            raise ValueError("need one seed per world")
        rngs = None  # each world's generator, built only where it draws (gains, camera)
        if self.camera is not None or self.randomization or self.config.gain_spread:
            rngs = [np.random.default_rng(None if s is None else int(s)) for s in seeds]
        spreads = None
        if self.randomization:
            spreads = [self._randomize(w, s) for w, s in zip(worlds, seeds)]
        self.actuators.reset(worlds, rngs, spreads)
        p3, v3 = self._balls3(self._p), self._balls3(self._v)
        p3[worlds] = units.px_to_m(positions_px[:, self._dyn], self.config.pitch_mm)
        v3[worlds] = 0.0
        self._static_p[worlds] = units.px_to_m(positions_px[:, self._sta], self.config.pitch_mm)
        balls = (worlds[:, None] * self._nd + np.arange(self._nd)[None, :]).ravel()
        self._moving[balls] = True
        self._dt[balls] = self.ball.dt
        self._damp[balls] = np.repeat(self._damp_world[worlds], self._nd)
        self._w_skin[balls] = 0.0
        self._ball_state[:, balls] = np.nan
        self._ball_state[AIRBORNE, balls] = 0.0
        self.steps[worlds] = 0
        self._pad3[worlds] = self._pad3_old[worlds] = padded_heights(self.actuators.actual[worlds])
        if self.camera is not None and rngs is not None:
            keys = np.array([rng.integers(2**63) for rng in rngs], dtype=np.uint64)
            pos, vel = self.true_state()
            self.camera.reset(worlds, keys, np.zeros(len(worlds)), pos, vel)
        self._state = self._read_state()
        return self._state

    def command(self, heights_mm: np.ndarray) -> None:
        """Set the (N, rows, cols) command in mm (validated and clipped by the caller)."""
        self.actuators.command[:] = heights_mm

    def step(self, heights_mm: np.ndarray) -> BatchState:
        self.command(heights_mm)
        return self.advance()

    def advance(self) -> BatchState:
        """One control period of every world."""
        act, c = self.actuators, self.config
        act.begin_period()
        n_up, k = self._steps_per_update, 0
        for _ in range(c.skin_updates_per_step):
            act.update()
            self._pad3, self._pad3_old = self._pad3_old, self._pad3
            padded_heights(act.actual, out=self._pad3)
            self._padded = self._pad3.ravel()
            if self.analytic.skin_velocity_push:
                self._w_skin = self.ball.skin_push(
                    self._p,
                    self._v,
                    self.sampler,
                    self._pad3_old.ravel(),
                    self._padded,
                    self._offsets,
                    self._dt_update,
                    self._w_skin,
                    self._moving,
                )
            done = 0
            while done < n_up:  # roll up to the next camera frame (or the next skin update)
                n = (
                    n_up - done
                    if self.camera is None
                    else min(n_up - done, self._substeps_per_frame - k % self._substeps_per_frame)
                )
                self._roll(n)
                done, k = done + n, k + n
                if self.camera is not None and k % self._substeps_per_frame == 0:
                    t = (self.steps + k / self.substeps) * c.control_period_s
                    self.camera.sample(t, *self.true_state())
        self.steps += 1
        self._state = self._read_state()
        return self._state

    def state(self) -> BatchState:
        assert self._state is not None, "reset before reading the state"
        return self._state

    def heights_mm(self) -> np.ndarray:
        """Actual (N, rows, cols) actuator heights in mm (a copy)."""
        return self.actuators.actual.copy()

    def extra_info(self) -> dict[str, np.ndarray]:
        """With camera-like sensing on, the true ball state beside the sensed one (as SimDisplay)."""
        if self.camera is None:
            return {}
        pos, vel = self.true_state()
        return {"true_ball_positions": pos, "true_ball_velocities": vel}

    def close(self) -> None:
        """Flatten the command (the worlds hold no outside resources)."""
        self.actuators.command[:] = 0.0

    @property
    def time_s(self) -> np.ndarray:
        return self.steps * self.config.control_period_s

    def true_state(self) -> tuple[np.ndarray, np.ndarray]:
        """True positions (N, n, 2) pixel and velocities (N, n, 2) pixel/s of every ball."""
        pitch = self.config.pitch_mm
        pos = np.empty((self.num_worlds, self.n_balls, 2))
        vel = np.zeros((self.num_worlds, self.n_balls, 2))
        pos[:, self._dyn] = units.m_to_px(self._balls3(self._p), pitch)
        vel[:, self._dyn] = units.m_to_px(self._balls3(self._v), pitch)
        pos[:, self._sta] = units.m_to_px(self._static_p, pitch)
        return pos, vel

    def on_surface(self) -> np.ndarray:
        """(N, n) bool: dynamic balls still on the surface (static ones always)."""
        on = np.ones((self.num_worlds, self.n_balls), dtype=bool)
        on[:, self._dyn] = self._moving.reshape(-1, self._nd)
        return on

    def set_velocities_px_s(self, worlds, velocities_px_s: np.ndarray) -> None:
        """Set the dynamic balls' velocities of ``worlds`` (k,) to ``velocities_px_s`` (k, n, 2) pixel/s."""
        worlds = np.atleast_1d(np.asarray(worlds, dtype=np.intp))
        v = np.asarray(velocities_px_s, dtype=float).reshape(len(worlds), self.n_balls, 2)
        self._balls3(self._v)[worlds] = units.px_to_m(v[:, self._dyn], self.config.pitch_mm)

    def set_actual_heights_mm(self, worlds, heights_mm: np.ndarray) -> None:
        """Move the actuators of ``worlds`` to ``heights_mm`` at once (no lag), command included."""
        h = np.clip(heights_mm, 0.0, self.config.max_height_mm)
        self.actuators.hold(worlds, h)
        self._pad3[worlds] = padded_heights(self.actuators.actual[worlds])

    def set_ball_velocities(self, worlds, velocities_px: np.ndarray) -> None:
        """Give the dynamic balls of ``worlds`` the velocities (k, n_dynamic, 2) pixel/s (e.g. a recorded state)."""
        v3 = self._balls3(self._v)
        v3[np.asarray(worlds)] = units.px_to_m(np.asarray(velocities_px, float), self.config.pitch_mm)

    def ball_heights_mm(self) -> np.ndarray:
        """(N, n_dynamic) height of each dynamic ball's centre above the flat skin, mm:
        h + r (sqrt(1 + |grad h|^2) - 1), to first order in r; in the air, its own (``flight``)."""
        h, hx, hy = self.sampler.evaluate(self._padded, self._offsets, self._p)[:3]
        z = h + self.ball.r * (np.sqrt(1.0 + hx * hx + hy * hy) - 1.0)
        up = self._ball_state[AIRBORNE] > 0.0
        z = np.where(up, self._ball_state[HEIGHT] - self.ball.r, z)
        return units.m_to_mm(z).reshape(-1, self._nd)

    def speed_along_surface(self) -> np.ndarray:
        """(N, n_dynamic) |velocity| of each dynamic ball's centre in 3-D, m/s (for energy checks)."""
        _, hx, hy, hxx, hxy, hyy = self.sampler.evaluate(self._padded, self._offsets, self._p)
        gx, gy = self.ball.offset_surface(hx, hy, hxx, hxy, hyy)[:2]
        vz = np.where(self._ball_state[AIRBORNE] > 0.0, self._ball_state[LIFT], gx * self._v[0] + gy * self._v[1])
        return np.sqrt((self._v * self._v).sum(axis=0) + vz * vz).reshape(-1, self._nd)

    def compiled_transition(
        self, task, spec, off_surface_penalty: float, clearance_px: float | None, collision_penalty: float
    ):
        """The env's whole step compiled (``fused.CompiledTransition``) for a core of ``task`` observed
        by ``spec``, or None where it does not apply (numpy backend, ``fused=False``, the skin push, the
        actuators' second order or dead band, no dynamic ball or a static one before a dynamic one, a task
        ``task_kernels`` does not cover): the core then keeps its numpy path."""
        staged = self.analytic.skin_velocity_push or not self._nd or not np.array_equal(self._dyn, np.arange(self._nd))
        staged = staged or not self.actuators.first_order
        if self.backend != "numba" or not self.analytic.fused or staged:
            return None
        from . import fused, task_kernels

        params = task_kernels.task_params(task)
        if params is None:
            return None
        return fused.CompiledTransition(self, task, params, spec, off_surface_penalty, clearance_px, collision_penalty)

    def finish_period(self, positions: np.ndarray, velocities: np.ndarray, on: np.ndarray) -> None:
        """After a compiled period: count it and take the balls' state (pixel, pixel/s, as the env sees it:
        the camera's delivered samples where it senses; on the surface)."""
        self.steps += 1
        visible = np.ones((self.num_worlds, self.n_balls), dtype=bool)
        t = self.time_s if self.camera is None else self.camera.timestamps.copy()
        self._state = BatchState(positions, velocities, t, visible, on)

    # -- internals -----------------------------------------------------------------------------
    def _randomize(self, w: int, seed) -> float:
        """Draw world w's physics from its seed (``Randomization.sample``); returns its gain spread."""
        c, sens = Randomization.apply(self.config, self.sensing, self.randomization.sample(seed))
        self.actuators.set_world(w, c)
        balls = slice(w * self._nd, (w + 1) * self._nd)
        self._damp_world[w], self._k_roll[balls] = self.ball.losses(c)
        self._inv_w[balls] = 1.0 / c.skin_transition_px
        self.sampler.transition_px = 1.0 / self._inv_w
        if self.camera is not None:
            self.camera.set_latency(w, sens.latency_s)
        return c.gain_spread

    def _roll_numpy(self, n_sub: int) -> None:
        """``n_sub`` substeps of every world on the current skin: rolling, edges, contacts."""
        p, v = self._p, self._v
        for _ in range(n_sub):
            self.ball.substep(
                p, v, self.sampler, self._padded, self._offsets, self._dt, self._damp, self._k_roll, self._ball_state
            )
            left = self.edges.apply(p, v, self._moving)
            if left is not None:
                self._moving[left] = False
                self._dt[left] = 0.0
                self._damp[left] = 1.0
            if self.contacts.any:
                self.contacts.apply(
                    self._balls3(p), self._balls3(v), self._moving.reshape(-1, self._nd), self._static_p, self._centres
                )

    def _centres(self, balls: np.ndarray, xy_m: np.ndarray):
        """(Z m, dZ/dx, dZ/dy) of the dynamic balls ``balls`` (k,) at xy_m (k, 2) (``contacts.centre_above``)."""
        tp = self.sampler.transition_px
        tp = tp[balls] if np.ndim(tp) else tp
        h, hx, hy, hxx, hxy, hyy = self.sampler.evaluate(self._padded, self._offsets[balls], xy_m.T, transition_px=tp)
        return centre_above(h, hx, hy, hxx, hxy, hyy, self.ball.r)

    def _roll_numba(self, n_sub: int) -> None:
        self._kernel(
            self._p,
            self._v,
            self._moving,
            self._dt,
            self._damp,
            self._k_roll,
            self._inv_w,
            self._padded,
            self._offsets,
            self._static_p,
            self._ball_state,
            self._nd,
            n_sub,
            self._physics,
        )

    def _balls3(self, a: np.ndarray) -> np.ndarray:
        """(N, n_dynamic, 2) view of a (2, M) ball array."""
        return a.reshape(2, self.num_worlds, self._nd).transpose(1, 2, 0)

    def _read_state(self) -> BatchState:
        if self.camera is None:
            pos, vel = self.true_state()
            t = self.time_s
        else:
            pos, vel, t = self.camera.positions.copy(), self.camera.velocities.copy(), self.camera.timestamps.copy()
        return BatchState(pos, vel, t, np.ones((self.num_worlds, self.n_balls), dtype=bool), self.on_surface())
