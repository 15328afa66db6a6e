"""``ham-rc analyze``: per-period costs and the paper's figures, recomputed from a recorded bag.

The input is a rosbag2 directory (MCAP or sqlite3) as ``ham-rc run --record`` writes it, and
nothing else. The experiment config is the bag's custom data ``ham_rc.config_yaml`` (the text of
the ROS 2 parameter file); the topics are the ones :data:`ham_rc_msgs_py.names.PROJECT_TOPICS`
lists. From them:

* each period's output buffer is cut from ``/joint_states`` by sample index
  (``n = round((stamp − epoch_ns) · rate / 1e9)``), samples ``start … start + N − 1`` where
  ``start`` is the plant's ``period_started`` event, exactly as the learner does;
* its cost is recomputed with the core cost (``ExperimentConfig.cost().value(y, ū)``), ū being
  the recorded ``/ham_rc/feedforward`` of that period (cost (28) has an input term);
* t0 and Δt come from the plant's ``rest_ended`` events (``t0 = start / rate``,
  ``Δt = ready / rate − end / rate``), the phase from the plans (else the supervisor's reports,
  else the feed-forward header);
* the recomputed rows are compared with the supervisor's ``/ham_rc/period_report`` records.

Outputs in ``DIR``: ``periods.csv`` (the header of ``ham-rc run``), ``summary.md`` and the
figures of §4 — tracking: ``fig05_joint_angles.png``, ``fig06_late_period.png``,
``fig07_cost.png``, ``fig08_excess_time.png``; optimal: ``fig10_cost.png``,
``fig11_theta1.png``, ``fig12_excess_time.png``.

A period whose samples are not all in the bag, or that the plant's watchdog aborted, is
*incomplete*: its cost is empty in ``periods.csv`` (as in the supervisor's reports) and the
summary names it. A period whose rest did not end before the recording did has no row (the
supervisor could not report it either); the summary names it too. Input that is not such a bag
raises :class:`AnalysisError` with a one-line message.
"""

from __future__ import annotations

import argparse
import math
import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ham_rc_learner.config import ExperimentConfig, config_from_parameters
from ham_rc_learner.procedure import Phase, PeriodReport
from ham_rc_learner.results import summarize, write_periods_csv
from ham_rc_msgs_py import names
from ham_rc_msgs_py.conversions import (
    Feedforward,
    MessageError,
    feedforward_from_msg,
    record_from_msg,
)
from ham_rc_msgs_py.params import ConfigError, merge_sections, parse_parameter_text

__all__ = [
    "AnalysisError",
    "AnalysisResult",
    "PeriodAnalysis",
    "CONFIG_KEY",
    "SIM_TIME_KEY",
    "COST_TOLERANCE",
    "analyze",
    "bag_record",
    "register",
]

#: Custom data keys of a ham_rc bag.
CONFIG_KEY = "ham_rc.config_yaml"
SIM_TIME_KEY = "ham_rc.sim_time"

#: Largest relative difference between recomputed and reported costs counted as a match.
COST_TOLERANCE = 1e-9

_BOOLEANS = {"true": True, "1": True, "yes": True, "false": False, "0": False, "no": False}
_RECORD_TYPE = "diagnostic_msgs/msg/DiagnosticStatus"
#: Topics read, with the type each must have. The first three are needed.
_TOPIC_TYPES = {
    names.JOINT_STATES: "sensor_msgs/msg/JointState",
    names.PLANT_EVENTS: _RECORD_TYPE,
    names.FEEDFORWARD: "std_msgs/msg/Float64MultiArray",
    names.PLAN: _RECORD_TYPE,
    names.PERIOD_REPORT: _RECORD_TYPE,
    names.SUPERVISOR_STATE: _RECORD_TYPE,
}
_REQUIRED = (names.JOINT_STATES, names.PLANT_EVENTS, names.FEEDFORWARD)

#: Periods whose θ1 Fig. 11 shows (those present in the bag).
FIG11_PERIODS = (1, 2, 5, *range(10, 101, 10))

_PHASE_STYLE = {  # marker, colour, label
    Phase.BASE: ("o", "C0", "base"),
    Phase.PERTURBED: ("x", "0.6", "perturbed"),
    Phase.FROZEN: ("s", "C2", "frozen (replay)"),
}


class AnalysisError(ValueError):
    """The input is not a ham_rc bag analyze can use; the message (one line) says why."""


@dataclass(frozen=True)
class PeriodAnalysis:
    """What the bag says about one period (``cost`` None when incomplete)."""

    period: int
    phase: Phase
    start_sample: int
    received: int
    cost: float | None
    excess_time_s: float | None  # None: the rest after it was not recorded
    t0_s: float
    incomplete: str | None = None  # why the cost could not be recomputed

    def report(self) -> PeriodReport:
        assert self.excess_time_s is not None
        return PeriodReport(self.period, self.phase, self.cost, self.excess_time_s, self.t0_s)


