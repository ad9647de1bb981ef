"""The ``shapeball`` command. Each subcommand lives in its own module and adds its own parser.

A subcommand module exposes ``add_parser(subparsers)``, which registers a parser whose ``func``
default takes the parsed args and returns an exit code. Other packages add theirs as entry points of
group ``shapeball.commands`` (``plugins.COMMANDS``; ``agents`` provides ``train``). A plugin command
that cannot be loaded or added (a missing attribute, a raising ``add_parser``, a built-in's name) is
left out with one line on stderr naming its entry point; the other commands work as before.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from .plugins import COMMANDS

SUBCOMMANDS = {
    "demo": "shapeball_env.demo",
    "evaluate": "shapeball_env.evaluation.cli",
    "run": "shapeball_env.hardware.cli_run",
    "emulate": "shapeball_env.hardware.cli_emulate",
    "calibrate": "shapeball_env.hardware.cli_calibrate",
    "sysid": "shapeball_env.sysid.cli",
}


class OneLineErrors(argparse.ArgumentParser):
    """An argument parser whose errors are one line on stderr (no usage block) and exit status 2;
    every subcommand's parser is one too (argparse makes subparsers of the parent's class)."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    parser = OneLineErrors(prog="shapeball", description="Balls on soft shape displays: simulation, control, hardware.")
    sub = parser.add_subparsers(dest="command", required=True)
    for name, module in SUBCOMMANDS.items():
        _add(sub, name, lambda m=module: importlib.import_module(m).add_parser)
    for name in _plugin_names():
        if name in SUBCOMMANDS:
            _skip(name, f"{name!r} is a built-in command")
            continue
        before = (set(sub.choices), len(sub._choices_actions))
        try:
            _add(sub, name, lambda n=name: COMMANDS.factory(n))
        except (Exception, SystemExit) as e:  # a broken plugin must not take the other commands down
            for added in set(sub.choices) - before[0]:
                del sub.choices[added]
            del sub._choices_actions[before[1] :]
            _skip(name, f"{type(e).__name__}: {e}")
    return parser


def _add(sub, name: str, adder) -> None:
    """Add the subcommand ``adder()`` registers, or a stub that says which extra it needs."""
    try:
        adder()(sub)
    except ImportError as e:
        cause = e.__cause__ if isinstance(e.__cause__, ImportError) else e
        missing = cause.name or name
        p = sub.add_parser(name, help=f"(unavailable: {missing} is not installed)")
        p.set_defaults(func=lambda args, _m=missing, _n=name: _unavailable(_n, _m))


def _plugin_names() -> list[str]:
    try:
        return COMMANDS.names()
    except Exception as e:  # unreadable package metadata
        print(f"shapeball: skipped the plugin commands ({type(e).__name__}: {e})".replace("\n", " "), file=sys.stderr)
        return []


def _skip(name: str, why: str) -> None:
    """One line on stderr: the plugin command ``name`` is left out, naming its entry point."""
    try:
        where = COMMANDS.describe(name)
    except Exception:
        where = f"entry point {name!r} of {COMMANDS.group!r}"
    print(f"shapeball: skipped the plugin command {where}: {why}".replace("\n", " "), file=sys.stderr)


def _unavailable(name: str, missing: str) -> int:
    print(
        f"shapeball {name}: needs {missing!r}; install the matching extra (pip install -e '.[rl]' or '.[hardware]')",
        file=sys.stderr,
    )
    return 2


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if not hasattr(args, "func"):
        print(f"shapeball {args.command}: this command's parser sets no func default (a plugin's bug)", file=sys.stderr)
        return 2
    return int(args.func(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
