"""What the ``ham-rc`` verbs share: the progress line and the user-input error."""

from __future__ import annotations

from ham_rc_learner.core.procedure import PeriodReport
from ham_rc_msgs_py.errors import HamRcError

__all__ = ["UserError", "format_progress"]


class UserError(HamRcError):
    """A problem with the user's input (exit status 2)."""


def format_progress(report: PeriodReport, total: int) -> str:
    """Return the one-line progress of a period: ``period i/N phase cost Δt``."""
    cost = "incomplete" if report.cost is None else f"{report.cost:.6g}"
    return (
        f"period {report.period:>3}/{total}  {report.phase.value:<9}  cost {cost}"
        f"  Δt {report.excess_time_s:.3f} s  t0 {report.t0_s:.3f} s"
    )
