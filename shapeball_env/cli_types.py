"""argparse ``type=`` validators for the ``shapeball`` commands: a bad value is argparse's one-line
``error: argument --x: ...`` and exit status 2, before the command does anything.

``number(low, high, low_open=..., integer=...)`` parses a finite number (``nan`` and ``inf`` refused)
in the range ``config.check_number`` checks; ``PORT`` is a TCP port (0: any free port)."""

from __future__ import annotations

import argparse
from collections.abc import Callable

from .config import check_number


def number(
    low: float | None = None, high: float | None = None, *, low_open: bool = False, integer: bool = False
) -> Callable[[str], float | int]:
    """An argparse type: the text as a finite float (an int if ``integer``) in [low, high]
    (``(low, high]`` if ``low_open``)."""
    kind = "an integer" if integer else "a number"

    def parse(text: str) -> float | int:
        try:
            value = int(text) if integer else float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be {kind}, got {text!r}") from None
        try:
            return check_number("the value", value, low, high, low_open=low_open, integer=integer)
        except (ValueError, TypeError) as e:
            raise argparse.ArgumentTypeError(str(e).removeprefix("the value ")) from None

    parse.__name__ = "integer" if integer else "number"  # argparse names the type in its messages
    return parse


POSITIVE_INT = number(1, integer=True)
NONNEGATIVE_INT = number(0, integer=True)
PORT = number(0, 65535, integer=True)
FINITE = number()
POSITIVE = number(0, low_open=True)
NONNEGATIVE = number(0)
