"""Gymnasium, PettingZoo and native vector envs: views on one ``BatchCore`` over any display."""

from .batch_core import BatchCore
from .env_config import EnvConfig
from .multi_ball import MultiBallEnv
from .parallel import ShapeBallParallelEnv, env, parallel_env
from .single_ball import ShapeBallEnv, ShapeBallGoalEnv
from .vector import MultiBallVectorEnv, ShapeBallVectorEnv

__all__ = [
    "BatchCore",
    "EnvConfig",
    "MultiBallEnv",
    "MultiBallVectorEnv",
    "ShapeBallEnv",
    "ShapeBallGoalEnv",
    "ShapeBallParallelEnv",
    "ShapeBallVectorEnv",
    "env",
    "parallel_env",
]
