"""shapeball: balls on soft shape displays, simulated in PyBullet or on hardware.

Importing the package registers the Gymnasium ids listed in ``ENV_IDS``.
Units everywhere: positions in pixels (1 pixel = one actuator pitch), velocities in pixel/s,
heights in mm, time in s.
"""

from gymnasium.envs.registration import register, registry

from .config import DisplayConfig, Dissipation, SensingConfig, display_config
from .display import BallSpec, BallState, Display

__version__ = "0.1.0"

# id -> (entry point, kwargs, max_episode_steps at 26 Hz)
ENV_IDS = {
    "ShapeBall-v0": ("shapeball_env.envs.single_ball:ShapeBallGoalEnv", {"task": "position"}, 260),
    "ShapeBallObstacle-v0": ("shapeball_env.envs.single_ball:ShapeBallGoalEnv", {"task": "obstacle"}, 260),
    "ShapeBallVelocityField-v0": ("shapeball_env.envs.single_ball:ShapeBallEnv", {"task": "velocity_field"}, 104),
    "ShapeBallLimitCycle-v0": ("shapeball_env.envs.single_ball:ShapeBallEnv", {"task": "limit_cycle"}, 520),
}

for _id, (_entry, _kwargs, _steps) in ENV_IDS.items():
    if _id not in registry:
        register(id=_id, entry_point=_entry, kwargs=_kwargs, max_episode_steps=_steps)

__all__ = ["ENV_IDS", "BallSpec", "BallState", "Display", "DisplayConfig", "Dissipation", "SensingConfig", "display_config"]
