"""The paper's two-layer artificial potential field (APF) controller (Sec. II, Algorithm 1).

KPF layer (``kpf``): desired velocity fields. PPF layer (``ppf``): Gaussian repulsors sampled at
the actuators. ``APFController`` composes them for n balls, ``batched`` for B worlds in one call.
``APFPolicy`` (one ball) and ``multi_policy`` (several) read shapeball observations through the
env's ``ObservationSpec`` and offer SB3's ``predict`` interface.
"""

from .controller import APFController, Geometry
from .params import PRESETS, TABLE_I, TABLE_II, APFParams
from .policy import APFPolicy

__all__ = ["APFController", "APFParams", "APFPolicy", "Geometry", "PRESETS", "TABLE_I", "TABLE_II"]
