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

from collections.abc import Mapping
from typing import Any

from ..config import DisplayConfig
from .actuator_link import SerialActuatorLink
from .plugin_class import DOTTED, bind_options, check_class, load_class

BUILTIN = {"ascii": "shapeball_env.hardware.ascii_link:AsciiActuatorLink"}
INTERFACE = "shapeball_env.hardware.adapter.ActuatorLink"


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
    if kind != "v1" and kind not in BUILTIN and not DOTTED.match(kind):
        raise ValueError(
            f"link.kind must be 'v1', {', '.join(repr(k) for k in BUILTIN)} or a dotted import path "
            f"'module.path:ClassName', got {kind!r}"
        )


def resolve(kind: str):
    """The adapter class named by ``kind`` (a builtin name or 'module.path:ClassName')."""
    return load_class("link", kind, BUILTIN.get(kind, kind), ADAPTER_METHODS, "adapter", INTERFACE)


ADAPTER_METHODS = ("open", "send_heights", "heartbeat", "close")
"""What a class must define to be taken as an ``adapter.ActuatorLink``."""


def check_adapter(kind: str, found) -> None:
    """ValueError unless ``found`` is a class with the adapter's methods; nothing of it is called."""
    check_class("link", kind, found, ADAPTER_METHODS, "adapter", INTERFACE)


def make_link(link: Mapping[str, Any], serial, display: DisplayConfig):
    """The ``ActuatorLink`` of the ``link`` section (``serial``: the ``SerialConfig`` for kind 'v1')."""
    check_link_config(link)
    if link["kind"] == "v1":
        return SerialActuatorLink(serial)
    cls = resolve(link["kind"])
    options = {k: v for k, v in link.items() if k != "kind"}
    bind_options("link", link["kind"], cls, display, **options)
    return cls(display, **options)
