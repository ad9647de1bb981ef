"""The emulator's hidden physical model: ``display`` / ``sensing`` sections, as an env config takes them.

``load_physics(source)`` reads a JSON file (or takes a dict) ``{"display": {...}, "sensing": {...}}``
and checks it against ``SimConfig`` and ``SensingConfig``: actuator delay (s), lag (s), top speed
(mm/s), gain spread, dissipation (mm, 1/s) or its preset name, ball mass (g), friction, skin kernel
(``skin_interpolation``, ``skin_transition_px``), fidelity (``physics_hz``, ``skin_vertices_per_pixel``);
camera latency (s), position noise (pixel) and sample rate (Hz). What the device reports to the host
(rows, cols, max height, control period) comes from the emulator's own settings and may not appear
here; nor may ``randomization`` (one display has one physics) or ``sensing.velocity_filter`` (the
host's tracker estimates velocities from the frames). A bad file raises ``PhysicsError`` (a
ValueError) naming the file, the field and what is accepted.

The model stays inside the emulator: nothing it reports (device info, status replies, the status
endpoint, the stdout line of ``shapeball emulate``) or writes for the host (``host_config``) carries it.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ...config import SensingConfig, SimConfig, display_config, from_dict

DEVICE_FIELDS = ("rows", "cols", "max_height_mm", "control_period_s")
SECTIONS = ("display", "sensing")
MAX_FILE_BYTES = 1 << 16


class PhysicsError(ValueError):
    """A physics file the emulator cannot use (the message says what to fix)."""


@dataclass(frozen=True)
class HiddenPhysics:
    """The checked model: ``display`` overrides of ``SimConfig`` fields (applied under the emulator's
    preset and device settings), and the camera's ``SensingConfig``."""

    display: dict[str, Any] = field(default_factory=dict)
    sensing: SensingConfig = field(default_factory=SensingConfig)
    where: str = "physics"  # the file it came from (for messages)

    def sim_config(self, preset: str, tick_s: float, **device) -> SimConfig:
        """The emulator's simulator: fidelity ``preset``, one ``tick_s`` (s) per camera frame, the
        ``device`` settings (rows, cols, max_height_mm), this model's display fields over them."""
        try:
            config = display_config(preset, **device, control_period_s=tick_s, **self.display)
        except (ValueError, TypeError) as e:
            raise PhysicsError(f"{self.where}: {e}") from None
        if self.sensing.enabled and not _divides(self.sensing.camera_hz, config.physics_hz):
            raise PhysicsError(
                f"{self.where}: sensing.camera_hz ({self.sensing.camera_hz:g} Hz) must divide the physics rate "
                f"({config.physics_hz:g} Hz); e.g. 260 Hz at 2080 Hz"
            )
        return config


def load_physics(source: str | Path | Mapping | None) -> HiddenPhysics:
    """The hidden model of a JSON file path or a dict (None: the simulator's default physics)."""
    if source is None:
        return HiddenPhysics()
    where = "physics"
    if isinstance(source, (str, Path)):
        where = str(source)
        try:
            path = Path(source)
            if path.stat().st_size > MAX_FILE_BYTES:
                raise PhysicsError(
                    f"{where}: larger than {MAX_FILE_BYTES} bytes; a physics file is a small JSON object"
                )
            source = json.loads(path.read_text())
        except OSError as e:
            raise PhysicsError(f"{where}: cannot read it ({e.strerror or e})") from None
        except (UnicodeDecodeError, json.JSONDecodeError) as e:
            raise PhysicsError(f"{where}: not valid JSON ({e})") from None
    if not isinstance(source, Mapping):
        raise PhysicsError(
            f'{where}: must be a JSON object {{"display": {{...}}, "sensing": {{...}}}}, got {type(source).__name__}'
        )
    unknown = sorted(set(source) - set(SECTIONS))
    if unknown:
        raise PhysicsError(f"{where}: unknown section(s) {unknown}; a physics file holds only {list(SECTIONS)}")
    display, sensing = source.get("display") or {}, source.get("sensing") or {}
    for name, section in (("display", display), ("sensing", sensing)):
        if not isinstance(section, Mapping):
            raise PhysicsError(f"{where}: {name} must be a JSON object, got {type(section).__name__}")
    device = sorted(set(display) & set(DEVICE_FIELDS))
    if device:
        raise PhysicsError(
            f"{where}: display.{device[0]} is what the device reports to the host; set it with the emulator's "
            "own options (the physics file holds only what the host is not told)"
        )
    if "randomization" in display:
        raise PhysicsError(f"{where}: display.randomization: an emulated display has one physics; give fixed values")
    if sensing.get("velocity_filter"):
        raise PhysicsError(
            f"{where}: sensing.velocity_filter is the host's velocity estimate (its tracker filters the frames); "
            "a camera delivers positions only: leave it out"
        )
    try:
        sensed = from_dict(SensingConfig, dict(sensing))
    except (ValueError, TypeError) as e:
        raise PhysicsError(f"{where}: {e}") from None
    return HiddenPhysics(dict(display), sensed, where)


def _divides(rate_hz: float, physics_hz: float) -> bool:
    ratio = physics_hz / rate_hz
    return abs(ratio - round(ratio)) < 1e-6 and round(ratio) >= 1
