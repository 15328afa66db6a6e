"""``ham-rc``: the project's command line (simulate, run, ...).

Every subcommand reports bad input as one line on stderr and exits with status 2; it never
shows a traceback for a user error.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path

from ham_rc_learner.config import ConfigError, load_config
from ham_rc_learner.procedure import PeriodReport

__all__ = ["main", "format_progress"]


class UserError(Exception):
    """A problem with the user's input, reported as one line."""


def format_progress(report: PeriodReport, total: int) -> str:
    """Return the one-line progress of a period: ``period i/N phase cost Δt``."""
    cost = "incomplete" if report.cost is None else f"{report.cost:.6g}"
    return (
        f"period {report.period:>3}/{total}  {report.phase.value:<9}  cost {cost}"
        f"  Δt {report.excess_time_s:.3f} s  t0 {report.t0_s:.3f} s"
    )


def _simulate(args: argparse.Namespace) -> int:
    from ham_rc_learner.twin import simulate, write_results

    config = load_config(args.config)
    total = config["max_periods"]
    started = time.perf_counter()

    def show(report: PeriodReport) -> None:
        if not args.quiet:
            print(format_progress(report, total), flush=True)

    result = simulate(config, on_report=show)
    write_results(result, args.out)
    if result.fault is not None:
        print(f"ham-rc simulate: error: fault: {result.fault}; kept {args.out}/periods.csv",
              file=sys.stderr)
        return 1
    elapsed = time.perf_counter() - started
    summary = result.summary()
    print(
        f"{len(result.reports)} periods in {elapsed:.1f} s; cost {summary['initial_cost']:.6g} → "
        f"{summary['final_cost']:.6g}; frozen at {summary['frozen_at']}; wrote {args.out}/"
    )
    return 0


def _run(args: argparse.Namespace) -> int:
    from ham_rc_learner.run import RunError, RunOptions, parse_nodes, run_experiment

    config = load_config(args.config)  # fail fast, before any process starts
    try:
        nodes = parse_nodes(args.nodes)
    except ValueError as exc:
        raise UserError(str(exc)) from None
    options = RunOptions(config=args.config, out=args.out, sim_time=args.sim_time, nodes=nodes,
                         timeout_s=args.timeout, extra_ros_args=tuple(args.ros_arg or ()),
                         resume=args.resume, record=args.record, storage=args.storage)
    domain = os.environ.get("ROS_DOMAIN_ID", "0")
    discovery = os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    print(f"ham-rc run: {', '.join(nodes)} in ROS domain {domain} ({discovery.lower()} discovery), "
          f"{'sim' if args.sim_time else 'real'} time; logs in {args.out / 'logs'}/", flush=True)

    def show(report: PeriodReport, total: int) -> None:
        if not args.quiet:
            print(format_progress(report, total), flush=True)

    try:
        summary = run_experiment(options, show)
    except RunError as exc:
        print(f"ham-rc run: error: {exc}; kept {args.out}/periods.csv", file=sys.stderr)
        return 130 if str(exc) == "interrupted" else 1
    print(
        f"{summary['periods']} periods in {summary['wall_time_s']:.1f} s; cost "
        f"{summary['initial_cost']:.6g} → {summary['final_cost']:.6g}; frozen at "
        f"{summary['frozen_at']}; wrote {args.out}/"
    )
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="ham-rc",
        description="Repetitive control of Hamiltonian systems by variational symmetry.",
    )
    sub = parser.add_subparsers(dest="command", required=True)
    sim = sub.add_parser("simulate", help="run a whole experiment in-process (offline twin)")
    sim.add_argument("config", type=Path, help="experiment config (a ROS 2 parameter file)")
    sim.add_argument("--out", type=Path, required=True, help="output directory")
    sim.add_argument("--quiet", action="store_true", help="no per-period progress")
    sim.set_defaults(func=_simulate)
    run = sub.add_parser("run", help="run the experiment with plant, learner and supervisor "
                         "as separate ROS 2 processes")
    run.add_argument("config", type=Path, help="experiment config (a ROS 2 parameter file)")
    run.add_argument("--out", type=Path, required=True, help="output directory")
    run.add_argument("--sim-time", action="store_true",
                     help="the plant publishes /clock and runs as fast as the learner keeps up")
    run.add_argument("--nodes", default="plant,learner,supervisor",
                     help="comma-separated subset of plant,learner,supervisor to start here")
    run.add_argument("--timeout", type=float, default=None, help="give up after this many s")
    run.add_argument("--ros-arg", action="append", metavar="ARG",
                     help="extra argument after --ros-args for every node (repeatable), "
                     "e.g. --ros-arg=-p --ros-arg=supervisor:max_periods:=20")
    run.add_argument("--resume", action="store_true",
                     help="continue the experiment from OUT/checkpoints (learner memory and the "
                     "supervisor's state) instead of starting at Step 0")
    run.add_argument("--record", type=Path, metavar="BAG",
                     help="record every project topic into this rosbag2 bag (a new directory)")
    run.add_argument("--storage", choices=("mcap", "sqlite3"), default="mcap",
                     help="storage of the recorded bag (default mcap, as in Jazzy)")
    run.add_argument("--quiet", action="store_true", help="no per-period progress")
    run.set_defaults(func=_run)
    from ham_rc_learner import analysis, bag_cli, play

    analysis.register(sub)
    play.register(sub)
    bag_cli.register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    func: Callable[[argparse.Namespace], int] = args.func
    from ham_rc_learner.analysis import AnalysisError
    from ham_rc_msgs_py.bag import BagError

    try:
        return func(args)
    except (ConfigError, UserError, AnalysisError, BagError) as exc:
        print(f"ham-rc {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"ham-rc {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
