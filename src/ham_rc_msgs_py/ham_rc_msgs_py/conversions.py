"""Conversions between numpy arrays / plain records and the standard messages ham_rc uses.

Only standard interfaces are used (no custom rosidl types, which would need a CMake build):

* the feed-forward of a period is a ``std_msgs/Float64MultiArray`` whose padding
  (``layout.data_offset`` elements at the front of ``data``) carries a small header
  ``[period, error_bound, phase_code, n_samples]`` and whose two dimensions are
  ``samples`` × ``joints`` (row-major);
* records (plans, results, reports, plant events) are ``diagnostic_msgs/DiagnosticStatus``:
  ``name`` is the record kind, ``values`` its fields as strings (floats with ``repr`` so
  they round-trip exactly), readable with ``ros2 topic echo``;
* a sample is a ``sensor_msgs/JointState`` stamped ``epoch + n / rate`` exactly.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from ham_rc_msgs_py.errors import MessageError

__all__ = [
    "PHASE_CODES",
    "RECORD_DEFAULTS",
    "RECORD_FIELDS",
    "Feedforward",
    "MessageError",
    "feedforward_from_msg",
    "feedforward_to_msg",
    "joint_state_msg",
    "record_from_msg",
    "record_to_msg",
    "sample_index",
    "sample_stamp_ns",
    "time_msg",
    "time_ns",
]

HEADER = ("period", "error_bound", "phase_code", "n_samples")
PHASE_CODES = {"base": 0, "perturbed": 1, "frozen": 2, "trial": 3}
_PHASES = {v: k for k, v in PHASE_CODES.items()}


# -- feed-forward --------------------------------------------------------------------------
@dataclass(frozen=True)
class Feedforward:
    """The input ū of one period, with the b of the rest that follows it."""

    period: int
    error_bound: float
    phase: str
    u: np.ndarray  # shape (n_samples, joints)


def feedforward_to_msg(ff: Feedforward) -> Float64MultiArray:
    """Return the Float64MultiArray of a period's feed-forward."""
    u = np.ascontiguousarray(ff.u, dtype=float)
    if u.ndim != 2:
        raise MessageError(f"feed-forward must be 2-D (samples × joints), got shape {u.shape}")
    msg = Float64MultiArray()
    n, joints = u.shape
    msg.layout.dim = [
        MultiArrayDimension(label="samples", size=n, stride=n * joints),
        MultiArrayDimension(label="joints", size=joints, stride=joints),
    ]
    msg.layout.data_offset = len(HEADER)
    header = np.array([ff.period, ff.error_bound, PHASE_CODES[ff.phase], n], dtype=float)
    msg.data = np.concatenate([header, u.reshape(-1)])
    return msg


def feedforward_from_msg(msg: Float64MultiArray, joints: int = 2) -> Feedforward:
    """Decode a feed-forward message; raise MessageError if its form is wrong.

    The values themselves are not checked for finiteness here: that is the plant's decision
    (clip or refuse), see ``ham_rc_plant``.
    """
    dims = msg.layout.dim
    if msg.layout.data_offset != len(HEADER) or len(dims) != 2:
        raise MessageError(
            f"feed-forward layout must have data_offset {len(HEADER)} and 2 dimensions"
        )
    data = np.asarray(msg.data, dtype=float)
    if len(data) < len(HEADER):
        raise MessageError("feed-forward is shorter than its header")
    period, bound, code, n = data[: len(HEADER)]
    if dims[1].size != joints:
        raise MessageError(f"feed-forward has {dims[1].size} joints, expected {joints}")
    if not (math.isfinite(n) and n == dims[0].size):
        raise MessageError("feed-forward header and layout disagree on the sample count")
    if len(data) != len(HEADER) + dims[0].size * dims[1].size:
        raise MessageError(
            f"feed-forward has {len(data) - len(HEADER)} values, layout says "
            f"{dims[0].size} × {dims[1].size}"
        )
    if not (math.isfinite(period) and period >= 1 and float(period).is_integer()):
        raise MessageError(f"feed-forward period must be a whole number >= 1, got {period!r}")
    if not (math.isfinite(bound) and bound > 0):
        raise MessageError(f"feed-forward error bound must be positive, got {bound!r}")
    if code not in _PHASES:
        raise MessageError(f"feed-forward phase code {code!r} unknown")
    u = data[len(HEADER) :].reshape(int(n), joints).copy()
    return Feedforward(int(period), float(bound), _PHASES[int(code)], u)


# -- records -------------------------------------------------------------------------------
def _opt_int(text: str) -> int | None:
    return None if text == "" else int(text)


def _opt_float(text: str) -> float | None:
    return None if text == "" else float(text)


def _floats(text: str) -> list[float]:
    return [float(v) for v in text.split(",")] if text else []


def _bool(text: str) -> bool:
    if text not in ("true", "false"):
        raise ValueError(f"not a boolean: {text!r}")
    return text == "true"


