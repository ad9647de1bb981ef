import fcntl
import os
import tempfile
from pathlib import Path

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


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_protocol(item, nextitem):
    """Under pytest-xdist (``-n auto``) a ``realtime`` test runs alone: it waits for the other workers'
    running tests to end and holds theirs back until it is done (a readers-writer lock on two files;
    the turnstile keeps the realtime test from starving). Without xdist it does nothing."""
    run = os.environ.get("PYTEST_XDIST_TESTRUNUID")
    if run is None:
        yield
        return
    base = Path(tempfile.gettempdir()) / f"shapeball-tests-{run}"
    alone = item.get_closest_marker("realtime") is not None
    with open(f"{base}.turnstile", "a") as turnstile, open(f"{base}.lock", "a") as lock:
        fcntl.flock(turnstile, fcntl.LOCK_EX)
        fcntl.flock(lock, fcntl.LOCK_EX if alone else fcntl.LOCK_SH)
        if not alone:
            fcntl.flock(turnstile, fcntl.LOCK_UN)
        try:
            yield
        finally:
            fcntl.flock(lock, fcntl.LOCK_UN)
            fcntl.flock(turnstile, fcntl.LOCK_UN)
