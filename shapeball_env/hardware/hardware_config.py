"""The hardware config file (JSON): actuator link, serial port, camera, lens, calibration, colours,
safety, reset.

``load_hardware_config(path | dict)`` builds a ``HardwareConfig``; a missing or unreadable file,
invalid JSON, an unknown key or a value of the wrong type raises ``ConfigError`` (a ValueError)
naming the file and the field. ``display`` holds ``DisplayConfig`` fields of the physical display (rows,
cols, pitch_mm, max_height_mm, control_period_s, ball_diameter_mm, skin_interpolation, skin_transition_px,
skin_dome_fraction, skin_membrane_length_px);
the device's HELLO reply is checked against them. A simulator's setting there (``SimConfig``'s
physics_hz, actuator model, ...) is refused: the device has its own dynamics and its slew limit is
``safety``'s. ``colours`` maps a ball colour name (``config.BALL_COLOURS``) to HSV boxes
``[[[h, s, v], [h, s, v]], ...]`` (OpenCV scale); a colour without an entry uses
``tracker.default_range``. ``link`` picks the device adapter (``link_adapters``): ``{"kind": "v1"}``
(the default, protocol v1 configured by ``serial``), ``{"kind": "ascii", "port": ..., ...}`` or a
lab's own ``{"kind": "mypkg.mylink:MyLink", ...}``; its other keys are the adapter's options. A
``module:Class`` kind imports that module and runs its code when the display is opened: a hardware
config is code, use only ones you trust (the class is checked to be an adapter before it is called).
``tracking`` picks the ball tracker (``ball_sources``) the same way: ``{"kind": "opencv"}`` (the
default: ``camera``, ``calibration`` and ``colours`` configure it), ``{"kind": "udp-json", "port":
...}`` (a motion-capture system's datagrams) or a lab's own ``{"kind": "mypkg.mocap:MyTracker",
...}``. Units in field names.
"""

from __future__ import annotations

import dataclasses
import json
import types
import typing
from collections.abc import Mapping
from dataclasses import dataclass, field
from numbers import Integral, Real
from pathlib import Path
from typing import Any

import numpy as np

from ..config import SIMULATOR_FIELDS, DisplayConfig, from_dict
from .ball_sources import check_tracking_config
from .link_adapters import check_link_config


@dataclass(frozen=True)
class SerialConfig:
    """port: device path or pyserial URL. Timeouts and reconnection: see ``serial_link``."""

    port: str = ""
    baudrate: int = 1_000_000
    write_timeout_s: float = 0.05
    reply_timeout_s: float = 0.1
    retries: int = 2
    reconnect_attempts: int = 2
    reconnect_delay_s: float = 0.2


@dataclass(frozen=True)
class CameraConfig:
    """source: index, device path, video file or stream URL. Requested width/height/fps (None: the
    driver's); max_frame_age_s: a newer frame must exist by then; camera_matrix (3x3) and
    dist_coeffs (OpenCV order k1 k2 p1 p2 [k3 ...]) for undistortion (None: no lens model), estimated
    at lens_image_size [width, height] (pixel; ``shapeball calibrate --intrinsics``): frames of
    another size are refused, since the matrix scales with the image."""

    source: Any = 0
    width: int | None = None
    height: int | None = None
    fps: float | None = None
    fourcc: str | None = "MJPG"
    max_frame_age_s: float = 0.25
    open_timeout_s: float = 5.0
    read_timeout_s: float = 1.0
    camera_matrix: list | None = None
    dist_coeffs: list | None = None
    lens_image_size: list | None = None

    def __post_init__(self):
        if (self.camera_matrix is None) != (self.dist_coeffs is None):
            raise ValueError("camera.camera_matrix and camera.dist_coeffs go together: give both or neither")
        if self.camera_matrix is not None and np.shape(self.camera_matrix) != (3, 3):
            raise ValueError(f"camera.camera_matrix must be 3x3, got shape {np.shape(self.camera_matrix)}")
        if self.dist_coeffs is not None and len(self.dist_coeffs) not in (4, 5, 8, 12, 14):
            raise ValueError(
                f"camera.dist_coeffs must have 4, 5, 8, 12 or 14 entries (OpenCV), got {len(self.dist_coeffs)}"
            )
        if self.lens_image_size is not None and (len(self.lens_image_size) != 2 or min(self.lens_image_size) < 1):
            raise ValueError(f"camera.lens_image_size must be [width, height] in pixels, got {self.lens_image_size}")


