"""Which ball tracker feeds the hardware display: the hardware config's ``tracking`` section.

``{"kind": "opencv"}`` (default): the camera and OpenCV colour blobs (``ball_tracking.BallTracking``),
configured by the ``camera``, ``calibration`` and ``colours`` sections. ``{"kind": "udp-json",
"port": ..., ...}``: positions from a motion-capture system as JSON datagrams
(``udp_tracker.UdpJsonTracker``). ``{"kind": "mypkg.mocap:MyTracker", ...}``: a lab's own tracker,
imported from a module on the Python path. Every key but ``kind`` is passed to the class as a
keyword argument after the display's: ``MyTracker(hardware_config, balls, ball_radius_mm, skin_mm,
**options)`` (the ``HardwareConfig``, the ``BallSpec`` of each ball in order, the ball radius mm, a
callable returning the surface heights now, mm); the class implements ``ball_source.BallSource``.

**A ``module:Class`` kind runs code.** Opening the display imports that module (running whatever
it runs on import) and constructs the class: use only hardware configs you trust, as you would a
Python script. What the name points to is checked before anything is called: it must be a class
with the ball source's methods (``read``, ``frame_index``, ``restart``, ``unseen_s``,
``latest_frame``, ``close``); a function such as ``os:system`` is refused.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from ..display import BallSpec
from .ball_source import BALL_SOURCE_METHODS, BallSource
from .plugin_class import DOTTED, bind_options, check_class, load_class

BUILTIN = {
    "opencv": "shapeball_env.hardware.ball_tracking:BallTracking",
    "udp-json": "shapeball_env.hardware.udp_tracker:UdpJsonTracker",
}
NO_OPTIONS = {"opencv": "the OpenCV tracker is configured by the 'camera', 'calibration' and 'colours' sections"}
INTERFACE = "shapeball_env.hardware.ball_source.BallSource"


def check_tracking_config(tracking: Mapping[str, Any]) -> None:
    """ValueError (naming the field) unless ``tracking`` is ``{"kind": opencv | udp-json | "module:Class", ...}``."""
    if not isinstance(tracking, Mapping) or not isinstance(tracking.get("kind"), str):
        raise ValueError(
            f"tracking must be an object with a 'kind' ({', '.join(repr(k) for k in BUILTIN)} or "
            f'"module.path:ClassName"), got {tracking!r}'
        )
    kind = tracking["kind"]
    if kind in NO_OPTIONS and set(tracking) != {"kind"}:
        raise ValueError(
            f"tracking of kind {kind!r} takes no options ({sorted(set(tracking) - {'kind'})}): {NO_OPTIONS[kind]}"
        )
    if kind not in BUILTIN and not DOTTED.match(kind):
        raise ValueError(
            f"tracking.kind must be {' or '.join(repr(k) for k in BUILTIN)} or a dotted import path "
            f"'module.path:ClassName', got {kind!r}"
        )


def resolve(kind: str):
    """The ball-source class named by ``kind`` (a builtin name or 'module.path:ClassName')."""
    return load_class("tracking", kind, BUILTIN.get(kind, kind), BALL_SOURCE_METHODS, "ball source", INTERFACE)


def check_ball_source(kind: str, found) -> None:
    """ValueError unless ``found`` is a class with the ball source's methods; nothing of it is called."""
    check_class("tracking", kind, found, BALL_SOURCE_METHODS, "ball source", INTERFACE)


def ball_source_factory(hw) -> Callable[[Sequence[BallSpec], float, Callable[[], np.ndarray]], BallSource]:
    """``make(balls, ball_radius_mm, skin_mm)`` for ``hw.tracking`` (``hw``: the ``HardwareConfig``):
    the class is imported and checked and its options bound now (ValueError naming the field), so a
    bad tracker is refused before the device is opened; nothing of it is called until ``make``."""
    tracking = hw.tracking
    check_tracking_config(tracking)
    kind = tracking["kind"]
    cls = resolve(kind)
    options = {k: v for k, v in tracking.items() if k != "kind"}
    bind_options("tracking", kind, cls, hw, (), 0.0, None, **options)

    def make(balls: Sequence[BallSpec], ball_radius_mm: float, skin_mm: Callable[[], np.ndarray]) -> BallSource:
        return cls(hw, tuple(balls), ball_radius_mm, skin_mm, **options)

    return make


def make_ball_source(
    hw, balls: Sequence[BallSpec], ball_radius_mm: float, skin_mm: Callable[[], np.ndarray]
) -> BallSource:
    """The ``BallSource`` of ``hw.tracking`` (``hw``: the ``HardwareConfig``), started."""
    return ball_source_factory(hw)(balls, ball_radius_mm, skin_mm)