@dataclass
class AnalysisResult:
    """The recomputed periods, the comparison with the supervisor and the files written."""

    bag: Path
    out_dir: Path
    config: ExperimentConfig
    sim_time: bool | None
    periods: list[PeriodAnalysis]
    reports: list[PeriodReport]  # rows of periods.csv (periods whose rest was recorded)
    supervisor_reports: dict[int, PeriodReport]
    frozen_at: int | None
    max_relative_difference: float | None  # over periods with a cost in both
    max_time_difference_s: float | None  # over Δt and t0
    mismatches: list[str]  # one line per disagreement with the supervisor
    notes: list[str]
    outputs: dict[int, np.ndarray] = field(repr=False, default_factory=dict)
    files: dict[str, Path] = field(default_factory=dict)

    @property
    def incomplete(self) -> dict[int, str]:
        return {p.period: p.incomplete for p in self.periods if p.incomplete}

    @property
    def costs_match(self) -> bool | None:
        """True if every report agrees with the bag (None: no reports recorded)."""
        if not self.supervisor_reports:
            return None
        return not self.mismatches

    @property
    def figures(self) -> list[Path]:
        return [p for k, p in self.files.items() if k.startswith("fig")]


# -- reading the bag ------------------------------------------------------------------------
def bag_record(msg: Any) -> tuple[str, dict[str, Any]]:
    """Return ``(kind, fields)`` of a rosbags-deserialized DiagnosticStatus record.

    rosbags' message classes have the rclpy fields (``name``, ``values[i].key/.value``), which
    is all :func:`ham_rc_msgs_py.conversions.record_from_msg` reads: the parsing (one parser per
    field, :data:`~ham_rc_msgs_py.conversions.RECORD_FIELDS`) is the nodes' own.
    Raises MessageError for an unknown kind or a malformed field.
    """
    return record_from_msg(msg)


@dataclass
class _Bag:
    path: Path
    storage: str
    message_count: int
    config: ExperimentConfig
    sim_time: bool | None
    epoch_ns: int = 0
    indices: np.ndarray = field(default_factory=lambda: np.empty(0, dtype=np.int64))
    positions: np.ndarray = field(default_factory=lambda: np.empty((0, 2)))
    started: dict[int, dict[str, Any]] = field(default_factory=dict)
    rests: dict[int, dict[str, Any]] = field(default_factory=dict)
    watchdogs: list[dict[str, Any]] = field(default_factory=list)
    rejected: list[dict[str, Any]] = field(default_factory=list)
    feedforward: dict[int, Feedforward] = field(default_factory=dict)
    plans: dict[int, dict[str, Any]] = field(default_factory=dict)
    reports: dict[int, dict[str, Any]] = field(default_factory=dict)
    states: list[dict[str, Any]] = field(default_factory=list)
    ignored: dict[str, int] = field(default_factory=dict)
    duplicates: int = 0


def _one_line(text: object, limit: int = 240) -> str:
    line = re.sub(r"\s+", " ", str(text)).strip()
    return line if len(line) <= limit else line[: limit - 1] + "…"


_TYPESTORE = None


def _typestore():
    global _TYPESTORE
    if _TYPESTORE is None:
        from rosbags.typesys import Stores, get_typestore

        _TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
    return _TYPESTORE


def _open_reader(path: Path):
    from rosbags.rosbag2 import Reader

    if not path.exists():
        raise AnalysisError(f"{path}: no such bag")
    if path.is_dir() and not (path / "metadata.yaml").exists():
        raise AnalysisError(f"{path}: not a readable rosbag2 bag (a directory without "
                            "metadata.yaml; was the recording closed?)")
    try:
        reader = Reader(path)
        reader.open()
    except Exception as exc:  # noqa: BLE001 - rosbags raises many types on bad input
        raise AnalysisError(f"{path}: not a readable rosbag2 bag ({_one_line(exc)})") from None
    return reader


def _custom_data(reader) -> dict[str, str]:
    # rosbags 0.11 keeps metadata.yaml's custom_data on the directory reader's metadata.
    metadata = getattr(reader.storage, "metadata", None)
    custom = getattr(metadata, "custom", None)
    return dict(custom) if isinstance(custom, dict) else {}


def _config_from_custom(path: Path, custom: dict[str, str]) -> ExperimentConfig:
    text = custom.get(CONFIG_KEY)
    if not text:
        raise AnalysisError(
            f"{path}: bag metadata has no (or empty) custom data {CONFIG_KEY!r} (the experiment "
            "config); "
            "record with ham-rc run --record, and pass the bag directory")
    source = f"{path}:{CONFIG_KEY}"
    try:
        return config_from_parameters(merge_sections(parse_parameter_text(text, source)), source)
    except ConfigError as exc:
        raise AnalysisError(f"{path}: the config in custom data {CONFIG_KEY!r} is invalid: "
                            f"{_one_line(exc)}") from None


