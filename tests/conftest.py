import fcntl
import importlib.util
import os
import subprocess
import sys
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


def pytest_sessionstart(session):
    """Under pytest-xdist, on the controller before the workers start: compile the analytic kernels
    (``warm_kernels.py``: the serial and parallel step and staged physics, at once). On a cold
    numba cache each worker and each example subprocess would otherwise compile its own copy
    (40-95 s of CPU each)."""
    if os.environ.get("PYTEST_XDIST_WORKER") or session.config.getoption("dist", "no") == "no":
        return
    if importlib.util.find_spec("numba") is None:
        return
    script = Path(__file__).with_name("warm_kernels.py")
    kinds = ("serial", "parallel", "staged", "staged_parallel")
    print("conftest: compiling the analytic kernels once, before the workers start", file=sys.stderr)
    procs = [subprocess.Popen([sys.executable, str(script), k], stdout=subprocess.DEVNULL) for k in kinds]
    for kind, p in zip(kinds, procs):
        if p.wait() != 0:  # the tests that step it will fail and say why
            print(f"conftest: compiling the {kind} analytic kernel failed (exit {p.returncode})", file=sys.stderr)
