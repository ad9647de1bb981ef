"""Files written whole or not at all: the content goes to a temporary file beside the target, is
flushed to disk and renamed over it (``os.replace``), so a reader, an interrupted run or a full disk
leaves the old file or the new one, never a part of one."""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import BinaryIO


def write_atomically(path: str | Path, write: Callable[[BinaryIO], object]) -> Path:
    """``write(f)`` into a temporary binary file beside ``path``, then rename it to ``path``."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


def write_text_atomically(path: str | Path, text: str) -> Path:
    """``text`` (UTF-8) to ``path``, whole or not at all."""
    return write_atomically(path, lambda f: f.write(text.encode("utf-8")))
