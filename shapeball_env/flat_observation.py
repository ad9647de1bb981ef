"""The one flat (Box) form of a one-ball goal task's Dict observation: ``[observation, desired_goal]``.

``achieved_goal`` is left out: it is the ball's position (pixel), already the vector's first two
entries. ``agents.vec_adapter.SB3VecAdapter`` (``flatten=True``) trains on this form and the
evaluation harness gives it to a model that takes a Box, so a model trained on one runs on the other.
Gymnasium's ``spaces.flatten`` differs (keys in alphabetical order, ``achieved_goal`` kept: 2 more
entries); the harness still recognises a model trained under ``FlattenObservation`` by its size.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import cast

import numpy as np
from gymnasium import spaces

KEYS = ("observation", "desired_goal")


def flat_goal_space(space: spaces.Dict) -> spaces.Box:
    """The Box of ``flatten_goal``'s output for a goal Dict ``space`` (float32)."""
    o, g = (cast(spaces.Box, space[k]) for k in KEYS)
    return spaces.Box(np.concatenate([o.low, g.low]), np.concatenate([o.high, g.high]), dtype=np.float32)


def flatten_goal(observation: Mapping[str, np.ndarray]) -> np.ndarray:
    """``[observation, desired_goal]`` of one goal observation (size,) or of a batch (B, size)."""
    return np.concatenate([np.asarray(observation[k], np.float32) for k in KEYS], axis=-1)
