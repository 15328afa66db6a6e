"""Cutting the sample stream into period buffers by sample index, never by wall clock.

Samples arrive as ``(n, q)`` with the plant's sample index n; the plant announces that period
p started at sample s. The buffer of p is the samples ``s … s + N − 1``. It is complete when
all N are there; it is incomplete as soon as a later sample has arrived while one of them is
missing (the stream is delivered in order, so a missing sample will not come any more).
Samples may arrive before or after the announcement. Two different samples with the same
index (a second publisher on the stream) make the period that holds that index incomplete,
with ``conflicted`` set, if the second arrives before the period is complete: it is then not
learned from. (A foreign sample for a period's last index that arrives before the plant's own
cannot be told apart this way; the nodes also watch the graph for foreign publishers.)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["PeriodBuffer", "PeriodOutcome"]


@dataclass(frozen=True)
class PeriodOutcome:
    """A finished period: its output buffer (None if incomplete) and the samples received."""

    period: int
    start: int
    y: np.ndarray | None
    received: int
    conflicted: bool = False  # two different samples had one of its indices

    @property
    def complete(self) -> bool:
        return self.y is not None


class PeriodBuffer:
    """See the module docstring. ``keep`` bounds how many old samples are kept unassigned."""

    def __init__(self, n_samples: int, keep: int | None = None) -> None:
        self.n_samples = int(n_samples)
        self.keep = keep if keep is not None else 4 * self.n_samples
        self._samples: dict[int, tuple[float, ...]] = {}
        self.conflicts: set[int] = set()  # indices that arrived twice with different values
        self._open: dict[int, list[int]] = {}  # period -> [start, count]
        self.highest = -1
        self.first: int | None = None  # the first sample index this buffer ever received
        self.received = 0

    def add_sample(self, n: int, q: tuple[float, ...]) -> list[PeriodOutcome]:
        """Add sample n; return the periods this completes or shows to be incomplete."""
        if n in self._samples:
            if self._samples[n] != q:
                self.conflicts.add(n)
            return []
        self._samples[n] = q
        self.received += 1
        if self.first is None:
            self.first = n
        self.highest = max(self.highest, n)
        for start_count in self._open.values():
            if start_count[0] <= n < start_count[0] + self.n_samples:
                start_count[1] += 1
        return self._finish()

    def open_period(self, period: int, start: int) -> list[PeriodOutcome]:
        """Announce that ``period`` started at sample ``start``."""
        if period in self._open:
            return []
        count = sum(1 for n in range(start, start + self.n_samples) if n in self._samples)
        self._open[period] = [start, count]
        return self._finish()

    def period_over(self, period: int) -> list[PeriodOutcome]:
        """The plant says ``period`` is over. If its samples precede everything this buffer
        ever received (they were published before it existed, e.g. a restarted learner), they
        will never come: return the period as incomplete. Otherwise wait for them (they may
        still be in flight)."""
        if period not in self._open:
            return []
        start, count = self._open[period]
        if self.first is not None and self.first <= start:
            return []
        del self._open[period]
        return [PeriodOutcome(period, start, None, count)]

    def _finish(self) -> list[PeriodOutcome]:
        done: list[PeriodOutcome] = []
        for period, (start, count) in list(self._open.items()):
            end = start + self.n_samples
            conflicted = any(start <= n < end for n in self.conflicts)
            if count == self.n_samples and not conflicted:
                y = np.array([self._samples[n] for n in range(start, end)], dtype=float)
                done.append(PeriodOutcome(period, start, y, count))
            elif conflicted or self.highest >= end:
                done.append(PeriodOutcome(period, start, None, count, conflicted))
            else:
                continue
            del self._open[period]
        if done or len(self._samples) > self.keep + self.n_samples:
            self._prune()
        return done

    def _prune(self) -> None:
        floor = self.highest - self.keep
        if self._open:
            floor = min(floor, *(s for s, _ in self._open.values()))
        self.conflicts = {n for n in self.conflicts if n >= floor}
        for n in [n for n in self._samples if n < floor]:
            del self._samples[n]
