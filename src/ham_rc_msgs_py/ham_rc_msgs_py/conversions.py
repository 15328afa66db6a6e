"""Conversions between numpy arrays / plain records and the messages ham_rc publishes.

The project's own interfaces are the typed messages of the ``ham_rc_msgs`` package
(docs/interfaces.md):

* the feed-forward of a period is a ``ham_rc_msgs/Feedforward``: period, phase, b, the joint
  names, N, the rate and the N × n efforts row-major (:func:`feedforward_to_msg`,
  :func:`feedforward_from_msg`, with :class:`Feedforward` on the numpy side);
* records are plain dicts on the Python side, ``(kind, fields)``, as the nodes and the analysis
  use them: ``plan`` (``PeriodPlan``), ``result`` (``PeriodResult``), ``report``
  (``PeriodReport``), ``state`` (``SupervisorState``), and the plant events ``period_started``,
  ``rest_ended``, ``input_rejected``, ``input_clipped``, ``watchdog`` (one ``PlantEvent`` type,
  told apart by its ``kind``). :func:`record_to_msg` and :func:`record_from_msg` convert them.
  Enumerations travel as the messages' constants (``PHASE_BASE``, ``ACTION_UPDATE``, ...) and are
  strings in the dicts (``"base"``, ``"update"``); "no period" is 0 in a message and None in a
  dict; an incomplete period's cost is NaN in a message and None in a dict.
* a sample is a ``sensor_msgs/JointState`` stamped ``epoch + n / rate`` exactly.

Decoding accepts rclpy messages and the messages rosbags or mcap_ros2 decode from a bag alike
(same field names). Anything malformed (a wrong type, an unknown enumeration value, a period < 1, a
non-finite bound, an effort of the wrong length, ...) raises :class:`MessageError`, one line.
"""

from __future__ import annotations

import array
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from builtin_interfaces.msg import Time
from sensor_msgs.msg import JointState

from ham_rc_msgs.msg import Feedforward as FeedforwardMsg
from ham_rc_msgs.msg import PeriodPlan, PeriodReport, PeriodResult, PlantEvent, SupervisorState
from ham_rc_msgs_py.checks import check_event_contract
from ham_rc_msgs_py.errors import MessageError

__all__ = [
    "ACTION_CODES",
    "EVENT_CODES",
    "EVENT_KINDS",
    "PHASE_CODES",
    "RECORD_DEFAULTS",
    "RECORD_FIELDS",
    "RECORD_TYPES",
    "STATE_CODES",
    "Feedforward",
    "MessageError",
    "feedforward_from_msg",
    "feedforward_to_msg",
    "joint_state_msg",
    "msgtype_of",
    "record_from_msg",
    "record_to_msg",
    "sample_index",
    "sample_stamp_ns",
    "time_msg",
    "time_ns",
]


def _codes(cls: Any, prefix: str, names: Sequence[str]) -> dict[str, int]:
    """``{name: cls.<PREFIX><NAME>}``: the constants of the .msg files are the one source."""
    return {name: int(getattr(cls, prefix + name.upper())) for name in names}


#: Phase of a period → its code in Feedforward, PeriodPlan and PeriodReport (PHASE_*).
PHASE_CODES = _codes(FeedforwardMsg, "PHASE_", ("base", "perturbed", "frozen", "trial"))
#: How a plan forms the input → PeriodPlan.ACTION_*.
ACTION_CODES = _codes(
    PeriodPlan, "ACTION_", ("initial", "perturb", "update", "replay", "trial", "line")
)
#: Plant event kinds → PlantEvent.kind.
EVENT_KINDS = (
    "period_started",
    "rest_ended",
    "input_rejected",
    "input_refused",
    "input_clipped",
    "watchdog",
)
EVENT_CODES = _codes(PlantEvent, "", EVENT_KINDS)
#: Supervisor states → SupervisorState.state.
STATE_CODES = _codes(
    SupervisorState,
    "",
    ("idle", "running", "stopped", "frozen", "degraded", "fault", "finished"),
)
for _cls in (PeriodPlan, PeriodReport):  # one phase enumeration in three messages
    if _codes(_cls, "PHASE_", tuple(PHASE_CODES)) != PHASE_CODES:  # pragma: no cover
        raise ImportError(f"{_cls.__name__}.PHASE_* differ from Feedforward.PHASE_*")


def msgtype_of(msg: Any) -> str:
    """``pkg/msg/Name`` of an rclpy message, or of one that rosbags or mcap_ros2 decoded."""
    msgtype = getattr(type(msg), "__msgtype__", None)  # rosbags
    if isinstance(msgtype, str):
        return msgtype
    base = getattr(type(msg), "_type", None)  # mcap_ros2: "pkg/Name"
    if isinstance(base, str) and base.count("/") == 1:
        pkg, name = base.split("/")
        return f"{pkg}/msg/{name}"
    pkg = type(msg).__module__.split(".")[0]
    return f"{pkg}/msg/{type(msg).__name__}"


