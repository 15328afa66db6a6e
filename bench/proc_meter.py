"""Shared by the benchmarks: per-process CPU and run-queue readings from /proc (not a benchmark)."""

from __future__ import annotations

import os
import time
from pathlib import Path

__all__ = ["Meter"]


class Meter:
    """CPU time (utime + stime of /proc/PID/stat) and run-queue wait (runnable, no CPU free:
    schedstat of each thread) of one process, from a first reading to the latest one."""

    def __init__(self, pid: int) -> None:
        self.pid = pid
        self.first: tuple[float, float, dict[str, float]] | None = None
        self.last = (0.0, 0.0)
        self.waits: dict[str, float] = {}

    def read(self, start: bool = True) -> None:
        """Take a reading (the first one once ``start`` is set); skip it if the process is gone."""
        try:
            with open(f"/proc/{self.pid}/stat") as fh:
                f = fh.read().rsplit(")", 1)[1].split()
            waits = {
                s.parent.name: int(s.read_text().split()[1]) / 1e9
                for s in Path(f"/proc/{self.pid}/task").glob("*/schedstat")
            }
        except (OSError, IndexError, ValueError):
            return
        now, cpu = time.monotonic(), (int(f[11]) + int(f[12])) / os.sysconf("SC_CLK_TCK")
        self.last = (now, cpu)
        self.waits.update(waits)  # threads that have ended keep their last value
        if start and self.first is None:
            self.first, self.waits = (now, cpu, waits), dict(waits)

    def shares(self) -> tuple[float, float] | None:
        """Return (CPU %, run-queue wait %) of one core over the window (None if empty)."""
        if self.first is None or self.last[0] <= self.first[0]:
            return None
        t0, c0, w0 = self.first
        span = self.last[0] - t0
        wait = sum(w - w0.get(tid, 0.0) for tid, w in self.waits.items())
        return 100.0 * (self.last[1] - c0) / span, 100.0 * wait / span
