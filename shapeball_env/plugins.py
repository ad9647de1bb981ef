"""What other packages provide to shapeball_env by name: policies, batched policies, hardware reset
drivers and the loader of training runs.

shapeball_env imports neither ``baselines`` nor ``agents``; they (or any package) declare their
providers as Python entry points in their ``pyproject.toml``, e.g.::

    [project.entry-points."shapeball.policies"]
    apf = "baselines.apf.plugin:policy"

(``pip install -e .`` registers them), or at run time with ``POLICIES.register("mine", factory)``,
which wins over an entry point of the same name (``register_policy`` and ``policy_factory`` are
``POLICIES.register`` and ``POLICIES.factory``). Each registry, its entry-point group and the
factories it holds:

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
    (imported on first use)."""

    def __init__(self, group: str, what: str):
        self.group, self.what = group, what
        self._registered: dict[str, Callable] = {}

    def register(self, name: str, factory: Callable) -> None:
        """Provide ``factory`` under ``name`` (replacing an entry point of that name)."""
        if not callable(factory):
            raise TypeError(f"the {self.what} {name!r} must be callable, got {type(factory).__name__}")
        self._registered[name] = factory

    def names(self) -> list[str]:
        """Every name known now, sorted."""
        return sorted({*self._registered, *self._entry_points()})

    def factory(self, name: str) -> Callable:
        """The factory registered as ``name``; ValueError listing the known names if none is."""
        if name in self._registered:
            return self._registered[name]
        found = self._entry_points()
        if name not in found:
            raise ValueError(
                f"unknown {self.what} {name!r}; known: {', '.join(self.names()) or 'none'}. A package provides "
                f"one as an entry point of group {self.group!r} (baselines and agents do once shapeball is "
                "installed: pip install -e .), or register one at run time (shapeball_env.plugins)"
            )
        try:
            return found[name].load()
        except ImportError as e:
            raise ImportError(
                f"the {self.what} {name!r} ({found[name].value}, entry point of {self.group!r}) cannot be imported: {e}"
            ) from e

    def _entry_points(self) -> dict[str, EntryPoint]:
        return {ep.name: ep for ep in entry_points(group=self.group)}


POLICIES = Registry("shapeball.policies", "policy")
BATCHED_POLICIES = Registry("shapeball.batched_policies", "batched policy")
RESET_DRIVERS = Registry("shapeball.reset_drivers", "reset driver")
RUN_LOADERS = Registry("shapeball.run_loaders", "run loader")
COMMANDS = Registry("shapeball.commands", "command")

register_policy = POLICIES.register
policy_factory = POLICIES.factory
