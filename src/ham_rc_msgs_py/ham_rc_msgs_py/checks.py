"""Checks of incoming samples: what a node accepts from ``/joint_states`` before it learns.

A JointState is taken only if it names every joint of the experiment (in any order; it is
mapped to the config's order), has a finite position for each, and is stamped on the sample
grid ``epoch + n / rate`` (the plant stamps exactly; a stamp off the grid is not the plant's).
Anything else raises :class:`~ham_rc_msgs_py.errors.MessageError` and is dropped by the caller.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

from ham_rc_msgs_py.errors import MessageError

__all__ = [
    "GRID_TOLERANCE_NS",
    "PlantEventCheck",
    "check_event_contract",
    "joint_positions",
    "sample_of",
]

#: Largest distance of a stamp from the sample grid that is still taken as on the grid.
GRID_TOLERANCE_NS = 1_000


_EVENT_FIELDS = (
    "period",
    "start_sample",
    "end_sample",
    "ready_sample",
    "sample",
    "aborted",
    "epoch_ns",
    "rate_hz",
    "n_samples",
    "reason",
    "limit",
)


def check_event_contract(msg: Any, kind: str, used: set[str], fields: dict[str, Any]) -> None:
    """The contract of PlantEvent.msg beyond each field (MessageError if it is broken): the
    fields a kind does not use are 0, empty or false, and a rest ends after its period, which
    ends after it started."""
    for name in _EVENT_FIELDS:
        value = getattr(msg, name, 0)
        empty = len(value) == 0 if hasattr(value, "__len__") else value in (0, 0.0, False)
        if name not in used and not empty:
            raise MessageError(f"{kind} event sets {name}, which that kind does not use")
    if kind == "rest_ended" and not (
        fields["start_sample"] <= fields["end_sample"] <= fields["ready_sample"]
    ):
        raise MessageError("rest_ended event: samples out of order (start ≤ end ≤ ready)")


def joint_positions(msg: Any, joint_names: Sequence[str]) -> tuple[float, ...]:
    """The positions of ``joint_names`` in a JointState, in that order (MessageError if not)."""
    names = list(msg.name)
    positions = list(msg.position)
    if len(positions) != len(names):
        raise MessageError(f"joint state has {len(names)} names but {len(positions)} positions")
    if len(set(names)) != len(names):
        raise MessageError("joint state names a joint twice")
    index = {name: i for i, name in enumerate(names)}
    missing = [j for j in joint_names if j not in index]
    if missing:
        raise MessageError(f"joint state lacks joint(s) {', '.join(missing)}")
    q = tuple(float(positions[index[j]]) for j in joint_names)
    if not all(math.isfinite(v) for v in q):
        raise MessageError("joint state has a non-finite position")
    return q


def sample_of(
    msg: Any, joint_names: Sequence[str], epoch_ns: int, rate_hz: float
) -> tuple[int, tuple[float, ...]]:
    """``(n, q)`` of a JointState of the plant stamped ``epoch + n / rate`` (MessageError)."""
    q = joint_positions(msg, joint_names)
    stamp = msg.header.stamp
    if not (0 <= stamp.nanosec < 1_000_000_000):
        raise MessageError(f"joint state stamp has nanosec {stamp.nanosec}")
    stamp_ns = stamp.sec * 1_000_000_000 + stamp.nanosec
    n = round((stamp_ns - epoch_ns) * rate_hz / 1e9)
    if n < 0:
        raise MessageError("joint state stamped before the plant's epoch")
    if abs(stamp_ns - (epoch_ns + round(n * 1e9 / rate_hz))) > GRID_TOLERANCE_NS:
        raise MessageError("joint state stamped off the sample grid")
    return n, q


class PlantEventCheck:
    """Checks a plant event against the experiment and the plant's first event (the epoch).

    A node takes the plant's timing (``epoch_ns``) from the first period event it sees; later
    events must carry the same epoch, the experiment's rate and period length, and a period
    can end no later than N samples after its start. :meth:`problem` says what is wrong with
    an event (None: it fits).
    """

    def __init__(self, rate_hz: float, n_samples: int) -> None:
        self.rate_hz = float(rate_hz)
        self.n_samples = int(n_samples)
        self.epoch_ns: int | None = None

    def problem(self, kind: str, fields: dict[str, Any]) -> str | None:
        if kind not in ("period_started", "rest_ended"):
            return None
        if fields["rate_hz"] != self.rate_hz:
            return f"{kind} at {fields['rate_hz']} Hz, the experiment runs at {self.rate_hz:g} Hz"
        if self.epoch_ns is not None and fields["epoch_ns"] != self.epoch_ns:
            return f"{kind} with epoch {fields['epoch_ns']} ns, the plant's is {self.epoch_ns}"
        if kind == "period_started" and fields["n_samples"] != self.n_samples:
            return f"period_started with {fields['n_samples']} samples, not {self.n_samples}"
        if kind == "rest_ended" and fields["end_sample"] - fields["start_sample"] > self.n_samples:
            return "rest_ended after a period longer than N samples"
        if self.epoch_ns is None:
            self.epoch_ns = int(fields["epoch_ns"])
        return None
