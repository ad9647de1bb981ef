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
