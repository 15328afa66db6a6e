"""ROS domain IDs that no other run on this machine holds at the same time.

A domain is held by an exclusive ``flock`` on ``$TMPDIR/ham_rc-ros-domains/<id>.lock`` for as
long as the holding process lives; the kernel drops the lock when it exits, however it exits,
so a killed run never leaks a domain. Two concurrent test runs (or a test run and a benchmark)
therefore never share a domain, whatever their pids are. IDs come from 1..101, the range the
ROS 2 docs recommend on Linux (higher IDs can collide with ephemeral ports).
"""

from __future__ import annotations

import fcntl
import os
import tempfile
from pathlib import Path

__all__ = ["reserve_domains"]

_FIRST, _LAST = 1, 101
_HELD: dict[int, int] = {}  # domain -> open file descriptor holding its lock


def _lock_dir() -> Path:
    path = Path(tempfile.gettempdir()) / "ham_rc-ros-domains"
    path.mkdir(mode=0o777, exist_ok=True)
    return path


def reserve_domains(count: int = 1) -> list[int]:
    """Reserve ``count`` free domain IDs for the rest of this process's life."""
    found: list[int] = []
    start = _FIRST + os.getpid() % (_LAST - _FIRST + 1)  # spread the search start
    span = _LAST - _FIRST + 1
    for k in range(span):
        domain = _FIRST + (start - _FIRST + k) % span
        if domain in _HELD:
            continue
        fd = os.open(_lock_dir() / f"{domain}.lock", os.O_CREAT | os.O_RDWR, 0o666)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            continue
        _HELD[domain] = fd
        found.append(domain)
        if len(found) == count:
            return found
    raise RuntimeError(f"no free ROS domain in {_FIRST}..{_LAST} (locks in {_lock_dir()})")