def _read_bag(path: Path) -> _Bag:
    reader = _open_reader(path)
    try:
        custom = _custom_data(reader)
        config = _config_from_custom(path, custom)
        sim = custom.get(SIM_TIME_KEY, "").strip().lower()
        bag = _Bag(path=path, storage=_storage_name(reader), message_count=reader.message_count,
                   config=config, sim_time=_BOOLEANS.get(sim))
        connections = []
        for conn in reader.connections:
            expected = _TOPIC_TYPES.get(conn.topic)
            if expected is None:
                continue
            if conn.msgtype != expected:
                raise AnalysisError(f"{path}: {conn.topic} has type {conn.msgtype}, "
                                    f"expected {expected}")
            connections.append(conn)
        present = {c.topic for c in connections if c.msgcount}
        missing = [t for t in _REQUIRED if t not in present]
        if missing:
            raise AnalysisError(f"{path}: bag has no messages on {', '.join(missing)} "
                                f"(needed: {', '.join(_REQUIRED)})")
        try:
            _read_messages(reader, connections, bag)
        except AnalysisError:
            raise
        except Exception as exc:  # noqa: BLE001 - a truncated or corrupt storage file
            raise AnalysisError(f"{path}: cannot read the bag's messages, truncated or corrupt? "
                                f"({type(exc).__name__}: {_one_line(exc)})") from None
    finally:
        try:
            reader.close()
        except Exception:  # noqa: BLE001 - closing a half-read corrupt bag
            pass
    return bag


def _storage_name(reader) -> str:
    plugins = {type(s).__module__.rsplit("_", 1)[-1] for s in getattr(reader.storage, "storages", [])}
    return ", ".join(sorted(plugins)) or type(reader.storage).__name__


def _read_messages(reader, connections, bag: _Bag) -> None:
    store = _typestore()
    joint_names = list(bag.config["joint_names"])
    columns: dict[tuple[str, ...], tuple[int, int]] = {}
    stamps: list[int] = []
    q1: list[float] = []
    q2: list[float] = []
    for conn, timestamp, raw in reader.messages(connections=connections):
        msg = store.deserialize_cdr(raw, conn.msgtype)
        topic = conn.topic
        if topic == names.JOINT_STATES:
            key = tuple(msg.name)
            cols = columns.get(key)
            if cols is None:
                cols = columns[key] = _joint_columns(key, joint_names)
            position = msg.position
            if len(position) <= max(cols):
                bag.ignored["joint states without two positions"] = (
                    bag.ignored.get("joint states without two positions", 0) + 1)
                continue
            stamps.append(msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec)
            q1.append(float(position[cols[0]]))
            q2.append(float(position[cols[1]]))
        elif topic == names.FEEDFORWARD:
            try:
                ff = feedforward_from_msg(msg)
            except MessageError as exc:
                _ignore(bag, f"feed-forward ({exc})")
                continue
            bag.feedforward[ff.period] = ff  # the last one sent for a period is what was played
        else:
            try:
                kind, fields = bag_record(msg)
            except MessageError as exc:
                _ignore(bag, f"{topic} record ({exc})")
                continue
            _take_record(bag, topic, kind, fields, timestamp)
    _index_samples(bag, np.asarray(stamps, dtype=np.int64), np.column_stack([q1, q2]))


def _joint_columns(msg_names: tuple[str, ...], joint_names: list[str]) -> tuple[int, int]:
    if all(n in msg_names for n in joint_names):
        return msg_names.index(joint_names[0]), msg_names.index(joint_names[1])
    return 0, 1  # unnamed (or differently named) joints: the plant's order


def _ignore(bag: _Bag, what: str) -> None:
    bag.ignored[what] = bag.ignored.get(what, 0) + 1


def _take_record(bag: _Bag, topic: str, kind: str, f: dict[str, Any], timestamp: int) -> None:
    if topic == names.PLANT_EVENTS:
        if kind == "period_started":
            bag.started.setdefault(f["period"], f)
        elif kind == "rest_ended":
            if f["period"] is not None:
                bag.rests.setdefault(f["period"], f)
        elif kind == "watchdog":
            bag.watchdogs.append(f)
        elif kind == "input_rejected":
            bag.rejected.append(f)
    elif topic == names.PLAN and kind == "plan":
        bag.plans[f["period"]] = f
    elif topic == names.PERIOD_REPORT and kind == "report":
        bag.reports[f["period"]] = f
    elif topic == names.SUPERVISOR_STATE and kind == "state":
        bag.states.append(dict(f, _t=timestamp))


