"""``ham-rc run``: the distributed experiment, each node a separate process.

Starts the selected nodes (plant, learner, supervisor) as child processes, each loading the
config with ``--ros-args --params-file``, listens to the supervisor's period reports over ROS,
prints progress, and writes ``periods.csv`` and ``summary.json`` from those reports (not
recomputed here). Children are stopped on completion, on Ctrl-C / SIGTERM, and as soon as one
of them dies; the exit status says which of these happened.

With ``record`` (``--record BAG``) a fourth child, the recorder, writes a bag of the run (see
:mod:`ham_rc_learner.nodes.recorder`). It is started first, and the others only once its
subscriptions are visible on the ROS graph, so it misses nothing of period 1; in sim time the
plant waits for its acks too (``plant:sim_time_consumers:=[learner,recorder]``; a plant run
elsewhere with ``--nodes`` must be given that parameter by hand). It is stopped last, after the
others have exited, so that it records everything they published.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

from ham_rc_learner.core.procedure import Phase, PeriodReport
from ham_rc_learner.core.results import summarize, write_periods_csv, write_summary
from ham_rc_msgs_py.errors import HamRcError

__all__ = ["NODE_MODULES", "RunError", "RunInterrupted", "RunOptions", "SupervisorFault",
           "run_experiment"]

#: Executable module of each node (``python -m <module>`` is what ``ros2 run`` starts).
NODE_MODULES = {
    "plant": "ham_rc_plant.node",
    "learner": "ham_rc_learner.nodes.learner",
    "supervisor": "ham_rc_learner.nodes.supervisor",
    "recorder": "ham_rc_learner.nodes.recorder",
}
#: The nodes of the experiment itself (``--nodes`` picks among them; the recorder is ``record``).
EXPERIMENT_NODES = ("plant", "learner", "supervisor")
#: How long the recorder may take to show its subscriptions on the graph.
RECORDER_READY_TIMEOUT_S = 30.0


class RunError(HamRcError):
    """The distributed run failed (a child died, a timeout); the message says how."""

    exit_status = 1


class RunInterrupted(RunError):
    """The run was stopped by Ctrl-C or SIGTERM."""

    exit_status = 130


class SupervisorFault(RunError):
    """The supervisor reported a fault (the arm rests at ū = 0; the last good input is kept)."""


@dataclass
class RunOptions:
    config: Path
    out: Path
    sim_time: bool = False
    nodes: tuple[str, ...] = ("plant", "learner", "supervisor")
    timeout_s: float | None = None
    extra_ros_args: tuple[str, ...] = ()
    quiet: bool = False
    resume: bool = False
    record: Path | None = None  # bag directory to record the run into (must not exist)
    storage: str = "mcap"  # storage plugin of the bag: mcap or sqlite3


@dataclass
class _Child:
    name: str
    process: subprocess.Popen
    log: IO[bytes]


@dataclass
class _Progress:
    reports: dict[int, PeriodReport] = field(default_factory=dict)
    max_periods: int | None = None
    frozen_at: int | None = None
    state: str = "idle"
    detail: str = ""
    lock: threading.Lock = field(default_factory=threading.Lock)
    node: Any = None  # the listener node (for graph queries), once it exists
    recorder_ack: int = -1  # sim time: the recorder's last ack and when it last changed
    recorder_ack_changed: float = 0.0


def _environment() -> dict[str, str]:
    env = dict(os.environ)
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    env.setdefault("ROS_DOMAIN_ID", "0")
    env.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
    env["PYTHONUNBUFFERED"] = "1"
    return env


def checkpoint_args(options: RunOptions) -> list[str]:
    """Checkpoint files of learner and supervisor under ``OUT/checkpoints/``.

    Without ``resume`` an existing checkpoint directory is moved aside (never deleted), so a
    new run starts at Step 0; with ``resume`` the nodes restore from it and go on.
    """
    ckpt = options.out / "checkpoints"
    if ckpt.exists() and not options.resume:
        ckpt.rename(ckpt.with_name(f"checkpoints.{time.strftime('%Y%m%d-%H%M%S')}"))
    ckpt.mkdir(parents=True, exist_ok=True)
    return ["-p", f"learner:checkpoint_path:={ckpt / 'learner.pkl'}",
            "-p", f"supervisor:state_path:={ckpt / 'supervisor.pkl'}"]


def _start_child(options: RunOptions, env: dict[str, str], name: str,
                 node_args: list[str]) -> _Child:
    logs = options.out / "logs"
    logs.mkdir(parents=True, exist_ok=True)
    args = [sys.executable, "-m", NODE_MODULES[name], "--ros-args",
            "--params-file", str(options.config)]
    if options.sim_time:
        args += ["-p", "use_sim_time:=true"]
    args += node_args + list(options.extra_ros_args)
    log = (logs / f"{name}.log").open("wb")
    process = subprocess.Popen(args, env=env, stdout=log, stderr=subprocess.STDOUT,
                               stdin=subprocess.DEVNULL, start_new_session=True)
    return _Child(name, process, log)


def _start_children(options: RunOptions, env: dict[str, str],
                    after_plant: Callable[[_Child], None] | None = None) -> list[_Child]:
    state_args = checkpoint_args(options)
    children = []
    for name in options.nodes:
        node_args = list(state_args)
        if name == "plant" and options.sim_time and options.record is not None:
            node_args += ["-p", "plant:sim_time_consumers:=[learner,recorder]"]
        children.append(_start_child(options, env, name, node_args))
        if name == "plant" and after_plant is not None:
            after_plant(children[-1])
    return children


def recorder_args(options: RunOptions) -> list[str]:
    """The recorder's parameters: bag path, storage and the config (for the custom data)."""
    assert options.record is not None
    return ["-p", f"recorder:bag_path:={options.record.absolute()}",
            "-p", f"recorder:storage:={options.storage}",
            "-p", f"recorder:config_path:={Path(options.config).absolute()}"]


