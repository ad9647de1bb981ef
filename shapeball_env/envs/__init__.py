"""Gymnasium and PettingZoo envs over any Display."""

from .env_config import EnvConfig
from .single_ball import ShapeBallEnv, ShapeBallGoalEnv

__all__ = ["EnvConfig", "ShapeBallEnv", "ShapeBallGoalEnv"]