@dataclass(frozen=True)
class CalibrationConfig:
    """homography: 3x3 undistorted image pixel -> surface pixel (``shapeball calibrate``).
    camera_xy_px / camera_height_mm: the camera's optical centre over the surface (pixel) and above
    the flat skin (mm) for parallax correction (None: uncorrected). ball_area_px: a ball's area in
    image pixels; area_tolerance: accepted relative deviation of a blob's area."""

    homography: list = field(default_factory=lambda: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    camera_xy_px: list | None = None
    camera_height_mm: float | None = None
    ball_area_px: float = 300.0
    area_tolerance: float = 0.5


@dataclass(frozen=True)
class SafetyConfig:
    """max_slew_mm: largest change of an actuator's command per control period (the device's own
    limit is used when lower); heartbeat_s: idle time after which the host sends a heartbeat
    (None: a quarter of the device's watchdog period)."""

    max_slew_mm: float = 6.0
    heartbeat_s: float | None = None


@dataclass(frozen=True)
class ResetConfig:
    """mode: "apf" drives each controlled ball to its start with the APF, "wait" waits for a person
    to place them, "none" starts wherever they are. A ball counts as placed within tolerance_px of
    its start at below max_speed_px_s; timeout_s bounds the whole reset."""

    mode: str = "apf"
    tolerance_px: float = 0.5
    max_speed_px_s: float = 1.0
    timeout_s: float = 20.0

    def __post_init__(self):
        if self.mode not in ("apf", "wait", "none"):
            raise ValueError(f"reset.mode must be 'apf', 'wait' or 'none', got {self.mode!r}")


@dataclass(frozen=True)
class HardwareConfig:
    """ball_missing_timeout_s: a ball unseen this long truncates the episode. late_tolerance_s: a
    control period ending later than this past its deadline counts as a deadline miss.
    lockstep_frames: for the emulator's lock-step mode only (tests): its camera publishes this many
    frames per received command, and the host waits for them before reading the balls (0: a
    free-running camera, the newest frame is read). link / tracking: the device adapter and the
    ball tracker (module docstring)."""

    link: dict = field(default_factory=lambda: {"kind": "v1"})
    tracking: dict = field(default_factory=lambda: {"kind": "opencv"})
    serial: SerialConfig = field(default_factory=SerialConfig)
    camera: CameraConfig = field(default_factory=CameraConfig)
    calibration: CalibrationConfig = field(default_factory=CalibrationConfig)
    colours: dict = field(default_factory=dict)
    safety: SafetyConfig = field(default_factory=SafetyConfig)
    reset: ResetConfig = field(default_factory=ResetConfig)
    display: dict = field(default_factory=dict)
    ball_missing_timeout_s: float = 0.5
    late_tolerance_s: float = 0.005
    lockstep_frames: int = 0

    def __post_init__(self):
        check_link_config(self.link)
        check_tracking_config(self.tracking)
        if self.lockstep_frames < 0:
            raise ValueError(f"lockstep_frames must be >= 0, got {self.lockstep_frames}")
        for name, cls in (
            ("serial", SerialConfig),
            ("camera", CameraConfig),
            ("calibration", CalibrationConfig),
            ("safety", SafetyConfig),
            ("reset", ResetConfig),
        ):
            value = getattr(self, name)
            if not isinstance(value, cls):
                object.__setattr__(self, name, from_dict(cls, value))
        self.display_config()

    def display_config(self) -> DisplayConfig:
        """The physical display's DisplayConfig from ``display`` (ValueError naming a simulator setting there)."""
        sim_only = sorted(SIMULATOR_FIELDS.intersection(self.display))
        if sim_only:
            what, it = ("is a simulator setting", "it") if len(sim_only) == 1 else ("are simulator settings", "them")
            raise ValueError(
                f"{', '.join('display.' + n for n in sim_only)} {what} (SimConfig), not the physical display's: "
                f"remove {it} from the hardware config (the device has its own dynamics; its slew limit is "
                "safety.max_slew_mm)"
            )
        return from_dict(DisplayConfig, self.display)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


class ConfigError(ValueError):
    """The hardware config is missing or malformed (the message names the file and the field)."""


_JSON_TYPES = {int: (Integral,), float: (Real,), str: (str,), bool: (bool,), list: (list,), dict: (dict,)}


def _check_types(cls, values: Mapping, where: str) -> None:
    """Each value in ``values`` has its field's type (int, float, str, bool, list, dict, or ``X | None``)."""
    hints = typing.get_type_hints(cls)
    for name, value in values.items():
        hint = hints.get(name)
        if name not in hints or dataclasses.is_dataclass(hint):
            continue
        options = typing.get_args(hint) if typing.get_origin(hint) in (typing.Union, types.UnionType) else (hint,)
        if value is None and type(None) in options:
            continue
        options = tuple(o for o in options if o is not type(None))
        allowed = tuple(t for o in options for t in _JSON_TYPES.get(typing.get_origin(o) or o, (object,)))
        if not isinstance(value, allowed) or (isinstance(value, bool) and bool not in allowed):
            names = " or ".join(getattr(o, "__name__", str(o)) for o in options)
            raise ConfigError(f"{where}{name} must be {names}, got {value!r}")


def _from_mapping(values, where: str) -> HardwareConfig:
    if not isinstance(values, Mapping):
        raise ConfigError(f"{where}the config must be a JSON object, got {type(values).__name__}")
    _check_types(HardwareConfig, values, where)
    for name, cls in typing.get_type_hints(HardwareConfig).items():
        section = values.get(name)
        if not dataclasses.is_dataclass(cls) or section is None:
            continue
        if not isinstance(section, Mapping):
            raise ConfigError(f"{where}{name} must be a JSON object, got {section!r}")
        _check_types(cls, section, f"{where}{name}.")
    try:
        return from_dict(HardwareConfig, values)
    except (ValueError, TypeError) as e:
        raise ConfigError(f"{where}{e}") from e


def load_hardware_config(source: str | Path | Mapping | HardwareConfig) -> HardwareConfig:
    """From a JSON file path, a dict, or a HardwareConfig; ``ConfigError`` says what is wrong where."""
    if isinstance(source, HardwareConfig):
        return source
    if not isinstance(source, (str, Path)):
        return _from_mapping(source, "")
    try:
        text = Path(source).read_text()
    except FileNotFoundError:
        raise ConfigError(
            f"hardware config {source} not found (write one with shapeball calibrate or "
            "shapeball emulate --write-config)"
        ) from None
    except OSError as e:
        raise ConfigError(f"cannot read hardware config {source}: {e.strerror or e}") from None
    try:
        values = json.loads(text)
    except json.JSONDecodeError as e:
        raise ConfigError(
            f"hardware config {source} is not valid JSON (line {e.lineno} column {e.colno}: {e.msg})"
        ) from None
    return _from_mapping(values, f"hardware config {source}: ")


def save_hardware_config(config: HardwareConfig, path: str | Path) -> None:
    Path(path).write_text(json.dumps(config.to_dict(), indent=2) + "\n")
