"""What other packages provide to shapeball_env by name: policies, batched policies, hardware reset
drivers and the loader of training runs.

shapeball_env imports neither ``baselines`` nor ``agents``; they (or any package) declare their
providers as Python entry points in their ``pyproject.toml``, e.g.::

    [project.entry-points."shapeball.policies"]
    apf = "baselines.apf.plugin:policy"

(``pip install -e .`` registers them), or at run time with ``POLICIES.register("mine", factory)``
(``register_policy`` and ``policy_factory`` are ``POLICIES.register`` and ``POLICIES.factory``).

Names are case-sensitive and unique: registering a name that an entry point or an earlier
registration already provides raises unless ``replace=True`` is passed (then the registration
wins), a built-in name (``"random"``, ``"zero"`` for policies) cannot be registered, and a name that
two installed packages both provide as entry points is an error naming both (uninstall one, or
choose at run time with ``register(name, factory, replace=True)``). Each registry, its entry-point
group and the factories it holds:

====================  ==============================  ===================================================
registry              group                           factory
====================  ==============================  ===================================================
``POLICIES``          ``shapeball.policies``          ``factory(env, arg: str | None, **kwargs)`` ->
                                                      policy with SB3's ``predict``; ``arg`` is what
                                                      follows ``name:`` in a spec (``"apf:table2"``)
``BATCHED_POLICIES``  ``shapeball.batched_policies``  ``factory(vector_env)`` -> policy whose ``predict``
                                                      takes every world's observation at once
``RESET_DRIVERS``     ``shapeball.reset_drivers``     ``factory(display_config)`` -> a
                                                      ``hardware.reset_strategies.ResetDriver``
``RUN_LOADERS``       ``shapeball.run_loaders``       ``loader(path, env, allow_list=None)`` -> policy
                                                      for a training run (a folder with
                                                      ``RUN_CONFIG_FILE``, or a model zip in one)
``COMMANDS``          ``shapeball.commands``          ``add_parser(subparsers)``: a ``shapeball``
                                                      subcommand (``cli``)
====================  ==============================  ===================================================
"""

from __future__ import annotations

from collections.abc import Callable
from importlib.metadata import EntryPoint, entry_points

RUN_CONFIG_FILE = "config.yml"
"""The file that marks a training run's folder (``shapeball train`` writes it beside the model)."""


class Registry:
    """Factories by name: those registered in this process, then the entry points of ``group``
    (imported on first use). ``reserved``: names taken by built-ins, which cannot be registered."""

    def __init__(self, group: str, what: str, reserved: tuple[str, ...] = ()):
        self.group, self.what, self.reserved = group, what, tuple(reserved)
        self._registered: dict[str, Callable] = {}

    def register(self, name: str, factory: Callable, *, replace: bool = False) -> None:
        """Provide ``factory`` under ``name``; ValueError if ``name`` is built in, or already provided
        (by an entry point or an earlier registration) and ``replace`` is False."""
        if not isinstance(name, str) or not name or ":" in name or name != name.strip():
            raise ValueError(
                f"a {self.what} name must be a non-empty string without ':' or spaces around, got {name!r}"
            )
        if not callable(factory):
            raise TypeError(f"the {self.what} {name!r} must be callable, got {type(factory).__name__}")
        if name in self.reserved:
            raise ValueError(f"{name!r} is a built-in {self.what} name; register yours under another name")
        if not replace:
            if name in self._registered:
                raise ValueError(
                    f"the {self.what} {name!r} is already registered ({_describe(self._registered[name])}); "
                    "pass replace=True to replace it"
                )
            found = self._entry_points().get(name)
            if found:
                raise ValueError(
                    f"the {self.what} {name!r} is already provided by {' and '.join(_provider(ep) for ep in found)} "
                    f"(entry point of {self.group!r}); pass replace=True to replace it"
                )
        self._registered[name] = factory

    def names(self) -> list[str]:
        """Every name known now, sorted."""
        return sorted({*self._registered, *self._entry_points()})

    def factory(self, name: str) -> Callable:
        """The factory registered as ``name``; ValueError listing the known names if none is, or
        naming the packages if more than one provides it."""
        if name in self._registered:
            return self._registered[name]
        found = self._entry_points()
        if name not in found:
            raise ValueError(
                f"unknown {self.what} {name!r}; known: {', '.join(self.names()) or 'none'}. A package provides "
                f"one as an entry point of group {self.group!r} (baselines and agents do once shapeball is "
                "installed: pip install -e .), or register one at run time (shapeball_env.plugins)"
            )
        if len(found[name]) > 1:
            raise ValueError(
                f"the {self.what} {name!r} is provided by {' and '.join(_provider(ep) for ep in found[name])} "
                f"(entry points of {self.group!r}); uninstall one, or choose one at run time: "
                f"register({name!r}, factory, replace=True) (shapeball_env.plugins)"
            )
        (ep,) = found[name]
        try:
            return ep.load()
        except ImportError as e:
            raise ImportError(
                f"the {self.what} {name!r} ({ep.value}, entry point of {self.group!r}) cannot be imported: {e}"
            ) from e

    def describe(self, name: str) -> str:
        """Where ``name`` comes from, for messages: its entry point(s) and package(s), or the
        function registered at run time."""
        if name in self._registered:
            return f"{self.what} {name!r} registered at run time ({_describe(self._registered[name])})"
        found = self._entry_points().get(name, [])
        providers = " and ".join(_provider(ep) for ep in found) or "nothing"
        return f"entry point {name!r} of {self.group!r} from {providers}"

    def _entry_points(self) -> dict[str, list[EntryPoint]]:
        """The entry points of ``group`` by name; several under one name only when they point to
        different objects (the same distribution found twice on ``sys.path`` is one)."""
        out: dict[str, list[EntryPoint]] = {}
        for ep in entry_points(group=self.group):
            same = out.setdefault(ep.name, [])
            if all(other.value != ep.value for other in same):
                same.append(ep)
        return out


def _provider(ep: EntryPoint) -> str:
    dist = getattr(ep, "dist", None)
    return f"{dist.name if dist is not None else 'an unknown package'} ({ep.value})"


def _describe(factory: Callable) -> str:
    return f"{getattr(factory, '__module__', '?')}.{getattr(factory, '__qualname__', type(factory).__name__)}"


BUILTIN_POLICIES = ("random", "zero")
"""Policy names ``evaluation.load_policy`` resolves itself (uniform random, flat 0 mm surface)."""

POLICIES = Registry("shapeball.policies", "policy", reserved=BUILTIN_POLICIES)
BATCHED_POLICIES = Registry("shapeball.batched_policies", "batched policy")
RESET_DRIVERS = Registry("shapeball.reset_drivers", "reset driver")
RUN_LOADERS = Registry("shapeball.run_loaders", "run loader")
COMMANDS = Registry("shapeball.commands", "command")

register_policy = POLICIES.register
policy_factory = POLICIES.factory