def check_record_path(options: RunOptions) -> None:
    """BagError (one line) if the bag cannot be created where ``record`` says."""
    from ham_rc_msgs_py.bag import STORAGES, BagError

    if options.record is None:
        return
    if options.storage not in STORAGES:
        raise BagError(f"--storage must be one of {', '.join(STORAGES)}, got {options.storage!r}")
    path = Path(options.record)
    if path.exists() or path.is_symlink():
        raise BagError(f"{path} exists already; a bag is never overwritten")
    parent = path.absolute().parent
    while not parent.exists() and parent != parent.parent:  # missing parents are created
        parent = parent.parent
    if not parent.is_dir():
        raise BagError(f"cannot create bag {path}: {parent} is not a directory")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise BagError(f"cannot create bag {path}: {parent} is not writable")


def _recorder_ready(progress: _Progress) -> bool:
    """Whether the recorder's /joint_states subscription is visible on the graph."""
    from ham_rc_msgs_py import names

    node = progress.node
    if node is None:
        return False
    try:
        infos = node.get_subscriptions_info_by_topic(names.JOINT_STATES)
    except Exception:  # noqa: BLE001 - the listener is shutting down
        return False
    return any(i.node_name == "recorder" for i in infos)


def _wait_for_recorder(child: _Child, progress: _Progress, interrupted: list[int],
                       log_path: Path) -> RunError | None:
    """Wait until the recorder is up; return why not (the failure) or None."""
    deadline = time.monotonic() + RECORDER_READY_TIMEOUT_S
    while not _recorder_ready(progress):
        if interrupted:
            return RunInterrupted("interrupted")
        if child.process.poll() is not None:
            return RunError(_child_failure(child, log_path))
        if time.monotonic() > deadline:
            return RunError(f"recorder did not subscribe within {RECORDER_READY_TIMEOUT_S:g} s "
                            f"(log: {log_path})")
        time.sleep(0.05)
    return None


def _wait_for_first_sample(recorder: _Child, plant: _Child, interrupted: list[int],
                           log_path: Path, timeout_s: float = RECORDER_READY_TIMEOUT_S) -> None:
    """Real time: wait until the recorder writes /joint_states (DDS matching can take seconds)
    before the learner starts, so that period 1 (which waits for its input) is recorded."""
    from ham_rc_learner.nodes.recorder import FIRST_MESSAGE
    from ham_rc_msgs_py import names

    marker = f"{FIRST_MESSAGE} {names.JOINT_STATES}"
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if interrupted or recorder.process.poll() is not None or plant.process.poll() is not None:
            return  # the main loop reports it
        if any(marker in line for line in _tail(log_path, 1 << 16)):
            return
        time.sleep(0.05)


