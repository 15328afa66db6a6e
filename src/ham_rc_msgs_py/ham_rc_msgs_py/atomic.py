"""Saving a file so that a crash leaves either the old content or the new, never a mix.

Every file ham_rc writes that a crash could catch half-written (checkpoints, ``periods.csv``,
``summary.json``) goes through :func:`atomic_write`: the bytes go to a temporary file in the
same directory, are flushed and fsync'ed, then renamed over the target (``os.replace`` is atomic
on POSIX), and the directory is fsync'ed so the rename itself survives a power cut.
"""

from __future__ import annotations

import os
import tempfile
from contextlib import suppress
from pathlib import Path

__all__ = ["atomic_write", "atomic_write_text"]

_UMASK = os.umask(0)  # read once, at import (single-threaded then): mkstemp makes files 0600
os.umask(_UMASK)


def atomic_write(path: str | Path, data: bytes) -> None:
    """Replace ``path`` by ``data`` atomically (see the module docstring); OSError passes."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        os.fchmod(fd, 0o666 & ~_UMASK)  # as open() would have made it
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        with suppress(OSError):
            os.unlink(tmp)
        raise
    with suppress(OSError):  # not every file system lets a directory be opened
        dfd = os.open(path.parent, os.O_RDONLY)
        try:
            os.fsync(dfd)
        finally:
            os.close(dfd)


def atomic_write_text(path: str | Path, text: str) -> None:
    """:func:`atomic_write` of ``text`` in UTF-8."""
    atomic_write(path, text.encode())
