"""Starting and stopping child processes: the one way ham_rc does it (launcher, benches, tests).

A child starts in its own session, so its own process group, with stdin from /dev/null; on Linux
it is killed if the launching process dies (``PR_SET_PDEATHSIG``), so that nothing outlives a
launcher that was killed. :func:`stop_process_group` sends SIGINT to the whole group and SIGKILL
to what is left after a grace period, and returns the leader's exit status.
"""

from __future__ import annotations

import ctypes
import os
import signal
import subprocess
import sys
import time
from collections.abc import Sequence
from contextlib import suppress
from pathlib import Path
from typing import Any

__all__ = ["group_alive", "start_process", "stop_process_group"]

_PR_SET_PDEATHSIG = 1
_prctl = ctypes.CDLL(None, use_errno=True).prctl if sys.platform.startswith("linux") else None


def _die_with_parent() -> None:  # pragma: no cover - runs in the child between fork and exec
    if _prctl is not None:
        _prctl(_PR_SET_PDEATHSIG, signal.SIGKILL)
    # A launcher started in the background (a shell without job control) ignores SIGINT, and
    # its children would inherit that; they are stopped by SIGINT (stop_process_group), and
    # Python installs its Ctrl-C handler only where SIGINT is not ignored at start.
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def start_process(cmd: Sequence[str], env: dict[str, str], **kwargs: Any) -> subprocess.Popen:
    """Popen ``cmd`` in a new session (its own process group), stdin from /dev/null."""
    kwargs.setdefault("stdin", subprocess.DEVNULL)
    return subprocess.Popen(
        list(cmd),
        env=env,
        start_new_session=True,
        # PR_SET_PDEATHSIG can only be set in the child; _die_with_parent also restores SIGINT.
        preexec_fn=_die_with_parent,  # noqa: PLW1509
        **kwargs,
    )


def group_alive(pgid: int) -> bool:
    """Whether any non-zombie process is in process group ``pgid`` (reads /proc)."""
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rpartition(")")[2].split()
        except OSError:  # exited meanwhile
            continue
        if fields[0] != "Z" and int(fields[2]) == pgid:  # state, ppid, pgrp
            return True
    return False


def stop_process_group(proc: subprocess.Popen, grace: float = 10.0) -> int:
    """SIGINT the process group led by ``proc``; SIGKILL what is left after ``grace`` s.

    Returns the leader's exit code.
    """
    pgid = proc.pid  # start_new_session made the child its group leader
    for sig in (signal.SIGINT, signal.SIGKILL):
        with suppress(ProcessLookupError):
            os.killpg(pgid, sig)
        deadline = time.monotonic() + grace
        while group_alive(pgid) and time.monotonic() < deadline:
            if proc.poll() is not None and not group_alive(pgid):
                break
            time.sleep(0.05)
        if not group_alive(pgid):
            break
    return proc.wait()
