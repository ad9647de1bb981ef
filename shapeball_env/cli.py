"""The ``shapeball`` command. Each subcommand lives in its own module and adds its own parser.

A subcommand module exposes ``add_parser(subparsers)``, which registers a parser whose ``func``
default takes the parsed args and returns an exit code. Other packages add theirs as entry points of
group ``shapeball.commands`` (``plugins.COMMANDS``; ``agents`` provides ``train``).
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


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="shapeball", description="Balls on soft shape displays: simulation, control, hardware."
    )
    sub = parser.add_subparsers(dest="command", required=True)
    adders = {name: (lambda m=module: importlib.import_module(m).add_parser) for name, module in SUBCOMMANDS.items()}
    adders.update({name: (lambda n=name: COMMANDS.factory(n)) for name in COMMANDS.names() if name not in adders})
    for name, adder in adders.items():
        try:
            adder()(sub)
        except ImportError as e:
            cause = e.__cause__ if isinstance(e.__cause__, ImportError) else e
            missing = cause.name or name
            p = sub.add_parser(name, help=f"(unavailable: {missing} is not installed)")
            p.set_defaults(func=lambda args, _m=missing, _n=name: _unavailable(_n, _m))
    return parser


def _unavailable(name: str, missing: str) -> int:
    print(
        f"shapeball {name}: needs {missing!r}; install the matching extra (pip install -e '.[rl]' or '.[hardware]')",
        file=sys.stderr,
    )
    return 2


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return int(args.func(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
