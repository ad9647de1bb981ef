"""Which device adapter drives the actuators: the hardware config's ``link`` section.

``{"kind": "v1"}`` (default): this project's protocol v1 (``actuator_link.SerialActuatorLink``),
configured by the ``serial`` section. ``{"kind": "ascii", "port": ..., ...}``: the line-based
example adapter (``ascii_link.AsciiActuatorLink``). ``{"kind": "mypkg.mylink:MyLink", ...}``: a
lab's own adapter, imported from a module on the Python path. Every key but ``kind`` is passed to the
adapter as a keyword argument after the display's ``DisplayConfig``:
``MyLink(display_config, **options)``; the class implements ``adapter.ActuatorLink``.
Whatever the adapter, the host's safety layer (``actuator_session``) sits above it.

**A ``module:Class`` kind runs code.** Loading the config imports that module (running whatever
it runs on import) and constructs the class: use only hardware configs you trust, as you would a
Python script. What the name points to is checked before anything is called: it must be a class
with the adapter's methods (``open``, ``send_heights``, ``heartbeat``, ``close``); a function such
as ``os:system`` is refused.
"""

from __future__ import annotations

import importlib
import inspect
import re
from collections.abc import Mapping
from typing import Any

from ..config import DisplayConfig
from .actuator_link import SerialActuatorLink

BUILTIN = {"ascii": "shapeball_env.hardware.ascii_link:AsciiActuatorLink"}
_DOTTED = re.compile(r"^[A-Za-z_][\w.]*:[A-Za-z_]\w*$")


def check_link_config(link: Mapping[str, Any]) -> None:
    """ValueError (naming the field) unless ``link`` is ``{"kind": v1 | ascii | "module:Class", ...}``."""
    if not isinstance(link, Mapping) or not isinstance(link.get("kind"), str):
        raise ValueError(
            f'link must be an object with a \'kind\' ("v1", "ascii" or "module.path:ClassName"), got {link!r}'
        )
    kind = link["kind"]
    if kind == "v1" and set(link) != {"kind"}:
        raise ValueError(
            f"link of kind 'v1' takes no options ({sorted(set(link) - {'kind'})}): "
            "protocol v1 is configured by the 'serial' section"
        )
    if kind != "v1" and kind not in BUILTIN and not _DOTTED.match(kind):
        raise ValueError(
            f"link.kind must be 'v1', {', '.join(repr(k) for k in BUILTIN)} or a dotted import path "
            f"'module.path:ClassName', got {kind!r}"
        )


def resolve(kind: str):
    """The adapter class named by ``kind`` (a builtin name or 'module.path:ClassName')."""
    path = BUILTIN.get(kind, kind)
    module_name, _, name = path.partition(":")
    try:
        module = importlib.import_module(module_name)
    except ImportError as e:
        if getattr(e, "name", None) in ("cv2", "serial"):
            raise
        raise ValueError(
            f"link.kind {kind!r}: cannot import {module_name} ({e}); put the adapter's folder on "
            "PYTHONPATH or install its package"
        ) from e
    try:
        found = getattr(module, name)
    except AttributeError:
        raise ValueError(f"link.kind {kind!r}: {module_name} has no {name}") from None
    check_adapter(kind, found)
    return found


ADAPTER_METHODS = ("open", "send_heights", "heartbeat", "close")
"""What a class must define to be taken as an ``adapter.ActuatorLink``."""


def check_adapter(kind: str, found) -> None:
    """ValueError unless ``found`` is a class with the adapter's methods; nothing of it is called."""
    if not issubclass(type(found), type):  # a class (not an object merely claiming to be one)
        raise ValueError(
            f"link.kind {kind!r} is {type(found).__name__} {found!r}, not an adapter class: a 'module:Class' "
            "link kind runs code from that module, so it must name a class implementing "
            "shapeball_env.hardware.adapter.ActuatorLink"
        )
    missing = [m for m in ADAPTER_METHODS if not callable(inspect.getattr_static(found, m, None))]
    if missing:
        raise ValueError(
            f"link.kind {kind!r}: {found.__qualname__} lacks the adapter method(s) {', '.join(missing)}; a "
            "'module:Class' link kind runs code from that module, so it must name a class implementing "
            "shapeball_env.hardware.adapter.ActuatorLink"
        )


def make_link(link: Mapping[str, Any], serial, display: DisplayConfig):
    """The ``ActuatorLink`` of the ``link`` section (``serial``: the ``SerialConfig`` for kind 'v1')."""
    check_link_config(link)
    if link["kind"] == "v1":
        return SerialActuatorLink(serial)
    cls = resolve(link["kind"])
    options = {k: v for k, v in link.items() if k != "kind"}
    try:
        inspect.signature(cls).bind(display, **options)
    except TypeError as e:
        raise ValueError(
            f"link.kind {link['kind']!r}: bad options ({e}); {cls.__name__} takes {inspect.signature(cls)}"
        ) from e
    return cls(display, **options)