def _wait_for_recorder_to_catch_up(progress: _Progress, interrupted: list[int],
                                   quiet_s: float = 0.5, timeout_s: float = 10.0) -> None:
    """Sim time: before the plant stops, wait until the recorder's ack has not moved for
    ``quiet_s`` (it has taken every sample the plant published: samples still in the plant's
    writer would be lost when the plant exits)."""
    deadline = time.monotonic() + timeout_s
    while not interrupted and time.monotonic() < deadline:
        with progress.lock:
            quiet = progress.recorder_ack >= 0 and (
                time.monotonic() - progress.recorder_ack_changed >= quiet_s)
        if quiet:
            return
        time.sleep(0.05)


def _child_failure(child: _Child, log_path: Path) -> str:
    text = f"{child.name} exited with status {child.process.returncode} (log: {log_path})"
    if child.name == "recorder":  # its one-line error says what is wrong with the bag
        child.log.flush()
        errors = [line for line in _tail(log_path) if "error" in line.lower()]
        if errors:
            text += f": {errors[-1]}"
    return text


def _tail(path: Path, size: int = 4096) -> list[str]:
    try:
        with open(path, "rb") as f:
            f.seek(max(0, f.seek(0, 2) - size))
            return f.read().decode(errors="replace").splitlines()
    except OSError:
        return []


