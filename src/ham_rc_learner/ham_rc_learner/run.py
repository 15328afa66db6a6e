"""``ham-rc run``: the distributed experiment, each node a separate process.

Starts the selected nodes (plant, learner, supervisor) as child processes, each loading the
config with ``--ros-args --params-file``, listens to the supervisor's period reports over ROS,
prints progress, and writes ``periods.csv`` and ``summary.json`` from those reports (not
recomputed here). Children are stopped on completion, on Ctrl-C / SIGTERM, and as soon as one
of them dies; the exit status says which of these happened.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO

from ham_rc_learner.procedure import Phase, PeriodReport
from ham_rc_learner.results import summarize, write_periods_csv, write_summary

__all__ = ["NODE_MODULES", "RunError", "RunOptions", "run_experiment"]

#: Executable module of each node (``python -m <module>`` is what ``ros2 run`` starts).
NODE_MODULES = {
    "plant": "ham_rc_plant.node",
    "learner": "ham_rc_learner.learner_node",
    "supervisor": "ham_rc_learner.supervisor_node",
}


class RunError(RuntimeError):
    """The distributed run failed (a child died, a timeout); the message says how."""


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


def _start_children(options: RunOptions, env: dict[str, str]) -> list[_Child]:
    logs = options.out / "logs"
    logs.mkdir(parents=True, exist_ok=True)
    state_args = checkpoint_args(options)
    children = []
    for name in options.nodes:
        args = [sys.executable, "-m", NODE_MODULES[name], "--ros-args",
                "--params-file", str(options.config)]
        if options.sim_time:
            args += ["-p", "use_sim_time:=true"]
        args += state_args + list(options.extra_ros_args)
        log = (logs / f"{name}.log").open("wb")
        process = subprocess.Popen(args, env=env, stdout=log, stderr=subprocess.STDOUT,
                                   stdin=subprocess.DEVNULL, start_new_session=True)
        children.append(_Child(name, process, log))
    return children


def _stop_children(children: list[_Child], grace_s: float = 5.0) -> None:
    for child in children:
        if child.process.poll() is None:
            _signal_group(child.process, signal.SIGINT)
    deadline = time.monotonic() + grace_s
    for child in children:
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

    from ham_rc_msgs_py import names, qos
    from ham_rc_msgs_py.conversions import MessageError, record_from_msg

    context = rclpy.Context()
    rclpy.init(context=context, args=[])
    node = rclpy.create_node("ham_rc_run", context=context,
                             start_parameter_services=False)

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
    executor = rclpy.executors.SingleThreadedExecutor(context=context)
    executor.add_node(node)
    ready.set()
    try:
        while not stop.is_set():
            executor.spin_once(timeout_sec=0.1)
    finally:
        node.destroy_node()
        context.try_shutdown()


def run_experiment(options: RunOptions, on_report: Callable[[PeriodReport, int], None]) -> dict:
    """Run the experiment; return the summary. Raises RunError on failure."""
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
    children = _start_children(options, env)
    started = time.monotonic()
    interrupted: list[int] = []
    previous = {s: signal.signal(s, lambda sig, frame: interrupted.append(sig))
                for s in (signal.SIGINT, signal.SIGTERM)}
    failure: str | None = None
    try:
        while True:
            with progress.lock:
                done = (progress.max_periods is not None
                        and len(progress.reports) >= progress.max_periods)
                fault = progress.detail if progress.state == "fault" else None
            if done:
                break
            if fault is not None:
                failure = f"supervisor fault: {fault} (the arm rests at ū = 0; last good input kept)"
                time.sleep(0.5)  # let the last reports arrive
                break
            if interrupted:
                failure = "interrupted"
                break
            dead = [c for c in children if c.process.poll() is not None]
            if dead:
                c = dead[0]
                failure = (f"{c.name} exited with status {c.process.returncode} "
                           f"(log: {options.out / 'logs' / (c.name + '.log')})")
                break
            if options.timeout_s is not None and time.monotonic() - started > options.timeout_s:
                failure = f"timed out after {options.timeout_s:g} s"
                break
            time.sleep(0.05)
    finally:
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
                        completed=failure is None)
    write_summary(options.out / "summary.json", summary)
    if failure is not None:
        raise RunError(failure)
    return summary


def parse_nodes(text: str) -> tuple[str, ...]:
    """Parse ``--nodes plant,learner`` (any non-empty subset, no repeats)."""
    nodes = tuple(n.strip() for n in text.split(",") if n.strip())
    unknown = [n for n in nodes if n not in NODE_MODULES]
    if not nodes or unknown or len(set(nodes)) != len(nodes):
        raise ValueError(f"--nodes takes a comma-separated subset of {', '.join(NODE_MODULES)}, "
                         f"got {text!r}")
    return nodes


def sequence_arg(values: Sequence[str] | None) -> tuple[str, ...]:
    return tuple(values or ())
