"""PyBullet backend of the Display interface: actuators, a heightfield skin, balls, dissipation.

The only module of the package that calls pybullet. SI units appear only here (converted through
``shapeball_env.units``); the interface speaks pixels, pixel/s, mm and seconds.

Settings: maximal-coordinate bodies, split impulse,
contactBreakingThreshold 2 mm (process-global in PyBullet: set again whenever another display in
this process changed it), physics at 26*k Hz, the skin's heightfield created once with data spanning
its whole range and replaced in place.

A moving skin needs two things PyBullet does not do by itself when a heightfield is replaced:

- **Stale contacts are dropped.** Bullet keeps a ball's persistent contact points, computed on the
  *old* heightfield, while their separation stays under contactBreakingThreshold; when the skin drops
  away the solver keeps supporting the ball at that stale point and it pivots instead of rolling (a
  1 degree slope lowered 0.25 mm per step accelerated the ball 3x (3/5) g sin(theta)). After every
  replacement the skin's collision filter is set again (to the same group and mask), which makes
  PyBullet free every manifold of the skin's broadphase proxy: ball-skin contacts are recomputed on
  the new surface in the next substep; ball-ball manifolds are untouched.
- **Balls ride a rising skin.** A skin raised by dh under a resting ball would otherwise leave it
  dh deep inside the new surface; the split-impulse push-out then runs through contacts on the
  neighbouring triangles' edges, whose normals tilt by up to ~6 degrees and brake the ball (0.66x on a
  raised slope). Instead each dynamic ball in contact is moved up with the skin before the next
  substep: by the skin's rise at its contact points, less any gap it had there (velocity unchanged,
  so the skin's vertical motion gives the ball no velocity, like the split impulse). A skin that drops
  needs nothing: the ball falls onto it under gravity.

The ball's losses (``Dissipation``): with ``model="applied"`` (default) the display applies the formula
of ``models.rolling_losses`` after every substep, as the analytic backend does: damping on the velocity
and spin, and rolling resistance on the velocity along the skin and the spin about the skin's tangent,
both scaled by the same factor (a ball rolling without slip keeps rolling), with N / M the normal force
per mass PyBullet's solver applied at the ball's skin contacts in that substep. PyBullet's own rolling
friction and damping are off (0). With ``model="pybullet"`` they carry the losses instead (the v0 env
ids): Bullet's rolling-friction constraint and its damping, which grow with the step.

Copies (``copy.deepcopy``) and pickles (any process) step exactly like the original: the display keeps
what it was given since its last reset (the positions, the seed, each period's command, any set
heights) and a copy builds a new physics world from the config and runs that episode again. Restoring
a saved PyBullet state instead (``saveBullet``/``restoreState``) is not exact: Bullet's solver carries
history the saved state lacks (a restored copy of a 3-ball episode parted from the original by 1e-4
pixel/s within 6 control periods). A copy takes about as long as the episode so far took to run.
Repeated commands are kept once with their count; past ``MAX_LOGGED_COMMANDS`` different ones since
the last reset (a display left running for hours, as the device emulator's may be) the log is
dropped, and a copy is refused until the next reset.
"""

from __future__ import annotations

import math
import weakref
from collections.abc import Sequence
from typing import cast

import numpy as np
import pybullet as p

from .. import units
from ..config import Randomization, SensingConfig, SimConfig, require_sim_config
from ..display import BallSpec, BallState, Display
from ..models import rolling_losses
from ..models.actuators import Actuators
from ..models.skin import Skin
from ..sensing import CameraSensor, sensing_metadata

MAX_LOGGED_COMMANDS = 20_000  # about 16 MB of (10 x 10) commands: a copy replays at most this many
_cbt_in_force: list[float | None] = [None]  # PyBullet's process-global contactBreakingThreshold
# The skin's collision filter: Bullet's static group, colliding with everything but static bodies (PyBullet's
# default for a mass-0 body). Set again after each heightfield replacement to drop the skin's stale contacts.
_SKIN_GROUP, _SKIN_MASK = 2, -1 ^ 2


