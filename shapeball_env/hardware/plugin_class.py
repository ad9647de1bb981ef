"""A lab's own class named in a hardware config as ``"module.path:ClassName"``: imported and checked
before anything of it is called.

Used by ``link_adapters`` (the ``link`` section's device adapter) and ``ball_sources`` (the
``tracking`` section's ball tracker). **Naming a module runs code**: importing it runs whatever it
runs on import, so a hardware config is code (use only ones you trust). What the name points to must
be a class defining the interface's methods; a function such as ``os:system`` is refused before it
is called.
"""

from __future__ import annotations

import importlib
import inspect
import re
from collections.abc import Sequence

DOTTED = re.compile(r"^[A-Za-z_][\w.]*:[A-Za-z_]\w*$")
"""A ``module.path:ClassName`` kind."""


def _article(role: str) -> str:
    return "an" if role[:1] in "aeiou" else "a"


def check_class(field: str, kind: str, found, methods: Sequence[str], role: str, interface: str) -> None:
    """ValueError unless ``found`` is a class defining ``methods``; nothing of it is called.
    ``field``: the config section ("link"); ``role``: what the class is ("adapter"); ``interface``:
    the Protocol it implements, by dotted name (for the message)."""
    why = f"a 'module:Class' {field} kind runs code from that module, so it must name a class implementing {interface}"
    if not issubclass(type(found), type):  # a class (not an object merely claiming to be one)
        raise ValueError(
            f"{field}.kind {kind!r} is {type(found).__name__} {found!r}, not {_article(role)} {role} class: {why}"
        )
    missing = [m for m in methods if not callable(inspect.getattr_static(found, m, None))]
    if missing:
        raise ValueError(
            f"{field}.kind {kind!r}: {found.__qualname__} lacks the {role} method(s) {', '.join(missing)}; {why}"
        )


def load_class(field: str, kind: str, path: str, methods: Sequence[str], role: str, interface: str):
    """The class at ``path`` ('module.path:ClassName', which ``kind`` names), checked by ``check_class``.
    A missing cv2 or pyserial propagates (the hardware extra's message); another import failure is a
    ValueError saying how to fix it."""
    module_name, _, name = path.partition(":")
    try:
        module = importlib.import_module(module_name)
    except ImportError as e:
        if getattr(e, "name", None) in ("cv2", "serial"):
            raise
        raise ValueError(
            f"{field}.kind {kind!r}: cannot import {module_name} ({e}); put the {role}'s folder on "
            "PYTHONPATH or install its package"
        ) from e
    try:
        found = getattr(module, name)
    except AttributeError:
        raise ValueError(f"{field}.kind {kind!r}: {module_name} has no {name}") from None
    check_class(field, kind, found, methods, role, interface)
    return found


def bind_options(field: str, kind: str, cls, *args, **options) -> None:
    """ValueError naming the section unless ``cls(*args, **options)`` matches its signature."""
    try:
        inspect.signature(cls).bind(*args, **options)
    except TypeError as e:
        raise ValueError(
            f"{field}.kind {kind!r}: bad options ({e}); {cls.__name__} takes {inspect.signature(cls)}"
        ) from e