def _index_samples(bag: _Bag, stamps: np.ndarray, q: np.ndarray) -> None:
    config = bag.config
    timed = list(bag.started.values()) + list(bag.rests.values())
    if not bag.started:
        raise AnalysisError(f"{bag.path}: no period_started events on {names.PLANT_EVENTS}")
    epochs = {f["epoch_ns"] for f in timed}
    if len(epochs) != 1:
        raise AnalysisError(f"{bag.path}: plant events disagree on epoch_ns {sorted(epochs)} "
                            "(the plant restarted during the recording?)")
    rates = {f["rate_hz"] for f in timed}
    if rates != {config.rate_hz}:
        raise AnalysisError(f"{bag.path}: the plant ran at {sorted(rates)} Hz but the config "
                            f"says rate_hz {config.rate_hz:g}")
    counts = {f["n_samples"] for f in bag.started.values()}
    if counts != {config.n_samples}:
        raise AnalysisError(f"{bag.path}: the plant played {sorted(counts)} samples per period "
                            f"but the config says {config.n_samples}")
    bag.epoch_ns = epochs.pop()
    # n = round((stamp − epoch) · rate / 1e9), as conversions.sample_index (half to even).
    n = np.round((stamps - bag.epoch_ns) * config.rate_hz / 1e9).astype(np.int64)
    order = np.argsort(n, kind="stable")
    n, q = n[order], q[order]
    unique, first = np.unique(n, return_index=True)
    bag.duplicates = len(n) - len(unique)
    bag.indices, bag.positions = unique, q[first]


# -- periods --------------------------------------------------------------------------------
def _phase_of(bag: _Bag, period: int) -> Phase:
    for source in (bag.plans, bag.reports):
        if period in source:
            try:
                return Phase(source[period]["phase"])
            except ValueError:
                pass
    if period in bag.feedforward:
        return Phase(bag.feedforward[period].phase)
    raise AnalysisError(f"{bag.path}: no plan, report or feed-forward gives the phase of "
                        f"period {period}")


def _analyze_periods(bag: _Bag) -> tuple[list[PeriodAnalysis], dict[int, np.ndarray]]:
    config = bag.config
    cost = config.cost()
    n_samples, rate = config.n_samples, config.rate_hz
    aborted = {}
    for w in bag.watchdogs:
        p = w.get("period")
        if p in bag.started and w["sample"] < bag.started[p]["start_sample"] + n_samples:
            aborted[p] = w["reason"]
    periods, outputs = [], {}
    for p in sorted(bag.started):
        start = bag.started[p]["start_sample"]
        lo = int(np.searchsorted(bag.indices, start))
        hi = int(np.searchsorted(bag.indices, start + n_samples))
        received = hi - lo
        rest = bag.rests.get(p)
        if rest is not None and rest["end_sample"] - rest["start_sample"] < n_samples:
            aborted.setdefault(p, f"ended at sample {rest['end_sample']}")
        ff = bag.feedforward.get(p)
        why = None
        if p in aborted:
            why = f"aborted by the plant's watchdog ({aborted[p]})"
        elif received < n_samples:
            why = f"missing samples ({received}/{n_samples} in the bag)"
        elif ff is None and cost.input_weight:
            why = "no feed-forward recorded (the cost has an input term)"
        value = None
        if why is None:
            y = bag.positions[lo:hi]
            u = ff.u if ff is not None else np.zeros((n_samples, 2))
            if u.shape != y.shape:
                why = f"feed-forward has shape {u.shape}, expected {y.shape}"
            else:
                value = cost.value(y, u)
                outputs[p] = y
        dt = None if rest is None else rest["ready_sample"] / rate - rest["end_sample"] / rate
        periods.append(PeriodAnalysis(p, _phase_of(bag, p), start, received, value, dt,
                                      start / rate, why))
    return periods, outputs


def _frozen_at(bag: _Bag, periods: Sequence[PeriodAnalysis]) -> int | None:
    if bag.states:  # the supervisor's last word (stable: equal stamps keep the bag's order)
        return sorted(bag.states, key=lambda s: s["_t"])[-1]["frozen_at"]
    # Without the supervisor's state: the freeze is the period before the last frozen run.
    if not periods or periods[-1].phase is not Phase.FROZEN:
        return None
    i = len(periods) - 1
    while i > 0 and periods[i - 1].phase is Phase.FROZEN:
        i -= 1
    return periods[i].period - 1


