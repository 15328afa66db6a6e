"""Deadline scheduling at a fixed rate against the monotonic clock, and its statistics.

A timer that re-arms itself after each callback drifts (an rclpy 1 kHz timer was measured at
994.8 Hz here). :class:`DeadlineClock` instead waits for absolute deadlines ``start + n/rate``:
a late sample does not shift the ones after it, and no deadline is ever skipped — a sample
that is late is produced late, then the schedule catches up.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

__all__ = ["DeadlineClock", "TimingStats"]


@dataclass(frozen=True)
class TimingStats:
    """Rate and interval statistics of the samples produced so far."""

    samples: int
    mean_rate_hz: float
    p50_ms: float
    p99_ms: float
    max_ms: float
    late: int  # samples produced more than one period after their deadline


class DeadlineClock:
    """Wait for ``start + n / rate`` for n = 1, 2, …; record when each wait ended.

    ``spin_s`` is the last stretch before a deadline spent polling instead of sleeping, which
    trades a little CPU for less wake-up jitter.
    """

    def __init__(self, rate_hz: float, spin_s: float = 0.0002, keep: int = 600_000) -> None:
        self.period_ns = round(1e9 / rate_hz)
        self.spin_ns = int(spin_s * 1e9)
        self.start_ns = time.monotonic_ns()
        self.n = 0
        self._times = np.zeros(keep, dtype=np.int64)
        self._count = 0

    def wait_next(self) -> int:
        """Block until the next deadline; return how late we woke up, in nanoseconds."""
        self.n += 1
        deadline = self.start_ns + self.n * self.period_ns
        while True:
            remaining = deadline - time.monotonic_ns()
            if remaining <= self.spin_ns:
                break
            time.sleep((remaining - self.spin_ns) / 1e9)
        now = time.monotonic_ns()
        while now < deadline:
            now = time.monotonic_ns()
        lateness = now - deadline
        if self._count < len(self._times):
            self._times[self._count] = now
            self._count += 1
        return lateness

    def stats(self, skip: int = 0) -> TimingStats | None:
        """Return statistics over the recorded samples after the first ``skip`` (None if < 2)."""
        t = self._times[skip : self._count]
        if len(t) < 2:
            return None
        dt = np.diff(t) / 1e6
        deadlines = self.start_ns + (np.arange(skip, self._count) + 1) * self.period_ns
        late = int(np.sum(t - deadlines > self.period_ns))
        return TimingStats(
            samples=len(t),
            mean_rate_hz=(len(t) - 1) / ((t[-1] - t[0]) / 1e9),
            p50_ms=float(np.percentile(dt, 50)),
            p99_ms=float(np.percentile(dt, 99)),
            max_ms=float(dt.max()),
            late=late,
        )