# -- feed-forward --------------------------------------------------------------------------
@dataclass(frozen=True)
class Feedforward:
    """The input ū of one period, with the b of the rest that follows it.

    ``joint_names`` and ``rate_hz`` say what the input was computed for (the plant refuses
    it if they are not its own); ``stamp_ns`` is the header stamp.
    """

    period: int
    error_bound: float
    phase: str
    u: np.ndarray  # shape (n_samples, joints)
    joint_names: tuple[str, ...] = ()
    rate_hz: float = 0.0
    stamp_ns: int = 0


def feedforward_to_msg(ff: Feedforward) -> FeedforwardMsg:
    """Return the Feedforward message of a period's input (MessageError if it is not 2-D,
    its joint names do not match its columns, or its phase is unknown)."""
    u = np.ascontiguousarray(ff.u, dtype=float)
    if u.ndim != 2:
        raise MessageError(f"feed-forward must be 2-D (samples × joints), got shape {u.shape}")
    n, joints = u.shape
    if len(ff.joint_names) != joints:
        raise MessageError(f"feed-forward has {joints} columns but {len(ff.joint_names)} names")
    phase = getattr(ff.phase, "value", ff.phase)
    if phase not in PHASE_CODES:
        raise MessageError(f"unknown phase {phase!r}")
    msg = FeedforwardMsg()
    msg.header.stamp = time_msg(int(ff.stamp_ns))
    msg.period = int(ff.period)
    msg.phase = PHASE_CODES[phase]
    msg.error_bound = float(ff.error_bound)
    msg.joint_names = [str(name) for name in ff.joint_names]
    msg.n_samples = n
    msg.rate_hz = float(ff.rate_hz)
    msg.effort = array.array("d", u.tobytes())
    return msg


def feedforward_from_msg(
    msg: Any,
    joint_names: Sequence[str] | None = None,
    n_samples: int | None = None,
    rate_hz: float | None = None,
) -> Feedforward:
    """Decode a Feedforward message; MessageError if its form is wrong.

    With ``joint_names``, ``n_samples`` or ``rate_hz`` given (the plant's own), a message
    made for other joints, another period length or another rate is refused too. The values
    of ū are not checked for finiteness here: that is the plant's decision (clip or refuse,
    see ``ham_rc_plant.player``).
    """
    if msgtype_of(msg) != "ham_rc_msgs/msg/Feedforward":
        raise MessageError(f"not a ham_rc_msgs/msg/Feedforward: {msgtype_of(msg)}")
    try:
        names = tuple(str(name) for name in msg.joint_names)
        n = int(msg.n_samples)
        rate = float(msg.rate_hz)
        effort = np.asarray(msg.effort, dtype=float)
        period, phase, bound = int(msg.period), int(msg.phase), float(msg.error_bound)
        stamp_ns = time_ns(msg.header.stamp)
    except (AttributeError, TypeError, ValueError) as exc:
        raise MessageError(f"malformed feed-forward ({exc})") from None
    if not names:
        raise MessageError("feed-forward names no joints")
    if len(set(names)) != len(names):
        raise MessageError(f"feed-forward repeats a joint name: {list(names)}")
    if joint_names is not None and names != tuple(joint_names):
        raise MessageError(
            f"feed-forward is for joints {list(names)}, expected {list(joint_names)}"
        )
    if n < 1 or (n_samples is not None and n != n_samples):
        expected = "at least 1" if n_samples is None else str(n_samples)
        raise MessageError(f"feed-forward has n_samples {n}, expected {expected}")
    if not (math.isfinite(rate) and rate > 0) or (rate_hz is not None and rate != rate_hz):
        expected = "a positive rate" if rate_hz is None else f"{rate_hz:g}"
        raise MessageError(f"feed-forward has rate_hz {rate!r}, expected {expected}")
    if effort.ndim != 1 or len(effort) != n * len(names):
        raise MessageError(
            f"feed-forward has {effort.size} effort values, expected "
            f"n_samples × joints = {n} × {len(names)}"
        )
    if period < 1:
        raise MessageError(f"feed-forward period must be >= 1, got {period}")
    if not (math.isfinite(bound) and bound > 0):
        raise MessageError(f"feed-forward error bound must be positive, got {bound!r}")
    phases = {code: name for name, code in PHASE_CODES.items()}
    if phase not in phases:
        raise MessageError(f"feed-forward phase {phase} unknown")
    u = effort.reshape(n, len(names)).copy()
    return Feedforward(period, bound, phases[phase], u, names, rate, stamp_ns)


