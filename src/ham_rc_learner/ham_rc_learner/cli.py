"""``ham-rc``: the project's command line (simulate, run, ...).

Every subcommand reports bad input as one line on stderr and exits with status 2; it never
shows a traceback for a user error.
"""

from __future__ import annotations

import argparse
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
    return (
        f"period {report.period:>3}/{total}  {report.phase.value:<9}  cost {report.cost:.6g}"
        f"  Δt {report.excess_time_s:.3f} s  t0 {report.t0_s:.3f} s"
    )


def _simulate(args: argparse.Namespace) -> int:
    from ham_rc_learner.twin import RestTimeout, simulate, write_results

    config = load_config(args.config)
    total = config["max_periods"]
    started = time.perf_counter()

    def show(report: PeriodReport) -> None:
        if not args.quiet:
            print(format_progress(report, total), flush=True)

    try:
        result = simulate(config, on_report=show)
    except RestTimeout as exc:
        raise UserError(str(exc)) from None
    write_results(result, args.out)
    elapsed = time.perf_counter() - started
    summary = result.summary()
    print(
        f"{len(result.reports)} periods in {elapsed:.1f} s; cost {summary['initial_cost']:.6g} → "
        f"{summary['final_cost']:.6g}; frozen at {summary['frozen_at']}; wrote {args.out}/"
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
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    func: Callable[[argparse.Namespace], int] = args.func
    try:
        return func(args)
    except (ConfigError, UserError) as exc:
        print(f"ham-rc {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"ham-rc {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