def _compare(periods: Sequence[PeriodAnalysis], reported: dict[int, PeriodReport]):
    rel: list[float] = []
    dtime: list[float] = []
    mismatches: list[str] = []
    for p in periods:
        r = reported.get(p.period)
        if r is None or p.excess_time_s is None:
            continue
        if r.phase is not p.phase:
            mismatches.append(f"period {p.period}: phase {p.phase.value} in the bag, "
                              f"{r.phase.value} reported")
        if (p.cost is None) != (r.cost is None):
            mismatches.append(f"period {p.period}: cost {_fmt(p.cost)} recomputed, "
                              f"{_fmt(r.cost)} reported")
        elif p.cost is not None and r.cost is not None:
            d = abs(p.cost - r.cost) / abs(r.cost) if r.cost else abs(p.cost - r.cost)
            rel.append(d)
            if not d <= COST_TOLERANCE:
                mismatches.append(f"period {p.period}: cost {p.cost!r} recomputed, {r.cost!r} "
                                  f"reported (relative difference {d:.3g})")
        dtime.append(max(abs(p.excess_time_s - r.excess_time_s), abs(p.t0_s - r.t0_s)))
        if dtime[-1] > 1e-9:
            mismatches.append(f"period {p.period}: Δt/t0 {p.excess_time_s!r}/{p.t0_s!r} in the "
                              f"bag, {r.excess_time_s!r}/{r.t0_s!r} reported")
    return (max(rel) if rel else None), (max(dtime) if dtime else None), mismatches


def _supervisor_reports(bag: _Bag) -> dict[int, PeriodReport]:
    out = {}
    for p, f in bag.reports.items():
        try:
            out[p] = PeriodReport(p, Phase(f["phase"]), f["cost"], f["excess_time_s"], f["t0_s"])
        except ValueError:
            _ignore(bag, f"report of period {p} (phase {f['phase']!r})")
    return out


# -- the entry point ------------------------------------------------------------------------
def analyze(bag_path: str | Path, out_dir: str | Path, *, late_period: int | None = None,
            figures: bool = True) -> AnalysisResult:
    """Analyse the bag at ``bag_path``; write ``periods.csv``, ``summary.md`` and the figures.

    ``late_period`` is the period of Fig. 6 (tracking; default the last complete base or frozen
    period); ``figures`` False skips the PNGs. Raises AnalysisError (one line) when the bag
    cannot be used.
    """
    bag_path, out_dir = Path(bag_path), Path(out_dir)
    bag = _read_bag(bag_path)
    periods, outputs = _analyze_periods(bag)
    reported = _supervisor_reports(bag)
    max_rel, max_dt, mismatches = _compare(periods, reported)
    rows = [p.report() for p in periods if p.excess_time_s is not None]
    result = AnalysisResult(
        bag=bag_path, out_dir=out_dir, config=bag.config, sim_time=bag.sim_time,
        periods=periods, reports=rows, supervisor_reports=reported,
        frozen_at=_frozen_at(bag, periods), max_relative_difference=max_rel,
        max_time_difference_s=max_dt, mismatches=mismatches, notes=_notes(bag, periods, reported),
        outputs=outputs,
    )
    if late_period is not None and late_period not in outputs:
        raise AnalysisError(f"{bag_path}: period {late_period} is not a complete period of the "
                            f"bag (complete: {_ranges(sorted(outputs)) or 'none'})")
    out_dir.mkdir(parents=True, exist_ok=True)
    result.files["periods_csv"] = out_dir / "periods.csv"
    write_periods_csv(result.files["periods_csv"], rows)
    if figures:
        result.files.update(_figures(bag, result, late_period))
    result.files["summary"] = out_dir / "summary.md"
    result.files["summary"].write_text(_summary_markdown(bag, result))
    return result


def _notes(bag: _Bag, periods: Sequence[PeriodAnalysis], reported: dict) -> list[str]:
    notes = []
    unrested = [p.period for p in periods if p.excess_time_s is None]
    if unrested:
        notes.append(f"no row for period {_ranges(unrested)}: the recording ended before its "
                     "rest did (no Δt; the supervisor could not report it either)")
    unreported = [p.period for p in periods if p.excess_time_s is not None and p.period not in reported]
    if reported and unreported:
        notes.append(f"no supervisor report recorded for period {_ranges(unreported)}")
    if bag.duplicates:
        notes.append(f"{bag.duplicates} duplicate joint states (same sample index) ignored")
    for what, count in sorted(bag.ignored.items()):
        notes.append(f"ignored {count} malformed message(s): {what}")
    for f in bag.rejected:
        notes.append(f"plant: input of period {f['period']}: {f['reason']}")
    for f in bag.watchdogs:
        notes.append(f"plant watchdog (period {f['period']}, sample {f['sample']}): {f['reason']}")
    faults = [s for s in bag.states if s["state"] in ("fault", "degraded")]
    for s in faults:
        notes.append(f"supervisor {s['state']} at period {s['period']}: {s['detail']}")
    return notes


# -- summary --------------------------------------------------------------------------------
def _fmt(value: float | None, spec: str = ".6g") -> str:
    return "n/a" if value is None or not math.isfinite(value) else format(value, spec)


