"""The batched analytic backend: N displays x n balls as arrays, no PyBullet.

One file per idea: ``surface`` (skin stencils and derivatives), ``dynamics`` (the rolling ball on
the offset surface, dissipation), ``actuators`` (lag, gain spread), ``contacts`` (edges, rim,
ball-ball), ``camera`` (batched camera sensing), ``batch`` (the N-world stepper), ``display`` (one
world behind the ``Display`` interface), ``config`` (the backend's own settings).
"""

from .batch import AnalyticBatch, BatchState
from .config import AnalyticConfig
from .display import AnalyticDisplay

__all__ = ["AnalyticBatch", "AnalyticConfig", "AnalyticDisplay", "BatchState"]
