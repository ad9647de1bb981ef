"""How many PyBullet worlds fit in memory: the vector env's check before it builds them.

Each PyBullet world (a physics client with its soft skin) holds tens of MB, and a process that runs
out while building them dies in C++ (``std::bad_alloc``) rather than raising. ``check_pybullet_worlds``
refuses a world count whose estimate (``PYBULLET_WORLD_MB`` per world, times ``SAFETY_FACTOR``) exceeds
the memory available to this process (``available_memory_bytes``), and any count above an optional
hard cap, with an error that names the estimate and suggests the analytic backend.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from ..config import check_number

resource: Any
try:
    import resource
except ImportError:  # not on Windows
    resource = None

# resident memory per PyBullet world (MB = 2**20 bytes) by fidelity preset, measured as the growth of
# VmRSS (and VmSize, within 2 %) over 10 worlds after one reset (PyBullet 3.2.7, Linux x86-64)
PYBULLET_WORLD_MB = {"fast": 34.0, "default": 37.0, "precise": 50.0}
SAFETY_FACTOR = 1.25  # headroom for the process's own growth while the worlds are built and stepped


def world_mb(preset: str) -> float:
    """Estimated memory of one PyBullet world of ``preset`` (MB); the largest figure for an unknown one."""
    return PYBULLET_WORLD_MB.get(preset, max(PYBULLET_WORLD_MB.values()))


def available_memory_bytes() -> int | None:
    """Bytes this process can still allocate: the least of the system's available memory
    (``MemAvailable`` in /proc/meminfo, else ``os.sysconf``), the cgroup's memory.max less its use,
    and the address-space limit (``ulimit -v``) less the current size; None when none can be read."""
    found = [v for v in (_system_available(), _cgroup_available(), _address_space_available()) if v is not None]
    return min(found) if found else None


def check_pybullet_worlds(n: int, preset: str, max_worlds: int | None = None) -> None:
    """ValueError if ``n`` PyBullet worlds of ``preset`` exceed ``max_worlds`` or the available memory."""
    if max_worlds is not None:
        check_number("max_pybullet_worlds", max_worlds, 1, integer=True)
    per_world = world_mb(preset)
    advice = "use backend='analytic' (N worlds as arrays, a few kB each) or fewer worlds"
    if max_worlds is not None and n > max_worlds:
        raise ValueError(f"num_envs={n} PyBullet worlds exceeds max_pybullet_worlds={max_worlds}; {advice}")
    available = available_memory_bytes()
    if available is None:
        return
    need = n * per_world * SAFETY_FACTOR * 2**20
    if need > available:
        fits = int(available / (per_world * SAFETY_FACTOR * 2**20))
        raise ValueError(
            f"num_envs={n} PyBullet worlds need about {n * per_world / 1024:.1f} GB (~{per_world:.0f} MB per "
            f"world of preset {preset!r}, x{SAFETY_FACTOR} headroom) but {available / 2**30:.1f} GB is "
            f"available: at most {fits} fit; {advice}"
        )


def _system_available() -> int | None:
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemAvailable:"):
                return int(line.split()[1]) * 1024  # kB
    except (OSError, ValueError, IndexError):
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (OSError, ValueError, AttributeError):
        return None


def _cgroup_available(root: Path = Path("/sys/fs/cgroup")) -> int | None:
    """cgroup v2: memory.max less memory.current (None without a limit)."""
    try:
        limit = (root / "memory.max").read_text().strip()
        if limit == "max":
            return None
        return max(int(limit) - int((root / "memory.current").read_text()), 0)
    except (OSError, ValueError):
        return None


def _address_space_available() -> int | None:
    """RLIMIT_AS (``ulimit -v``) less this process's VmSize (None without a limit)."""
    if resource is None:
        return None
    soft, _ = resource.getrlimit(resource.RLIMIT_AS)
    if soft == resource.RLIM_INFINITY:
        return None
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmSize:"):
                return max(soft - int(line.split()[1]) * 1024, 0)
    except (OSError, ValueError, IndexError):
        pass
    return soft