def _ranges(periods: Sequence[int]) -> str:
    """``[1, 2, 3, 7]`` → ``1–3, 7``."""
    out: list[str] = []
    for p in periods:
        if out and out[-1][1] == p - 1:
            out[-1] = (out[-1][0], p)
        else:
            out.append((p, p))  # type: ignore[arg-type]
    return ", ".join(f"{a}" if a == b else f"{a}–{b}" for a, b in out)  # type: ignore[misc]


def _summary_markdown(bag: _Bag, result: AnalysisResult) -> str:
    config = result.config
    mode = config.mode
    title = {"tracking": "tracking (§4.1, cost (26))",
             "optimal": "optimal trajectory (§4.2, cost (28))"}[mode]
    rows = result.reports
    s = summarize(rows, result.frozen_at)
    count = {ph: sum(1 for r in rows if r.phase is ph) for ph in Phase}
    judged = [r for r in rows if r.phase is not Phase.PERTURBED and r.cost is not None]
    max_periods = {f["max_periods"] for f in bag.reports.values()}
    clock = {True: "sim time", False: "real time", None: "unknown"}[result.sim_time]
    lines = [
        f"# ham_rc analysis — {title}",
        "",
        f"- **Bag**: `{result.bag}` ({bag.storage}, {bag.message_count} messages, {clock}); "
        f"config from custom data `{CONFIG_KEY}`: L = {config.period_s:g} s, "
        f"{config.rate_hz:g} Hz, N = {config.n_samples} samples per period.",
        f"- **Periods**: {len(rows)} with a row in `periods.csv` ({count[Phase.BASE]} base, "
        f"{count[Phase.PERTURBED]} perturbed, {count[Phase.FROZEN]} frozen)"
        + (f" of max_periods {max(max_periods)}" if max_periods else "") + ".",
    ]
    incomplete = result.incomplete
    if incomplete:
        lines.append(f"- **Incomplete periods**: {len(incomplete)} (no cost):")
        lines += [f"  - period {p}: {why}" for p, why in incomplete.items()]
    else:
        lines.append("- **Incomplete periods**: none (every period has all its samples).")
    if judged:
        lines.append(
            f"- **Cost**: initial {_fmt(s['initial_cost'])} (period {judged[0].period}) → final "
            f"{_fmt(s['final_cost'])} (period {judged[-1].period}); ratio "
            f"{_fmt(s.get('cost_ratio'), '.3g')} (base and frozen periods).")
    else:
        lines.append("- **Cost**: no complete base or frozen period.")
    lines.append("- **Freeze**: " + (f"learning frozen at period {result.frozen_at} (i_stp)."
                                     if result.frozen_at is not None else "not frozen."))
    if rows:
        last10 = s.get("excess_time_last10_s") or {}
        lines.append(f"- **Δt at the end**: {_fmt(rows[-1].excess_time_s, '.4f')} s (period "
                     f"{rows[-1].period}); last {min(10, len(rows))} periods "
                     f"{_fmt(last10.get('min'), '.4f')}–{_fmt(last10.get('max'), '.4f')} s.")
    if result.costs_match is None:
        lines.append("- **Supervisor reports**: none in the bag; nothing to compare.")
    else:
        compared = sum(1 for r in rows if r.period in result.supervisor_reports)
        verdict = "match" if result.costs_match else "DO NOT match"
        lines.append(
            f"- **Supervisor reports**: {compared} of {len(rows)} periods reported; recomputed "
            f"costs {verdict} (max relative difference "
            f"{_fmt(result.max_relative_difference, '.3g')}, tolerance {COST_TOLERANCE:g}; "
            f"max |Δt or t0 difference| {_fmt(result.max_time_difference_s, '.3g')} s).")
        lines += [f"  - {m}" for m in result.mismatches[:20]]
        if len(result.mismatches) > 20:
            lines.append(f"  - … and {len(result.mismatches) - 20} more")
    if result.notes:
        lines.append("- **Notes**:")
        lines += [f"  - {n}" for n in result.notes]
    figs = [p.name for p in result.figures]
    if figs:
        lines.append("- **Figures**: " + ", ".join(f"`{f}`" for f in figs) + ".")
    return "\n".join(lines) + "\n"


# -- figures --------------------------------------------------------------------------------
def _new_figure(rows: int = 1, height: float = 4.0, width: float = 8.0):
    from matplotlib.figure import Figure  # no pyplot: no global state, Agg canvas on save

    fig = Figure(figsize=(width, height), layout="constrained")
    axes = fig.subplots(rows, 1, sharex=True, squeeze=False)[:, 0]
    return fig, axes


def _save(fig, path: Path) -> Path:
    fig.savefig(path, dpi=110)
    return path


