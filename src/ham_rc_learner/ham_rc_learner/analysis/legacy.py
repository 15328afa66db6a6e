"""Reading bags recorded before the ham_rc_msgs interfaces (issue 14).

Until then plans, period results, period reports, plant events and the supervisor state were
``diagnostic_msgs/DiagnosticStatus`` records: ``name`` the record kind, ``values`` its fields as
strings (floats with ``repr``; "" for none; ``true``/``false``); the feed-forward was a
``std_msgs/Float64MultiArray`` whose ``layout.data_offset`` values at the front of ``data``
were a header ``[period, error_bound, phase_code, n_samples]``, then ``samples × joints``
row-major. A clipped input was an ``input_rejected`` record whose reason began with
"clipped"; it is read as the ``input_clipped`` event it is now. A ``watchdog`` record without
``aborted`` (the earliest ones) is aborted if its reason says "period aborted".

:func:`legacy_record` and :func:`legacy_feedforward` decode them into the same records and
:class:`~ham_rc_msgs_py.conversions.Feedforward` as the typed messages give, so analysis
treats old and new bags alike. Nothing here is used to publish.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from ham_rc_msgs_py import names
from ham_rc_msgs_py.conversions import Feedforward
from ham_rc_msgs_py.errors import MessageError

__all__ = ["LEGACY_TOPIC_TYPES", "legacy_feedforward", "legacy_record"]

_RECORD = "diagnostic_msgs/msg/DiagnosticStatus"
#: The topic → type table of bags recorded before ham_rc_msgs.
LEGACY_TOPIC_TYPES: dict[str, str] = {
    names.FEEDFORWARD: "std_msgs/msg/Float64MultiArray",
    names.PLANT_EVENTS: _RECORD,
    names.PLAN: _RECORD,
    names.PERIOD_RESULT: _RECORD,
    names.PERIOD_REPORT: _RECORD,
    names.SUPERVISOR_STATE: _RECORD,
}

_HEADER = 4  # period, error_bound, phase_code, n_samples
_PHASES = {0: "base", 1: "perturbed", 2: "frozen", 3: "trial"}


def _opt_int(text: str) -> int | None:
    return None if text == "" else int(text)


def _opt_float(text: str) -> float | None:
    return None if text == "" else float(text)


def _bool(text: str) -> bool:
    if text not in ("true", "false"):
        raise ValueError(f"not a boolean: {text!r}")
    return text == "true"


def _floats(text: str) -> list[float]:
    return [float(v) for v in text.split(",")] if text else []


_FIELDS: dict[str, dict[str, Callable[[str], Any]]] = {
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
    "watchdog": {"period": _opt_int, "sample": int, "reason": str},
}
#: Fields that came later (the learning modes beyond the paper): an older record reads as these.
_DEFAULTS: dict[str, dict[str, Any]] = {
    "plan": {"trial": None, "amplitude": [], "conjugate": False},
    "result": {"step": None, "epsilon": None},
}


def legacy_record(msg: Any) -> tuple[str, dict[str, Any]]:
    """``(kind, fields)`` of a DiagnosticStatus record; MessageError if malformed."""
    spec = _FIELDS.get(msg.name)
    if spec is None:
        raise MessageError(f"unknown record kind {msg.name!r}")
    raw = {kv.key: kv.value for kv in msg.values}
    fields: dict[str, Any] = {}
    defaults = _DEFAULTS.get(msg.name, {})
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
    if msg.name == "input_rejected" and fields["reason"].startswith("clipped"):
        return "input_clipped", fields
    if msg.name == "watchdog":  # "aborted" came late; before, the reason said it
        said = fields["reason"].startswith("period aborted")
        text = raw.get("aborted", "true" if said else "false")
        try:
            fields["aborted"] = _bool(text)
        except ValueError as exc:
            raise MessageError(f"watchdog.aborted: {exc}") from None
    return msg.name, fields


def legacy_feedforward(msg: Any, joint_names: tuple[str, ...]) -> Feedforward:
    """The Feedforward of a Float64MultiArray feed-forward; MessageError if malformed."""
    dims = msg.layout.dim
    if msg.layout.data_offset != _HEADER or len(dims) != 2:
        raise MessageError(f"feed-forward layout must have data_offset {_HEADER} and 2 dimensions")
    data = np.asarray(msg.data, dtype=float)
    if len(data) < _HEADER:
        raise MessageError("feed-forward is shorter than its header")
    period, bound, code, n = data[:_HEADER]
    joints = len(joint_names)
    if dims[1].size != joints:
        raise MessageError(f"feed-forward has {dims[1].size} joints, expected {joints}")
    if not (math.isfinite(n) and n == dims[0].size):
        raise MessageError("feed-forward header and layout disagree on the sample count")
    if len(data) != _HEADER + dims[0].size * dims[1].size:
        raise MessageError(
            f"feed-forward has {len(data) - _HEADER} values, layout says "
            f"{dims[0].size} × {dims[1].size}"
        )
    if not (math.isfinite(period) and period >= 1 and float(period).is_integer()):
        raise MessageError(f"feed-forward period must be a whole number >= 1, got {period!r}")
    if not (math.isfinite(bound) and bound > 0):
        raise MessageError(f"feed-forward error bound must be positive, got {bound!r}")
    if code not in _PHASES:
        raise MessageError(f"feed-forward phase code {code!r} unknown")
    u = data[_HEADER:].reshape(int(n), joints).copy()
    return Feedforward(int(period), float(bound), _PHASES[int(code)], u, tuple(joint_names))