def _disconnect(cid: int) -> None:
    if p.isConnected(physicsClientId=cid):
        p.disconnect(physicsClientId=cid)


class SimDisplay(Display):
    """A simulated soft shape display. Each instance owns its own PyBullet physics client."""

    config: SimConfig  # a simulator's config: the physics rate, skin resolution, actuator model, dissipation

    def __init__(self, config: SimConfig, balls: Sequence[BallSpec], sensing: SensingConfig | None = None):
        require_sim_config(config, "SimDisplay")
        if not balls:
            raise ValueError("a display needs at least one ball")
        self.config = config
        self.balls = tuple(balls)
        self.sensing = sensing or SensingConfig()
        self._episode = config  # this episode's physics (config, or its randomised copy)
        self.skin = self._make_skin(config)
        if self.sensing.enabled or "latency_s" in config.randomization.as_dict():
            ratio = config.physics_hz / self.sensing.camera_hz
            if not math.isclose(ratio, round(ratio), abs_tol=1e-6):
                raise ValueError(
                    f"sensing.camera_hz ({self.sensing.camera_hz}) must divide physics_hz ({config.physics_hz})"
                )
            self._substeps_per_frame = int(round(ratio))
        self._camera = CameraSensor(self.sensing) if self.sensing.enabled else None

        c = config
        self._pitch_m = units.mm_to_m(c.pitch_mm)
        self._radius_m = units.mm_to_m(c.ball_diameter_mm / 2)
        self._mass_kg = c.ball_mass_g * 1e-3
        self._size_m = (c.rows * self._pitch_m, c.cols * self._pitch_m)
        # Heightfield creation range (mm): holds bicubic over/undershoot of a full-height step.
        self._z_range_mm = (-0.2 * c.max_height_mm - 5.0, 1.2 * c.max_height_mm + 5.0)
        self._steps_per_update = c.substeps // c.skin_updates_per_step
        self.actuators = Actuators(1, c)

        self._cid = p.connect(p.DIRECT)
        self._finalizer = weakref.finalize(self, _disconnect, self._cid)  # frees the client if never closed
        self._closed = False
        self._vertices_mm: np.ndarray | None = None
        self._ball_ids: list[int] = []
        self._dynamic_ids: list[int] = []
        self._command = self.actuators.command[0]  # views of the one world's arrays
        self._actual = self.actuators.actual[0]
        self._step_count = 0
        self._state: BallState | None = None
        self._losses: tuple[float, float, float, rolling_losses.SpeedLaw] | None = None  # applied losses (_set_losses)
        self._episode_log: list[list] | None = []  # what a copy replays: the reset, commands (with counts), set heights
        diagonal = np.linspace(1.5, min(c.rows, c.cols) - 1.5, len(self.balls))
        self.reset(np.stack([diagonal, diagonal], axis=1))

    # -- Display interface -------------------------------------------------------------------
    def reset(self, positions_px: np.ndarray, seed: int | None = None) -> BallState:
        positions_px = np.asarray(positions_px, dtype=float)
        if positions_px.shape != (self.n_balls, 2):
            raise ValueError(f"positions_px must have shape ({self.n_balls}, 2), got {positions_px.shape}")
        if seed is None:  # fresh entropy, drawn here so that a copy can replay it
            seed = int(np.random.SeedSequence().generate_state(1, np.uint64)[0])
        rng = np.random.default_rng(seed)
        self._episode_log = [["reset", positions_px.copy(), seed]]
        if self.config.randomization:
            self._randomize(seed)
        self._set_losses()
        self.actuators.reset([0], [rng], [self._episode.gain_spread])
        self._step_count = 0
        self._build_world(positions_px)
        self._replace_skin()
        # The balls' contacts with the skin now, not at the first step: the first skin update carries them
        # (``_ride_rising_skin`` reads the contact points), where it would rise through them and push them out
        # sideways along its normal (1 mm on an APF's first bump).
        p.performCollisionDetection(physicsClientId=self._cid)
        if self._camera is not None:
            true_p, true_v = self._true_state()
            self._camera.reset(np.random.default_rng(rng.integers(2**63)), 0.0, true_p, true_v)
        self._state = self._read_state()
        return self._state

    def command(self, heights_mm: np.ndarray) -> None:
        self._command[:] = heights_mm

    def advance(self) -> BallState:
        self._check_open()
        self._log_command()
        self._apply_contact_threshold()
        self.actuators.begin_period()
        cid, step = self._cid, p.stepSimulation
        camera = self._camera
        losses = self._apply_losses if self._losses is not None else None
        for u in range(self.config.skin_updates_per_step):
            self.actuators.update()
            self._replace_skin()
            if camera is None and losses is None:
                for _ in range(self._steps_per_update):
                    step(physicsClientId=cid)
            else:
                for k in range(u * self._steps_per_update + 1, (u + 1) * self._steps_per_update + 1):
                    step(physicsClientId=cid)
                    if losses is not None:
                        losses()
                    if camera is not None and k % self._substeps_per_frame == 0:
                        self._sample_camera(k)
        self._step_count += 1
        self._state = self._read_state()
        return self._state

    def state(self) -> BallState:
        assert self._state is not None
        return self._state

    def heights_mm(self) -> np.ndarray:
        return self._actual.copy()

    def extra_info(self) -> dict:
        """With camera-like sensing on, the true ball state beside the sensed one (for metrics)."""
        if self._camera is None:
            return {}
        pos, vel = self._true_state()
        return {"true_ball_positions": pos, "true_ball_velocities": vel}

    def sensing_metadata(self) -> dict:
        """``Display.sensing_metadata``: this episode's camera (its randomised latency, if any)."""
        return sensing_metadata(self._camera.config if self._camera is not None else self.sensing)

    def close(self) -> None:
        if not self._closed:
            self._command[:] = 0.0
            self._finalizer()
            self._closed = True

    # -- extras of the simulator ---------------------------------------------------------------
    @property
    def client_id(self) -> int:
        """The PyBullet physics client of this display (freed by close(), or when the display is garbage collected)."""
        return self._cid

    @property
    def time_s(self) -> float:
        return self._step_count * self.config.control_period_s

    def skin_vertices_mm(self) -> np.ndarray:
        """Heights (nx, ny) mm of the skin's vertices as the physics sees them now."""
        return self.skin.vertices_mm(self._actual)

    def ball_heights_mm(self) -> np.ndarray:
        """(n,) height of each ball's centre above the flat skin, mm (for energy checks)."""
        return np.array(
            [
                units.m_to_mm(p.getBasePositionAndOrientation(b, physicsClientId=self._cid)[0][2] - self._radius_m)
                for b in self._ball_ids
            ]
        )

    def ball_energies_j(self) -> np.ndarray:
        """(n,) mechanical energy of each ball in J: translation + rotation (hollow sphere) + gravity above z = 0."""
        cid, m = self._cid, self._mass_kg
        out = np.zeros(self.n_balls)
        for i, (b, spec) in enumerate(zip(self._ball_ids, self.balls)):
            if not spec.static:
                (_, _, z), _ = p.getBasePositionAndOrientation(b, physicsClientId=cid)
                lin, ang = (np.array(v) for v in p.getBaseVelocity(b, physicsClientId=cid))
                out[i] = (
                    0.5 * m * lin @ lin
                    + (1 / 3) * m * self._radius_m**2 * ang @ ang
                    + m * units.G_M_S2 * (z - self._radius_m)
                )
        return out

    def set_actual_heights_mm(self, heights_mm: np.ndarray) -> None:
        """Move the actuators to ``heights_mm`` at once (no lag), e.g. to start on a shaped surface."""
        if self._episode_log is not None:
            self._episode_log.append(["hold", np.array(heights_mm, dtype=float)])
        self.actuators.hold([0], np.clip(heights_mm, 0.0, self.config.max_height_mm))
        self._replace_skin()

    def set_ball_velocities_px_s(self, velocities_px_s: np.ndarray) -> None:
        """Give the dynamic balls horizontal velocities (n, 2) pixel/s (static balls' rows ignored),
        each with the spin of rolling without slip on a flat skin (e.g. to measure a coasting ball)."""
        velocities_px_s = np.asarray(velocities_px_s, dtype=float)
        if velocities_px_s.shape != (self.n_balls, 2):
            raise ValueError(f"velocities_px_s must have shape ({self.n_balls}, 2), got {velocities_px_s.shape}")
        if self._episode_log is not None:
            self._episode_log.append(["launch", velocities_px_s.copy()])
        for b, spec, (vx, vy) in zip(self._ball_ids, self.balls, units.px_to_m(velocities_px_s, self.config.pitch_mm)):
            if not spec.static:
                r = self._radius_m
                p.resetBaseVelocity(b, (vx, vy, 0.0), (-vy / r, vx / r, 0.0), physicsClientId=self._cid)

    @property
    def episode_config(self) -> SimConfig:
        """The physics of the current episode: the config, or its randomised copy drawn at reset."""
        return self._episode

    # -- copy and pickle -----------------------------------------------------------------------
    def __getstate__(self) -> dict:
        """What rebuilds this display: its config, balls and sensing, this episode's log, the pending
        command and whether it is closed (the PyBullet client itself cannot be copied)."""
        if self._episode_log is None and not self._closed:
            raise RuntimeError(
                f"this SimDisplay ran more than {MAX_LOGGED_COMMANDS} different commands since its last reset, "
                "which a copy would replay: reset() it before copying or pickling"
            )
        return {
            "config": self.config,
            "balls": self.balls,
            "sensing": self.sensing,
            "episode_log": [list(entry) for entry in self._episode_log or ()],
            "command": self._command.copy(),
            "closed": self._closed,
        }

    def __setstate__(self, state: dict) -> None:
        """A new physics world from the config, then the episode replayed: the same bodies, skin,
        actuators, sensor and generators, bit for bit."""
        SimDisplay.__init__(self, state["config"], state["balls"], state["sensing"])
        if state["closed"]:
            self.close()
            return
        for op, *args in state["episode_log"]:
            if op == "reset":
                self.reset(*args)
            elif op == "advance":
                command, count = args
                for _ in range(count):
                    self.command(command)
                    self.advance()
            elif op == "launch":
                self.set_ball_velocities_px_s(args[0])
            else:
                self.set_actual_heights_mm(args[0])
        self.command(state["command"])

    # -- internals -----------------------------------------------------------------------------
    def _log_command(self):
        """Note this period's command for a copy to replay (a repeat of the last one as a count)."""
        log = self._episode_log
        if log is None:
            return
        last = log[-1]
        if last[0] == "advance" and np.array_equal(last[1], self._command):
            last[2] += 1
        elif len(log) > MAX_LOGGED_COMMANDS:
            self._episode_log = None  # too long to replay: copies are refused until the next reset
        else:
            log.append(["advance", self._command.copy(), 1])

    @staticmethod
    def _make_skin(c: SimConfig) -> Skin:
        return Skin(
            c.rows,
            c.cols,
            c.skin_vertices_per_pixel,
            c.skin_interpolation,
            c.skin_transition_px,
            c.skin_dome_fraction,
            c.skin_membrane_length_px,
        )

    def _randomize(self, seed: int | None) -> None:
        """This episode's physics from ``seed`` (``Randomization.sample``): actuators, skin, camera, balls."""
        c, sensing = Randomization.apply(self.config, self.sensing, self.config.randomization.sample(seed))
        self._episode = c
        self.actuators.set_world(0, c)
        if c.skin_transition_px != self.skin.transition_px and c.skin_interpolation in ("square", "domed"):
            self.skin = self._make_skin(c)
        if "latency_s" in self.config.randomization.as_dict():
            self._camera = CameraSensor(sensing) if sensing.enabled else None

    def _check_open(self):
        if self._closed:
            raise RuntimeError("SimDisplay is closed")

    def _apply_contact_threshold(self):
        cbt = self.config.contact_breaking_threshold_m
        if _cbt_in_force[0] != cbt:
            p.setPhysicsEngineParameter(contactBreakingThreshold=cbt, physicsClientId=self._cid)
            _cbt_in_force[0] = cbt

    def _build_world(self, positions_px: np.ndarray):
        c, cid = self.config, self._cid
        p.resetSimulation(physicsClientId=cid)
        p.setGravity(0, 0, -units.G_M_S2, physicsClientId=cid)
        p.setPhysicsEngineParameter(
            fixedTimeStep=1.0 / c.physics_hz,
            numSubSteps=0,
            numSolverIterations=c.solver_iterations,
            useSplitImpulse=1,
            splitImpulsePenetrationThreshold=0.0,
            contactERP=0.8,
            contactBreakingThreshold=c.contact_breaking_threshold_m,
            restitutionVelocityThreshold=0.0,  # Bullet's default 0.2 m/s would make every impact here inelastic
            physicsClientId=cid,
        )
        _cbt_in_force[0] = c.contact_breaking_threshold_m
        self._vertices_mm = None
        nx, ny = self.skin.shape
        lo, hi = (units.mm_to_m(z) for z in self._z_range_mm)
        data = np.zeros((nx, ny))
        data[0, 0], data[-1, -1] = lo, hi
        self._mesh_scale = [self._size_m[0] / (nx - 1), self._size_m[1] / (ny - 1), 1.0]
        self._skin_shape = p.createCollisionShape(
            p.GEOM_HEIGHTFIELD,
            meshScale=self._mesh_scale,
            heightfieldData=data.T.ravel().tolist(),
            numHeightfieldRows=nx,
            numHeightfieldColumns=ny,
            physicsClientId=cid,
        )
        skin = p.createMultiBody(
            0,
            self._skin_shape,
            basePosition=[self._size_m[0] / 2, self._size_m[1] / 2, (lo + hi) / 2],
            useMaximalCoordinates=True,
            physicsClientId=cid,
        )
        self._skin_body = skin
        p.setCollisionFilterGroupMask(skin, -1, _SKIN_GROUP, _SKIN_MASK, physicsClientId=cid)
        # Bullet combines friction as the product of the two bodies' (lateral) and as rolling_ball x friction_skin:
        # the balls' own friction sqrt(ball_ball_friction) and the skin's lateral_friction / that (_friction).
        p.changeDynamics(
            skin,
            -1,
            lateralFriction=self._friction()[1],
            restitution=0.0,
            rollingFriction=0.0,
            spinningFriction=0.0,
            physicsClientId=cid,
        )
        if c.rim:
            self._build_rim()
        self._ball_ids = [self._make_ball(spec, xy) for spec, xy in zip(self.balls, positions_px)]
        self._dynamic_ids = [b for b, spec in zip(self._ball_ids, self.balls) if not spec.static]

    def _make_ball(self, spec: BallSpec, xy_px: np.ndarray) -> int:
        c, cid = self._episode, self._cid
        shape = p.createCollisionShape(p.GEOM_SPHERE, radius=self._radius_m, physicsClientId=cid)
        pos = [units.px_to_m(xy_px[0], c.pitch_mm), units.px_to_m(xy_px[1], c.pitch_mm), self._radius_m]
        ball_mu, skin_mu = self._friction()
        if spec.static:
            body = p.createMultiBody(0, shape, basePosition=pos, useMaximalCoordinates=True, physicsClientId=cid)
            p.changeDynamics(body, -1, lateralFriction=ball_mu, restitution=self._restitution, physicsClientId=cid)
            return body
        self._mass_kg = c.ball_mass_g * 1e-3
        inertia = (2.0 / 3.0) * self._mass_kg * self._radius_m**2  # hollow sphere
        body = p.createMultiBody(
            self._mass_kg, shape, basePosition=pos, useMaximalCoordinates=True, physicsClientId=cid
        )
        native = c.dissipation.model == "pybullet"
        damping = 1.0 - math.exp(-c.dissipation.damping_per_s) if native else 0.0  # Bullet: v *= (1 - d)^dt
        p.changeDynamics(
            body,
            -1,
            mass=self._mass_kg,
            localInertiaDiagonal=[inertia] * 3,
            lateralFriction=ball_mu,
            restitution=self._restitution,
            rollingFriction=units.mm_to_m(c.dissipation.rolling_resistance_mm) / skin_mu if native else 0.0,
            spinningFriction=0.0,
            linearDamping=damping,
            angularDamping=damping,
            physicsClientId=cid,
        )
        return body

    @property
    def _restitution(self) -> float:
        """Each ball's restitution: Bullet multiplies the two bodies', so two balls meet with ``ball_restitution``
        and a ball meets the skin and the rim (restitution 0) inelastically."""
        return math.sqrt(self.config.ball_restitution)

    def _friction(self) -> tuple[float, float]:
        """(the balls', the skin's and rim's) friction coefficients: their products are ``ball_ball_friction``
        between balls (at least 1e-6: Bullet needs a nonzero coefficient per body) and ``lateral_friction``
        between a ball and the skin."""
        ball = max(math.sqrt(self.config.ball_ball_friction), 1e-3)
        return ball, self.config.lateral_friction / ball

    def _set_losses(self) -> None:
        """This episode's applied losses per substep: (damping factor, rolling factor, dt s, speed law), or None."""
        d, dt, radius_mm = self._episode.dissipation, 1.0 / self.config.physics_hz, self._episode.ball_diameter_mm / 2
        k_roll = rolling_losses.rolling_factor(d.rolling_resistance_mm, radius_mm)
        law = rolling_losses.speed_law(d, radius_mm, self.config.pitch_mm)
        applied = d.model == "applied" and (d.damping_per_s > 0 or rolling_losses.has_losses(k_roll, law))
        self._losses = (rolling_losses.damping_factor(d.damping_per_s, dt), k_roll, dt, law) if applied else None

    def _apply_losses(self) -> None:
        """One substep of ``models.rolling_losses`` on every dynamic ball (after PyBullet's step).

        On the skin (contact normal n from the skin to the ball, N the solver's normal force): the
        velocity and spin along the skin are scaled by the rolling-resistance factor, then everything
        by the damping factor; off the skin only the damping acts."""
        damp, k_roll, dt, law = cast(tuple, self._losses)
        rolling = rolling_losses.has_losses(k_roll, law)
        cid, skin, mass = self._cid, self._skin_body, self._mass_kg
        for b in self._dynamic_ids:
            (vx, vy, vz), (wx, wy, wz) = p.getBaseVelocity(b, physicsClientId=cid)
            scale = 1.0
            if rolling:
                force = nx = ny = nz = 0.0
                for c in p.getContactPoints(bodyA=b, bodyB=skin, physicsClientId=cid):
                    f, (cx, cy, cz) = c[9], c[7]
                    force += f
                    nx, ny, nz = nx + f * cx, ny + f * cy, nz + f * cz
                if force > 0.0:
                    norm = math.sqrt(nx * nx + ny * ny + nz * nz)
                    nx, ny, nz = nx / norm, ny / norm, nz / norm
                    vn, wn = vx * nx + vy * ny + vz * nz, wx * nx + wy * ny + wz * nz
                    tx, ty, tz = vx - vn * nx, vy - vn * ny, vz - vn * nz  # velocity along the skin
                    speed = math.sqrt(tx * tx + ty * ty + tz * tz)
                    scale = rolling_losses.speed_scale(speed, force / mass, k_roll, dt, *law)
                    vx, vy, vz = vn * nx + scale * tx, vn * ny + scale * ty, vn * nz + scale * tz
                    wx, wy, wz = (
                        wn * nx + scale * (wx - wn * nx),
                        wn * ny + scale * (wy - wn * ny),
                        wn * nz + scale * (wz - wn * nz),
                    )
            if scale != 1.0 or damp != 1.0:
                p.resetBaseVelocity(
                    b,
                    (damp * vx, damp * vy, damp * vz),
                    (damp * wx, damp * wy, damp * wz),
                    physicsClientId=cid,
                )

    def _build_rim(self):
        c, cid = self.config, self._cid
        w, h = self._size_m
        t, z = 0.02, units.mm_to_m(c.rim_height_mm)
        walls = [
            ((-t / 2, h / 2), (t / 2, h / 2 + t)),
            ((w + t / 2, h / 2), (t / 2, h / 2 + t)),
            ((w / 2, -t / 2), (w / 2 + t, t / 2)),
            ((w / 2, h + t / 2), (w / 2 + t, t / 2)),
        ]
        for (x, y), (hx, hy) in walls:
            shape = p.createCollisionShape(p.GEOM_BOX, halfExtents=[hx, hy, z / 2], physicsClientId=cid)
            body = p.createMultiBody(
                0, shape, basePosition=[x, y, z / 2], useMaximalCoordinates=True, physicsClientId=cid
            )
            p.changeDynamics(body, -1, lateralFriction=self._friction()[1], restitution=0.0, physicsClientId=cid)

    def _replace_skin(self):
        """Give the heightfield the current actuator heights, carry the balls up with it, drop stale contacts."""
        vertices = self.skin.vertices_mm(self._actual)
        if self._vertices_mm is not None:
            self._ride_rising_skin(vertices - self._vertices_mm)
        self._vertices_mm = vertices
        nx, ny = self.skin.shape
        cid = self._cid
        p.createCollisionShape(
            p.GEOM_HEIGHTFIELD,
            meshScale=self._mesh_scale,
            heightfieldData=units.mm_to_m(vertices).T.ravel().tolist(),
            numHeightfieldRows=nx,
            numHeightfieldColumns=ny,
            replaceHeightfieldIndex=self._skin_shape,
            physicsClientId=cid,
        )
        p.setCollisionFilterGroupMask(self._skin_body, -1, _SKIN_GROUP, _SKIN_MASK, physicsClientId=cid)

    def _ride_rising_skin(self, rise_mm: np.ndarray):
        """Move each dynamic ball in contact up by the skin's rise (vertex grid, mm) under its contact points."""
        cid, skin, pitch = self._cid, self._skin_body, self.config.pitch_mm
        for b in self._dynamic_ids:
            lift_m = 0.0
            for c in p.getContactPoints(bodyA=b, bodyB=skin, physicsClientId=cid):
                x_px, y_px = units.m_to_px(c[6][0], pitch), units.m_to_px(c[6][1], pitch)
                lift_m = max(lift_m, units.mm_to_m(self.skin.grid_value_at(rise_mm, x_px, y_px)) - max(c[8], 0.0))
            if lift_m > 0.0:
                pos, orn = p.getBasePositionAndOrientation(b, physicsClientId=cid)
                lin, ang = p.getBaseVelocity(b, physicsClientId=cid)
                p.resetBasePositionAndOrientation(b, (pos[0], pos[1], pos[2] + lift_m), orn, physicsClientId=cid)
                p.resetBaseVelocity(b, lin, ang, physicsClientId=cid)  # a reset of the pose zeroes the velocity

    def _true_state(self) -> tuple[np.ndarray, np.ndarray]:
        cid, pitch = self._cid, self.config.pitch_mm
        pos = np.empty((self.n_balls, 2))
        vel = np.empty((self.n_balls, 2))
        for i, b in enumerate(self._ball_ids):
            pos[i] = p.getBasePositionAndOrientation(b, physicsClientId=cid)[0][:2]
            vel[i] = p.getBaseVelocity(b, physicsClientId=cid)[0][:2]
        return units.m_to_px(pos, pitch), units.m_to_px(vel, pitch)

    def _sample_camera(self, substep: int):
        t = (self._step_count + substep / self.config.substeps) * self.config.control_period_s
        cast(CameraSensor, self._camera).sample(t, *self._true_state())  # called only with camera sensing

    def _read_state(self) -> BallState:
        if self._camera is None:
            pos, vel = self._true_state()
            t = self.time_s
        else:
            pos, vel, t = self._camera.read()
        return BallState(pos, vel, t, np.ones(self.n_balls, dtype=bool))