def _figures(bag: _Bag, result: AnalysisResult, late_period: int | None) -> dict[str, Path]:
    out = result.out_dir
    files: dict[str, Path] = {}
    rows = result.reports
    if result.config.mode == "tracking":
        files["fig05_joint_angles"] = _save(_fig_joint_angles(bag, result), out / "fig05_joint_angles.png")
        late = late_period if late_period is not None else _default_late(result)
        if late is not None:
            files["fig06_late_period"] = _save(_fig_late(result, late), out / "fig06_late_period.png")
        files["fig07_cost"] = _save(_fig_cost(result, "Fig. 7", "(26)"), out / "fig07_cost.png")
        files["fig08_excess_time"] = _save(_fig_excess(rows, result, "Fig. 8"),
                                           out / "fig08_excess_time.png")
    else:
        files["fig10_cost"] = _save(_fig_cost(result, "Fig. 10", "(28)"), out / "fig10_cost.png")
        files["fig11_theta1"] = _save(_fig_theta1(result), out / "fig11_theta1.png")
        files["fig12_excess_time"] = _save(_fig_excess(rows, result, "Fig. 12"),
                                           out / "fig12_excess_time.png")
    return files


def _default_late(result: AnalysisResult) -> int | None:
    judged = [p.period for p in result.periods
              if p.phase is not Phase.PERTURBED and p.period in result.outputs]
    return judged[-1] if judged else (max(result.outputs) if result.outputs else None)


def _mark_freeze(ax, result: AnalysisResult) -> None:
    if result.frozen_at is not None:
        ax.axvline(result.frozen_at, color="C3", ls=":", lw=1.2,
                   label=f"frozen at i_stp = {result.frozen_at}")


def _by_phase(ax, rows: Sequence[PeriodReport], value, result: AnalysisResult) -> None:
    judged = [r for r in rows if r.phase is not Phase.PERTURBED and value(r) is not None]
    ax.plot([r.period for r in judged], [value(r) for r in judged], color="C0", lw=0.8, alpha=0.6)
    for phase, (marker, colour, label) in _PHASE_STYLE.items():
        sel = [r for r in rows if r.phase is phase and value(r) is not None]
        if sel:
            ax.plot([r.period for r in sel], [value(r) for r in sel], marker, color=colour,
                    ms=4, ls="none", label=label)
    missing = [r.period for r in rows if value(r) is None]
    if missing:
        ax.plot(missing, [0.0] * len(missing), "|", color="C3", ms=10, ls="none",
                transform=ax.get_xaxis_transform(), label="incomplete")
    _mark_freeze(ax, result)
    from matplotlib.ticker import MaxNLocator

    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_xlabel("period i")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(loc="best", fontsize=8)


def _fig_cost(result: AnalysisResult, number: str, equation: str):
    fig, (ax,) = _new_figure()
    rows = result.reports
    _by_phase(ax, rows, lambda r: r.cost if r.cost is not None and r.cost > 0 else None, result)
    ax.set_yscale("log")
    ax.set_ylabel(f"cost Γ {equation}")
    ax.set_title(f"{number}: cost function Γ per period ({result.config.mode}), from the bag")
    return fig


def _fig_excess(rows: Sequence[PeriodReport], result: AnalysisResult, number: str):
    fig, (ax,) = _new_figure()
    _by_phase(ax, rows, lambda r: r.excess_time_s, result)
    ax.set_ylabel("excess converging time Δt$_{(i)}$ [s]")
    ax.set_ylim(bottom=min(0.0, ax.get_ylim()[0]))
    ax.set_title(f"{number}: excess converging time per period ({result.config.mode})")
    return fig


def _fig_joint_angles(bag: _Bag, result: AnalysisResult):
    config = result.config
    rate, n_samples = config.rate_hz, config.n_samples
    shown = result.periods[:8]
    fig, axes = _new_figure(2, 5.5, width=9.5)
    if not shown:
        return fig
    first = shown[0].start_sample
    after = [p.start_sample for p in result.periods[8:9]]
    rest = bag.rests.get(shown[-1].period)
    last = after[0] if after else (rest["ready_sample"] if rest else first + n_samples * len(shown))
    lo, hi = np.searchsorted(bag.indices, [first, last + 1])
    n = bag.indices[lo:hi]
    q = bag.positions[lo:hi].copy()
    t = n / rate
    gaps = np.flatnonzero(np.diff(n) > 1)  # break the line where samples are missing
    t, q = np.insert(t, gaps + 1, np.nan), np.insert(q, gaps + 1, np.nan, axis=0)
    reference = config.reference()
    times = config.times()
    for j, ax in enumerate(axes):
        ax.plot(t, q[:, j], color=f"C{j}", lw=1.2, label=f"θ{j + 1} (measured)")
        for k, p in enumerate(shown):
            ax.axvspan(p.t0_s, p.t0_s + config.period_s, color="0.5", alpha=0.08, lw=0,
                       label="period i (ū applied;\nwhite: rest, ū = 0)" if k == 0 else None)
            ax.plot(p.t0_s + times, reference[:, j], color="k", ls="--", lw=0.7,
                    label=f"θ{j + 1}$_d$ (reference)" if k == 0 else None)
            if j == 0:
                ax.text(p.t0_s + config.period_s / 2, 1.0, f"{p.period}", transform=ax.get_xaxis_transform(),
                        ha="center", va="bottom", fontsize=8)
        ax.set_ylabel(f"θ{j + 1} [rad]")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)
    axes[-1].set_xlabel("time t [s]")
    fig.suptitle(f"Fig. 5: joint angles θ1, θ2 in periods {shown[0].period}–{shown[-1].period} "
                 "(period i on top)")
    return fig


