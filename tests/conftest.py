import numpy as np
import pytest

import shapeball_env  # noqa: F401  (registers the env ids)
from shapeball_env.config import NO_DISSIPATION, display_config
from shapeball_env.display import BallSpec
from shapeball_env.sim.sim_display import SimDisplay


@pytest.fixture
def frictionless_display():
    """One ball, no dissipation, no actuator lag: for physics checks against closed-form answers."""
    d = SimDisplay(display_config("default", dissipation=NO_DISSIPATION, actuator_tau_s=0.0), [BallSpec()])
    yield d
    d.close()


def slope_heights(deg: float, rows: int = 10, cols: int = 10, pitch_mm: float = 60.0) -> np.ndarray:
    """Actuator heights (mm) of a plane rising along x at ``deg`` degrees, 0 mm at the first column."""
    rise = np.tan(np.radians(deg)) * np.arange(rows) * pitch_mm
    return np.repeat(rise[:, None], cols, axis=1)
