"""Reading the files a model is loaded from: once, into memory, checked, and loaded from those bytes.

A model zip, a VecNormalize pickle and a run's ``config.yml`` are code (loading them runs what
their author put in them). ``read_checked(path, allow_list)`` opens a file once, refuses anything
that is not a regular file (a FIFO, a device, a symlink to one: they would block or never end) or
that is larger than ``max_bytes``, reads it whole and, when an allow-list is given, checks the
SHA-256 of exactly those bytes. Callers load from the returned bytes (``io.BytesIO`` for SB3's
``load``, ``pickle.loads``, ``yaml.safe_load``), never from the path again, so a file swapped on
disk after the check is not what gets loaded.

An allow-list is a ``sha256sum``-format file (``<hex digest>  <name>`` per line) from a source you
trust; a file is accepted when its digest is listed, whatever its name.
"""

from __future__ import annotations

import hashlib
import os
import stat
from dataclasses import dataclass
from pathlib import Path

MAX_MODEL_BYTES = 2 << 30
"""The largest model file (zip or pickle) read into memory: 2 GiB."""
MAX_TEXT_BYTES = 16 << 20
"""The largest run config or allow-list read: 16 MiB."""

_KINDS = (
    (stat.S_ISDIR, "a directory"),
    (stat.S_ISFIFO, "a FIFO (named pipe)"),
    (stat.S_ISCHR, "a character device"),
    (stat.S_ISBLK, "a block device"),
    (stat.S_ISSOCK, "a socket"),
)


def _kind(mode: int) -> str:
    return next((what for test, what in _KINDS if test(mode)), "not a regular file")


def _refuse_unless_regular(path: Path, st: os.stat_result, max_bytes: int) -> None:
    if not stat.S_ISREG(st.st_mode):
        raise ValueError(f"{path}: is {_kind(st.st_mode)}, not a regular file; give the path of the file itself")
    if st.st_size > max_bytes:
        raise ValueError(
            f"{path}: {st.st_size} bytes is over the {max_bytes} byte bound for this file; "
            "is it the right file? (bound: shapeball_env.model_files)"
        )


def read_regular(path: str | Path, max_bytes: int = MAX_MODEL_BYTES) -> bytes:
    """The whole content of ``path`` (symlinks followed), read through one open file descriptor.

    ValueError when it is not a regular file or holds more than ``max_bytes`` bytes; OSError
    (FileNotFoundError, PermissionError) when it cannot be opened. A path that is not a regular file
    is refused before it is opened (opening a serial port or tape has effects) and again after (by
    the open descriptor, in case the path was swapped in between); the open never blocks."""
    path = Path(path)
    _refuse_unless_regular(path, os.stat(path), max_bytes)
    flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_BINARY", 0)
    fd = os.open(path, flags)
    with os.fdopen(fd, "rb") as f:
        _refuse_unless_regular(path, os.fstat(f.fileno()), max_bytes)
        data = f.read(max_bytes + 1)
    if len(data) > max_bytes:  # grew while being read
        raise ValueError(f"{path}: over the {max_bytes} byte bound for this file (it grew while being read)")
    return data


def sha256_hex(data: bytes) -> str:
    """The SHA-256 of ``data`` as lowercase hex (what ``sha256sum`` prints)."""
    return hashlib.sha256(data).hexdigest()


def sha256_of(path: str | Path) -> str:
    """The SHA-256 of the file at ``path`` (a regular file of at most ``MAX_MODEL_BYTES``)."""
    return sha256_hex(read_regular(path))


@dataclass(frozen=True)
class AllowList:
    """The digests a ``sha256sum``-format file lists (``path``: where it was read, for messages)."""

    path: Path
    digests: frozenset[str]

    @classmethod
    def read(cls, path: str | Path) -> AllowList:
        text = read_regular(path, MAX_TEXT_BYTES).decode("utf-8", errors="replace")
        return cls(Path(path), frozenset(line.split()[0].lower() for line in text.splitlines() if line.strip()))

    def check(self, data: bytes, path: str | Path) -> None:
        """ValueError unless the SHA-256 of ``data`` (the bytes read from ``path``) is listed."""
        digest = sha256_hex(data)
        if digest not in self.digests:
            raise ValueError(
                f"{path}: SHA-256 {digest} is not in the allow-list {self.path}; model files are code, "
                "add it only if you trust where it came from"
            )


def allow_list_of(allow_list: str | Path | AllowList | None) -> AllowList | None:
    """``allow_list`` read (a path) or as given (an ``AllowList`` or None)."""
    return allow_list if allow_list is None or isinstance(allow_list, AllowList) else AllowList.read(allow_list)


def read_checked(
    path: str | Path, allow_list: str | Path | AllowList | None = None, max_bytes: int = MAX_MODEL_BYTES
) -> bytes:
    """``read_regular(path, max_bytes)``, after checking those bytes against ``allow_list`` (None
    checks nothing). Load from the bytes returned, not from ``path``."""
    data = read_regular(path, max_bytes)
    checked = allow_list_of(allow_list)
    if checked is not None:
        checked.check(data, path)
    return data