def _fig_late(result: AnalysisResult, period: int):
    config = result.config
    fig, (ax,) = _new_figure(1, 4.5)
    y = result.outputs[period]
    times, reference = config.times(), config.reference()
    for j in range(2):
        ax.plot(times, y[:, j], color=f"C{j}", lw=1.5, label=f"θ{j + 1}")
        ax.plot(times, reference[:, j], color=f"C{j}", ls="--", lw=1.0, label=f"θ{j + 1}$_d$")
    phase = next(p.phase.value for p in result.periods if p.period == period)
    cost = next(p.cost for p in result.periods if p.period == period)
    ax.set_xlabel("time in the period t − t$_0$ [s]")
    ax.set_ylabel("joint angle [rad]")
    ax.set_xlim(0, config.period_s)
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper right", fontsize=8)
    ax.set_title(f"Fig. 6: θ1, θ2 and their references in period {period} ({phase}, "
                 f"Γ = {_fmt(cost, '.3g')})")
    return fig


def _fig_theta1(result: AnalysisResult):
    config = result.config
    fig, (ax,) = _new_figure(1, 4.5, width=9.0)
    times = config.times()
    shown = [p for p in FIG11_PERIODS if p in result.outputs]
    import matplotlib as mpl

    cmap = mpl.colormaps["viridis"]
    v = config.values
    for t_i in v["optimal.via_times_s"]:
        ax.axvspan(t_i - v["optimal.delta_s"], t_i + v["optimal.delta_s"], color="0.5",
                   alpha=0.1, lw=0)
    phases = {p.period: p.phase for p in result.periods}
    for k, p in enumerate(shown):
        colour = cmap(k / max(len(shown) - 1, 1))
        perturbed = phases[p] is Phase.PERTURBED  # ū + εR∂Γ/∂y: drawn dashed
        ax.plot(times, result.outputs[p][:, 0], color=colour, lw=1.0 if perturbed else 1.8,
                ls="--" if perturbed else "-", alpha=0.6 if perturbed else 1.0,
                label=f"period {p}" + (" (perturbed)" if perturbed else ""))
    poses = v["optimal.via_poses"]
    ax.plot(v["optimal.via_times_s"], poses[0::2], "kx", ms=9, mew=2,
            label="desired θ1 at t$_i$ (F(t) ≠ 0 shaded)")
    ax.set_xlabel("time in the period t − t$_0$ [s]")
    ax.set_ylabel("θ1 [rad]")
    ax.set_xlim(0, config.period_s)
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)
    ax.set_title("Fig. 11: response of θ1 in periods 1, 2, 5, 10, 20, …"
                 + (" (dashed: perturbed)" if any(phases[p] is Phase.PERTURBED for p in shown) else ""))
    return fig


# -- command line ---------------------------------------------------------------------------
def register(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add ``ham-rc analyze BAG --out DIR`` to the CLI's subparsers."""
    parser = subparsers.add_parser(
        "analyze", help="recompute per-period costs and draw the paper's figures from a bag "
        "recorded by ham-rc run --record")
    parser.add_argument("bag", type=Path, help="rosbag2 directory (MCAP or sqlite3)")
    parser.add_argument("--out", type=Path, required=True, help="output directory")
    parser.add_argument("--late-period", type=int, default=None, metavar="I",
                        help="period shown in Fig. 6 (tracking; default the last base or "
                        "frozen one)")
    parser.set_defaults(func=_command)
    return parser


def _command(args: argparse.Namespace) -> int:
    result = analyze(args.bag, args.out, late_period=args.late_period)
    s = summarize(result.reports, result.frozen_at)
    match = {None: "no supervisor reports to compare",
             True: f"matches the supervisor's reports (max relative difference "
                   f"{_fmt(result.max_relative_difference, '.3g')})",
             False: f"DOES NOT match the supervisor's reports ({len(result.mismatches)} "
                    "disagreements, see summary.md)"}[result.costs_match]
    incomplete = f", {len(result.incomplete)} incomplete" if result.incomplete else ""
    print(f"{len(result.reports)} periods{incomplete}; cost {_fmt(s['initial_cost'])} → "
          f"{_fmt(s['final_cost'])}; frozen at {result.frozen_at}; recomputed cost {match}; "
          f"wrote {args.out}/")
    return 0