# -- records -------------------------------------------------------------------------------
@dataclass(frozen=True)
class _Field:
    """How one message field maps to a record value: ``encode`` (value → field) and
    ``decode`` (field → value, ValueError if not acceptable)."""

    encode: Callable[[Any], Any]
    decode: Callable[[Any], Any]


def _period_decode(value: Any) -> int:
    if int(value) < 1:
        raise ValueError(f"must be a period >= 1, got {value}")
    return int(value)


def _opt_period_decode(value: Any) -> int | None:
    return None if int(value) == 0 else int(value)


def _finite(value: Any) -> float:
    if not math.isfinite(float(value)):
        raise ValueError(f"must be finite, got {value!r}")
    return float(value)


def _nonnegative(value: Any) -> float:
    if not (math.isfinite(float(value)) and float(value) >= 0):
        raise ValueError(f"must be a finite number >= 0, got {value!r}")
    return float(value)


def _positive(value: Any) -> float:
    if not (math.isfinite(float(value)) and float(value) > 0):
        raise ValueError(f"must be a positive number, got {value!r}")
    return float(value)


def _count_decode(value: Any) -> int:
    if int(value) < 0:
        raise ValueError(f"must be >= 0, got {value}")
    return int(value)


def _positive_count_decode(value: Any) -> int:
    if int(value) < 1:
        raise ValueError(f"must be >= 1, got {value}")
    return int(value)


def _cost_decode(value: Any) -> float | None:
    return None if math.isnan(float(value)) else float(value)


def _opt_finite_decode(value: Any) -> float | None:
    return None if math.isnan(float(value)) else _finite(value)


def _amplitude_decode(value: Any) -> list[float]:
    amplitude = [float(v) for v in value]
    if not all(math.isfinite(a) and a > 0 for a in amplitude):
        raise ValueError(f"must be positive finite torques, got {amplitude}")
    return amplitude


def _enum(codes: Mapping[str, int]) -> _Field:
    names = {code: name for name, code in codes.items()}

    def encode(value: Any) -> int:
        value = getattr(value, "value", value)  # str enums of the core
        if value not in codes:
            raise MessageError(f"unknown value {value!r} (one of {', '.join(codes)})")
        return codes[value]

    def decode(value: Any) -> str:
        if int(value) not in names:
            raise ValueError(f"unknown code {value} (known: {sorted(names)})")
        return names[int(value)]

    return _Field(encode, decode)


def _bool_decode(value: Any) -> bool:
    if not isinstance(value, (bool, np.bool_)):
        raise ValueError(f"not a boolean: {value!r}")
    return bool(value)


PERIOD = _Field(int, _period_decode)
OPT_PERIOD = _Field(lambda v: 0 if v is None else int(v), _opt_period_decode)
COUNT = _Field(int, _count_decode)
POSITIVE_COUNT = _Field(int, _positive_count_decode)
SAMPLE = _Field(int, int)
FINITE = _Field(float, _finite)
NONNEGATIVE = _Field(float, _nonnegative)
POSITIVE = _Field(float, _positive)
COST = _Field(lambda v: math.nan if v is None else float(v), _cost_decode)
OPT_FINITE = _Field(lambda v: math.nan if v is None else float(v), _opt_finite_decode)
AMPLITUDE = _Field(lambda v: array.array("d", [float(a) for a in v]), _amplitude_decode)
BOOL = _Field(bool, _bool_decode)
TEXT = _Field(str, str)

#: The message type of every record kind.
RECORD_TYPES: dict[str, Any] = {
    "plan": PeriodPlan,
    "result": PeriodResult,
    "report": PeriodReport,
    "state": SupervisorState,
    **dict.fromkeys(EVENT_KINDS, PlantEvent),
}

