"""shapeball: balls on soft shape displays, simulated in PyBullet or on hardware.

Importing the package registers the Gymnasium ids listed in ``ENV_IDS``.
Units everywhere: positions in pixels (1 pixel = one actuator pitch), velocities in pixel/s,
heights in mm, time in s.
"""

from importlib.metadata import PackageNotFoundError, version
from typing import Any

from gymnasium.envs.registration import register, registry

from .batch_display import BatchDisplay, BatchState, DisplayList
from .config import DisplayConfig, Dissipation, SensingConfig, SimConfig, display_config
from .display import BallSpec, BallState, Display
from .observation import ObservationSpec

try:  # pyproject.toml holds the number; the installed package's metadata carries it here
    __version__ = version("shapeball")
except PackageNotFoundError:  # imported from a source tree that was never installed
    __version__ = "0+unknown"

# id -> (entry point, kwargs, max_episode_steps at 26 Hz). v2: every fidelity preset resolves PyBullet's skin
# finely enough to be within 0.1 pixel of the converged reference (config.PRESETS); from v1 the simulator
# applies the rolling losses itself (config.Dissipation, models.rolling_losses), one formula on both backends.
ENV_IDS: dict[str, tuple[str, dict[str, Any], int]] = {
    "ShapeBall-v2": ("shapeball_env.envs.single_ball:ShapeBallGoalEnv", {"task": "position"}, 260),
    "ShapeBallObstacle-v2": ("shapeball_env.envs.single_ball:ShapeBallGoalEnv", {"task": "obstacle"}, 260),
    "ShapeBallVelocityField-v2": ("shapeball_env.envs.single_ball:ShapeBallEnv", {"task": "velocity_field"}, 104),
    "ShapeBallLimitCycle-v2": ("shapeball_env.envs.single_ball:ShapeBallEnv", {"task": "limit_cycle"}, 520),
    # several balls, one centralised controller (shapeball_env.envs.multi_ball; PettingZoo: envs.parallel)
    "ShapeBallMulti-v2": ("shapeball_env.envs.multi_ball:MultiBallEnv", {"task": "position", "n_balls": 3}, 260),
    "ShapeBallMultiObstacle-v2": (
        "shapeball_env.envs.multi_ball:MultiBallEnv",
        {"task": "obstacle", "n_balls": 2},
        260,
    ),
    "ShapeBallFormation-v2": ("shapeball_env.envs.multi_ball:MultiBallEnv", {"task": "formation", "n_balls": 3}, 260),
}


def _legacy(version: str) -> dict[str, tuple[str, dict[str, Any], int]]:
    """The ids of ENV_IDS at ``version``, built by ``shapeball_env.envs.<version>``'s classes."""
    return {
        _id.replace("-v2", f"-{version}"): (
            f"shapeball_env.envs.{version}:" + _entry.split(":")[1] + version.upper(),
            _kwargs,
            _steps,
        )
        for _id, (_entry, _kwargs, _steps) in ENV_IDS.items()
    }


# The same envs on the v1 presets' coarser skins (shapeball_env.envs.v1), and those with PyBullet's own
# rolling friction and damping (shapeball_env.envs.v0), so that results of the v1 and v0 ids reproduce.
V1_ENV_IDS = _legacy("v1")
V0_ENV_IDS = _legacy("v0")

# The physical display (shapeball_env.hardware, the `hardware` extra): the same envs on a
# HardwareDisplay, real time; gym.make(id, hardware="config.json"). Not deterministic.
HARDWARE_ENV_IDS: dict[str, tuple[str, dict[str, Any], int]] = {
    "ShapeBallHardware-v0": ("shapeball_env.hardware.envs:make_hardware_env", {"task": "position"}, 260),
    "ShapeBallHardwareObstacle-v0": ("shapeball_env.hardware.envs:make_hardware_env", {"task": "obstacle"}, 260),
    "ShapeBallHardwareVelocityField-v0": (
        "shapeball_env.hardware.envs:make_hardware_env",
        {"task": "velocity_field"},
        104,
    ),
    "ShapeBallHardwareLimitCycle-v0": ("shapeball_env.hardware.envs:make_hardware_env", {"task": "limit_cycle"}, 520),
    "ShapeBallHardwareMulti-v0": (
        "shapeball_env.hardware.envs:make_hardware_env",
        {"task": "position", "n_balls": 2},
        260,
    ),
}

# The simulated ids also vectorise natively on the batched analytic backend:
# gym.make_vec(id, num_envs=N, vectorization_mode="vector_entry_point").
_VECTOR_ENTRY = {
    "ShapeBallEnv": "shapeball_env.envs.vector:ShapeBallVectorEnv",
    "ShapeBallGoalEnv": "shapeball_env.envs.vector:ShapeBallVectorEnv",
    "MultiBallEnv": "shapeball_env.envs.vector:MultiBallVectorEnv",
    "ShapeBallEnvV1": "shapeball_env.envs.v1:ShapeBallVectorEnvV1",
    "ShapeBallGoalEnvV1": "shapeball_env.envs.v1:ShapeBallVectorEnvV1",
    "MultiBallEnvV1": "shapeball_env.envs.v1:MultiBallVectorEnvV1",
    "ShapeBallEnvV0": "shapeball_env.envs.v0:ShapeBallVectorEnvV0",
    "ShapeBallGoalEnvV0": "shapeball_env.envs.v0:ShapeBallVectorEnvV0",
    "MultiBallEnvV0": "shapeball_env.envs.v0:MultiBallVectorEnvV0",
}

for _ids, _nondeterministic in ((ENV_IDS, False), (V1_ENV_IDS, False), (V0_ENV_IDS, False), (HARDWARE_ENV_IDS, True)):
    for _id, (_entry, _kwargs, _steps) in _ids.items():
        if _id not in registry:
            _vector = _VECTOR_ENTRY.get(_entry.split(":")[1])
            # disable_env_checker: Gymnasium 1.4's passive checker breaks every step after a failed first
            # reset (TypeError); the tests run gymnasium.utils.env_checker.check_env on every id instead.
            register(
                id=_id,
                entry_point=_entry,
                kwargs=_kwargs,
                max_episode_steps=_steps,
                nondeterministic=_nondeterministic,
                disable_env_checker=True,
                vector_entry_point=_vector,
            )

__all__ = [
    "ENV_IDS",
    "HARDWARE_ENV_IDS",
    "V0_ENV_IDS",
    "V1_ENV_IDS",
    "BallSpec",
    "BallState",
    "BatchDisplay",
    "BatchState",
    "Display",
    "DisplayConfig",
    "DisplayList",
    "Dissipation",
    "ObservationSpec",
    "SensingConfig",
    "SimConfig",
    "display_config",
]