def _stop_children(children: list[_Child], grace_s: float = 5.0, drain_s: float = 0.5) -> None:
    """SIGINT every child, the recorder last (after the others exited and ``drain_s``)."""
    first = [c for c in children if c.name != "recorder"]
    last = [c for c in children if c.name == "recorder"]
    for group in (first, last):
        if group is last and first and any(c.process.poll() is None for c in last):
            time.sleep(drain_s)  # what the others published last is still on its way
        for child in group:
            if child.process.poll() is None:
                _signal_group(child.process, signal.SIGINT)
        deadline = time.monotonic() + grace_s
        for child in group:
            try:
                child.process.wait(timeout=max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                _signal_group(child.process, signal.SIGKILL)
                child.process.wait()
            child.log.close()


def _signal_group(process: subprocess.Popen, sig: int) -> None:
    try:
        os.killpg(process.pid, sig)
    except ProcessLookupError:
        pass


def _listen(progress: _Progress, on_report: Callable[[PeriodReport], None], stop: threading.Event,
            ready: threading.Event) -> None:
    """Spin a listener node collecting reports and the supervisor's state until ``stop``."""
    import rclpy
    from diagnostic_msgs.msg import DiagnosticStatus
    from std_msgs.msg import UInt64

    from ham_rc_msgs_py import names, qos
    from ham_rc_msgs_py.conversions import MessageError, record_from_msg

    context = rclpy.Context()
    rclpy.init(context=context, args=[])
    node = rclpy.create_node("ham_rc_run", context=context,
                             start_parameter_services=False)
    progress.node = node

    def on_report_msg(msg: DiagnosticStatus) -> None:
        try:
            _, f = record_from_msg(msg)
        except MessageError:
            return
        report = PeriodReport(f["period"], Phase(f["phase"]), f["cost"], f["excess_time_s"], f["t0_s"])
        with progress.lock:
            new = report.period not in progress.reports
            progress.reports[report.period] = report
            progress.max_periods = f["max_periods"]
        if new:
            on_report(report)

    def on_state_msg(msg: DiagnosticStatus) -> None:
        try:
            _, f = record_from_msg(msg)
        except MessageError:
            return
        with progress.lock:
            progress.state = f["state"]
            progress.detail = f["detail"]
            progress.frozen_at = f["frozen_at"]

    node.create_subscription(DiagnosticStatus, names.PERIOD_REPORT, on_report_msg, qos.REPORTS)
    node.create_subscription(DiagnosticStatus, names.SUPERVISOR_STATE, on_state_msg, qos.LATCHED)

    def on_recorder_ack(msg: UInt64) -> None:
        with progress.lock:
            if msg.data != progress.recorder_ack:
                progress.recorder_ack = int(msg.data)
                progress.recorder_ack_changed = time.monotonic()

    node.create_subscription(UInt64, names.ack_topic("recorder"), on_recorder_ack, qos.ACKS)
    executor = rclpy.executors.SingleThreadedExecutor(context=context)
    executor.add_node(node)
    ready.set()
    try:
        while not stop.is_set():
            executor.spin_once(timeout_sec=0.1)
    finally:
        progress.node = None
        node.destroy_node()
        context.try_shutdown()


def run_experiment(options: RunOptions, on_report: Callable[[PeriodReport, int], None]) -> dict:
    """Run the experiment; return the summary. Raises RunError on failure.

    With ``options.record``, raises BagError before starting anything if the bag cannot be
    created there (it exists, or its directory is missing or not writable).
    """
    check_record_path(options)
    options.out.mkdir(parents=True, exist_ok=True)
    env = _environment()
    os.environ.update({k: env[k] for k in ("ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_DOMAIN_ID",
                                             "RMW_IMPLEMENTATION")})
    progress = _Progress()
    stop = threading.Event()
    ready = threading.Event()

    def write(report: PeriodReport) -> None:
        with progress.lock:
            reports = [progress.reports[p] for p in sorted(progress.reports)]
            total = progress.max_periods or 0
        write_periods_csv(options.out / "periods.csv", reports)
        on_report(report, total)

    listener = threading.Thread(target=_listen, args=(progress, write, stop, ready), daemon=True)
    listener.start()
    ready.wait(timeout=10.0)
    started = time.monotonic()
    interrupted: list[int] = []
    previous = {s: signal.signal(s, lambda sig, frame: interrupted.append(sig))
                for s in (signal.SIGINT, signal.SIGTERM)}
    failure: RunError | None = None
    children: list[_Child] = []
    try:
        if options.record is not None:
            recorder = _start_child(options, env, "recorder", recorder_args(options))
            children.append(recorder)
            failure = _wait_for_recorder(recorder, progress, interrupted,
                                         options.out / "logs" / "recorder.log")
        if failure is None:
            def wait_first(plant: _Child) -> None:
                _wait_for_first_sample(children[0], plant, interrupted,
                                       options.out / "logs" / "recorder.log")

            recording_rt = options.record is not None and not options.sim_time
            children += _start_children(options, env, wait_first if recording_rt else None)
        while failure is None:
            with progress.lock:
                done = (progress.max_periods is not None
                        and len(progress.reports) >= progress.max_periods)
                fault = progress.detail if progress.state == "fault" else None
            if done:
                break
            if fault is not None:
                failure = SupervisorFault(f"supervisor fault: {fault} (the arm rests at ū = 0; "
                                          "last good input kept)")
                time.sleep(0.5)  # let the last reports arrive
                break
            if interrupted:
                failure = RunInterrupted("interrupted")
                break
            dead = [c for c in children if c.process.poll() is not None]
            if dead:
                c = dead[0]
                failure = RunError(_child_failure(c, options.out / "logs" / f"{c.name}.log"))
                break
            if options.timeout_s is not None and time.monotonic() - started > options.timeout_s:
                failure = RunError(f"timed out after {options.timeout_s:g} s")
                break
            time.sleep(0.05)
    finally:
        ended_well = failure is None or isinstance(failure, SupervisorFault)
        if options.record is not None and options.sim_time and len(children) > 1 and ended_well:
            _wait_for_recorder_to_catch_up(progress, interrupted)
        _stop_children(children)
        stop.set()
        listener.join(timeout=5.0)
        for s, handler in previous.items():
            signal.signal(s, handler)
    with progress.lock:
        reports = [progress.reports[p] for p in sorted(progress.reports)]
        frozen_at = progress.frozen_at
    if frozen_at is None:
        first_frozen = next((r.period for r in reports if r.phase is Phase.FROZEN), None)
        frozen_at = None if first_frozen is None else first_frozen - 1
    write_periods_csv(options.out / "periods.csv", reports)
    summary = summarize(reports, frozen_at, config=str(options.config), runner="run",
                        sim_time=options.sim_time, nodes=list(options.nodes),
                        ros_domain_id=int(env["ROS_DOMAIN_ID"]),
                        wall_time_s=round(time.monotonic() - started, 3),
                        completed=failure is None,
                        **({} if options.record is None else
                           {"bag": str(options.record), "bag_storage": options.storage}))
    write_summary(options.out / "summary.json", summary)
    if failure is not None:
        raise type(failure)(f"{failure}; kept {options.out}/periods.csv")
    return summary


def parse_nodes(text: str) -> tuple[str, ...]:
    """Parse ``--nodes plant,learner`` (any non-empty subset, no repeats)."""
    nodes = tuple(n.strip() for n in text.split(",") if n.strip())
    unknown = [n for n in nodes if n not in EXPERIMENT_NODES]
    if not nodes or unknown or len(set(nodes)) != len(nodes):
        raise ValueError(f"--nodes takes a comma-separated subset of {', '.join(EXPERIMENT_NODES)}"
                         f", got {text!r}" + (" (record with --record BAG)" if "recorder" in nodes
                                              else ""))
    return nodes
