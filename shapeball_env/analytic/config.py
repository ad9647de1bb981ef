"""Settings of the analytic backend that the PyBullet display does not have.

physics_hz: integration rate of the semi-implicit Euler substeps (Hz), a whole multiple of the
    control rate and of the skin updates; the camera rate must divide it when sensing is on.
    Default 520 Hz, 20 substeps per 1/26 s control period: the APF position run's max path error is
    0.031 pixel against the same integrator at 8320 Hz (0.064 at 260 Hz, 0.015 at 1040 Hz;
    benchmarks/bench_batched.py), well under the 0.15 pixel budget against PyBullet, at half the cost
    of 1040 Hz (the first prototype's errors: 0.052 / 0.027 / 0.014 against RK2 at 4160 Hz).
backend: "numpy" (the reference), "numba" (``kernel_numba``, the same equations compiled; needs the
    numba package) or "auto" (default: numba where it imports, else numpy). Both give batch-size
    independent numbers and agree to rounding.
fused: with the numba backend, the vector env's whole step (validation, actuators, skin, physics,
    losses, rewards, observations) in one compiled call over the worlds in parallel (``fused``;
    default). False: the staged path, numpy around the compiled substeps (the same numbers; the skin
    push and the actuators' second order always take it).
ball_contact: "3d" (default): balls touch in 3-D, each centre at its height on the skin (``contacts``);
    "discs": as discs at one height, 2r apart horizontally (the ``-v0`` ids keep it, so their
    analytic results reproduce).
flight: on (default), a ball leaves a skin that falls away faster than it can follow (an update that
    drops the skin under it, a crest sharper than g / v^2) and lands again, its spin kept (``flight``), as
    PyBullet's ball does; off: it rides the skin wherever it goes (the model before this setting).
    On the APF obstacle run it brings the least clearance within 0.038 pixel of the converged PyBullet
    reference (0.045 without; benchmarks/results/analytic_validation.md).
skin_velocity_push: off by default, as the PyBullet display (a moving skin carries the ball
    vertically and leaves its horizontal velocity alone). On: a change of the skin's vertical
    velocity under the ball acts as a normal impulse (``dynamics.RollingBall.skin_push``).

The ``SimConfig`` fields that only PyBullet uses (physics_hz, skin_vertices_per_pixel,
lateral_friction, contact_breaking_threshold_m, solver_iterations, rim_height_mm) are ignored.
"""

from __future__ import annotations

from dataclasses import dataclass

from ..config import SensingConfig, SimConfig, _is_whole, rates_for_period

BACKENDS = ("auto", "numpy", "numba")
CONTACTS = ("offset", "footprint")
BALL_CONTACTS = ("3d", "discs")


@dataclass(frozen=True)
class AnalyticConfig:
    physics_hz: float = 520.0
    skin_velocity_push: bool = False
    backend: str = "auto"
    fused: bool = True
    # the contact model (``footprint``)
    contact: str = "offset"
    footprint_samples_per_radius: int = 4
    ball_contact: str = "3d"
    flight: bool = True

    def __post_init__(self):
        if not self.physics_hz > 0:
            raise ValueError("analytic.physics_hz must be > 0")
        if self.backend not in BACKENDS:
            raise ValueError(f"analytic.backend must be one of {BACKENDS}, got {self.backend!r}")
        if self.contact not in CONTACTS:
            raise ValueError(f"analytic.contact must be one of {CONTACTS}, got {self.contact!r}")
        if self.ball_contact not in BALL_CONTACTS:
            raise ValueError(f"analytic.ball_contact must be one of {BALL_CONTACTS}, got {self.ball_contact!r}")
        n = self.footprint_samples_per_radius
        if not (isinstance(n, int) and not isinstance(n, bool) and 2 <= n <= 16):
            raise ValueError(f"analytic.footprint_samples_per_radius must be an integer in [2, 16], got {n!r}")

    @property
    def footprint_n(self) -> int:
        """Search-grid points per radius of the footprint contact; 0 with the offset surface."""
        return self.footprint_samples_per_radius if self.contact == "footprint" else 0

    def resolved_backend(self) -> str:
        """ "numpy" or "numba"; ImportError if numba was asked for and is missing."""
        if self.backend == "numpy":
            return "numpy"
        try:
            import numba  # noqa: F401
        except ImportError:
            if self.backend == "numba":
                raise ImportError("analytic.backend='numba' needs the numba package (pip install numba)") from None
            return "numpy"
        return "numba"

    def substeps(self, display: SimConfig) -> int:
        """Physics substeps per control period; ValueError unless whole and divisible by the skin updates."""
        n = self.physics_hz * display.control_period_s
        if not _is_whole(n):
            raise ValueError(
                f"analytic.physics_hz * control_period_s must be a whole number, got {n:.4f}; at "
                f"{display.control_period_s:.4g} s use e.g. "
                f"{rates_for_period(display.control_period_s, analytic_hz=self.physics_hz)['analytic_hz']:g} Hz "
                "(config.rates_for_period)"
            )
        n = int(round(n))
        if n % display.skin_updates_per_step:
            raise ValueError(
                f"skin_updates_per_step ({display.skin_updates_per_step}) must divide the {n} analytic substeps"
            )
        return n

    def substeps_per_frame(self, sensing: SensingConfig) -> int:
        ratio = self.physics_hz / sensing.camera_hz
        if not _is_whole(ratio):
            raise ValueError(
                f"sensing.camera_hz ({sensing.camera_hz}) must divide analytic.physics_hz ({self.physics_hz})"
            )
        return int(round(ratio))