#: The fields of every record kind and how each maps to its message field.
RECORD_FIELDS: dict[str, dict[str, _Field]] = {
    "plan": {
        "period": PERIOD,
        "phase": _enum(PHASE_CODES),
        "action": _enum(ACTION_CODES),
        "base": OPT_PERIOD,
        "perturbed": OPT_PERIOD,
        "gain": NONNEGATIVE,  # 0 unless the action is an update
        "epsilon": POSITIVE,
        "error_bound": POSITIVE,
        "trial": OPT_PERIOD,
        "amplitude": AMPLITUDE,
        "conjugate": BOOL,
    },
    "result": {
        "period": PERIOD,
        "cost": COST,
        "complete": BOOL,
        "samples": COUNT,
        "step": OPT_FINITE,
        "epsilon": OPT_FINITE,
    },
    "report": {
        "period": PERIOD,
        "phase": _enum(PHASE_CODES),
        "cost": COST,
        "excess_time_s": FINITE,
        "t0_s": FINITE,
        "max_periods": COUNT,
        "input_clipped": BOOL,
    },
    "state": {
        "state": _enum(STATE_CODES),
        "period": COUNT,
        "frozen_at": OPT_PERIOD,
        "detail": TEXT,
    },
    "period_started": {
        "period": PERIOD,
        "start_sample": SAMPLE,
        "epoch_ns": SAMPLE,
        "rate_hz": POSITIVE,
        "n_samples": POSITIVE_COUNT,
    },
    "rest_ended": {
        "period": PERIOD,
        "start_sample": SAMPLE,
        "end_sample": SAMPLE,
        "ready_sample": SAMPLE,
        "epoch_ns": SAMPLE,
        "rate_hz": POSITIVE,
    },
    "input_rejected": {"period": COUNT, "reason": TEXT},  # period 0: not decodable at all
    "input_refused": {"period": PERIOD, "reason": TEXT},
    "input_clipped": {"period": PERIOD, "reason": TEXT, "limit": AMPLITUDE},
    "watchdog": {"period": OPT_PERIOD, "sample": SAMPLE, "aborted": BOOL, "reason": TEXT},
}


#: Fields only the learning modes beyond the paper set: a record may leave them out.
RECORD_DEFAULTS: dict[str, dict[str, Any]] = {
    "plan": {"trial": None, "amplitude": [], "conjugate": False},
    "result": {"step": None, "epsilon": None},
    "report": {"input_clipped": False},
    "input_clipped": {"limit": []},
}


def record_to_msg(kind: str, fields: Mapping[str, Any]) -> Any:
    """Return the message of a record of ``kind`` with the given fields (MessageError if a
    field is missing or cannot be encoded; those of :data:`RECORD_DEFAULTS` may be left out)."""
    spec = RECORD_FIELDS.get(kind)
    if spec is None:
        raise MessageError(f"unknown record kind {kind!r}")
    fields = {**RECORD_DEFAULTS.get(kind, {}), **fields}
    missing = set(spec) - set(fields)
    if missing:
        raise MessageError(f"{kind} record misses {', '.join(sorted(missing))}")
    msg = RECORD_TYPES[kind]()
    if isinstance(msg, PlantEvent):
        msg.kind = EVENT_CODES[kind]
    for key, field in spec.items():
        try:
            setattr(msg, key, field.encode(fields[key]))
        except (AssertionError, TypeError, ValueError) as exc:  # rosidl checks in setters
            raise MessageError(f"{kind}.{key} = {fields[key]!r}: {exc}") from None
    return msg


_KIND_OF_TYPE = {
    "ham_rc_msgs/msg/PeriodPlan": "plan",
    "ham_rc_msgs/msg/PeriodResult": "result",
    "ham_rc_msgs/msg/PeriodReport": "report",
    "ham_rc_msgs/msg/SupervisorState": "state",
}
_EVENT_KIND = {code: kind for kind, code in EVENT_CODES.items()}


def record_from_msg(msg: Any) -> tuple[str, dict[str, Any]]:
    """Return ``(kind, fields)`` of a record message; MessageError if it is malformed."""
    msgtype = msgtype_of(msg)
    try:
        if msgtype == "ham_rc_msgs/msg/PlantEvent":
            kind = _EVENT_KIND.get(int(msg.kind))
            if kind is None:
                raise MessageError(f"plant event kind {msg.kind} unknown")
        elif msgtype in _KIND_OF_TYPE:
            kind = _KIND_OF_TYPE[msgtype]
        else:
            raise MessageError(f"{msgtype} is not a ham_rc record")
        fields: dict[str, Any] = {}
        for key, field in RECORD_FIELDS[kind].items():
            try:
                fields[key] = field.decode(getattr(msg, key))
            except (TypeError, ValueError, OverflowError) as exc:
                raise MessageError(f"{kind}.{key}: {exc}") from None
    except AttributeError as exc:
        raise MessageError(f"malformed {msgtype} ({exc})") from None
    if msgtype == "ham_rc_msgs/msg/PlantEvent":
        check_event_contract(msg, kind, set(RECORD_FIELDS[kind]), fields)
    if kind == "result" and fields["complete"] != (fields["cost"] is not None):
        raise MessageError(
            f"result of period {fields['period']}: cost {fields['cost']!r} but complete "
            f"{fields['complete']} (the cost is NaN exactly when incomplete)"
        )
    return kind, fields


# -- samples and time ----------------------------------------------------------------------
def time_msg(ns: int) -> Time:
    """Return a builtin_interfaces/Time for an integer number of nanoseconds."""
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def time_ns(stamp: Any) -> int:
    """Return a builtin_interfaces/Time as integer nanoseconds."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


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