#: The fields of every record kind and how each is parsed.
RECORD_FIELDS: dict[str, dict[str, Any]] = {
    "plan": {
        "period": int,
        "phase": str,
        "action": str,
        "base": _opt_int,
        "perturbed": _opt_int,
        "gain": float,
        "epsilon": float,
        "error_bound": float,
        "trial": _opt_int,
        "amplitude": _floats,
        "conjugate": _bool,
    },
    "result": {
        "period": int,
        "cost": _opt_float,
        "complete": _bool,
        "samples": int,
        "step": _opt_float,
        "epsilon": _opt_float,
    },
    "report": {
        "period": int,
        "phase": str,
        "cost": _opt_float,
        "excess_time_s": float,
        "t0_s": float,
        "max_periods": int,
    },
    "period_started": {
        "period": int,
        "start_sample": int,
        "epoch_ns": int,
        "rate_hz": float,
        "n_samples": int,
    },
    "rest_ended": {
        "period": int,
        "start_sample": int,
        "end_sample": int,
        "ready_sample": int,
        "epoch_ns": int,
        "rate_hz": float,
    },
    "state": {"state": str, "period": int, "frozen_at": _opt_int, "detail": str},
    "input_rejected": {"period": int, "reason": str},
    "watchdog": {"period": _opt_int, "sample": int, "aborted": _bool, "reason": str},
}


#: Fields added after bags were first recorded: a record without one reads as this value.
RECORD_DEFAULTS: dict[str, dict[str, Any]] = {
    "plan": {"trial": None, "amplitude": [], "conjugate": False},
    "result": {"step": None, "epsilon": None},
}


def _format(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, (list, tuple)):
        return ",".join(repr(float(v)) for v in value)
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    if hasattr(value, "value"):  # enums
        return str(value.value)
    return str(value)


def record_to_msg(kind: str, fields: Mapping[str, Any], level: int = 0) -> DiagnosticStatus:
    """Return the DiagnosticStatus of a record of ``kind`` with the given fields."""
    spec = RECORD_FIELDS.get(kind)
    if spec is None:
        raise MessageError(f"unknown record kind {kind!r}")
    fields = {**RECORD_DEFAULTS.get(kind, {}), **fields}
    missing = set(spec) - set(fields)
    if missing:
        raise MessageError(f"{kind} record misses {', '.join(sorted(missing))}")
    msg = DiagnosticStatus()
    msg.level = bytes([level])
    msg.name = kind
    msg.message = " ".join(f"{k}={_format(fields[k])}" for k in spec)[:200]
    msg.values = [KeyValue(key=k, value=_format(fields[k])) for k in spec]
    return msg


def record_from_msg(msg: DiagnosticStatus) -> tuple[str, dict[str, Any]]:
    """Return ``(kind, fields)`` of a record message; raise MessageError if malformed."""
    spec = RECORD_FIELDS.get(msg.name)
    if spec is None:
        raise MessageError(f"unknown record kind {msg.name!r}")
    raw = {kv.key: kv.value for kv in msg.values}
    fields: dict[str, Any] = {}
    defaults = RECORD_DEFAULTS.get(msg.name, {})
    for key, parse in spec.items():
        if key not in raw and key in defaults:
            fields[key] = defaults[key]
            continue
        if key not in raw:
            raise MessageError(f"{msg.name} record misses {key}")
        try:
            fields[key] = parse(raw[key])
        except ValueError as exc:
            raise MessageError(f"{msg.name}.{key}: {exc}") from None
    return msg.name, fields


# -- samples and time ----------------------------------------------------------------------
def time_msg(ns: int) -> Time:
    """Return a builtin_interfaces/Time for an integer number of nanoseconds."""
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def time_ns(stamp: Time) -> int:
    """Return a builtin_interfaces/Time as integer nanoseconds."""
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def joint_state_msg(
    stamp_ns: int,
    names: Sequence[str],
    position: Sequence[float],
    velocity: Sequence[float],
    effort: Sequence[float],
) -> JointState:
    """Return the JointState of one sample."""
    msg = JointState()
    msg.header.stamp = time_msg(stamp_ns)
    msg.name = list(names)
    msg.position = [float(v) for v in position]
    msg.velocity = [float(v) for v in velocity]
    msg.effort = [float(v) for v in effort]
    return msg


def sample_index(stamp: Time, epoch_ns: int, rate_hz: float) -> int:
    """Return the sample index ``n`` of a JointState stamped ``epoch + n / rate``."""
    return round((time_ns(stamp) - epoch_ns) * rate_hz / 1e9)


def sample_stamp_ns(n: int, epoch_ns: int, rate_hz: float) -> int:
    """Return the stamp of sample ``n`` in nanoseconds (exact when the rate divides 1 s)."""
    return epoch_ns + round(n * 1e9 / rate_hz)
