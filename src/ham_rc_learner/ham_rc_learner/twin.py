"""The offline twin: a whole experiment in one process, on the same core as the ROS run.

Event order is the one the distributed run produces: the plant plays period n, the learner
records its output and reports the cost, the procedure plans period n + 1, the plant rests
(ū ≡ 0) until ‖x‖ < b (eq. 8), which closes period n's report with Δt (eq. 9), and period
n + 1 starts at that very sample.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ham_rc_learner.config import ExperimentConfig
from ham_rc_learner.learner import ReversalLearner
from ham_rc_learner.procedure import PeriodReport, PeriodResult, RepetitiveProcedure
from ham_rc_learner.results import summarize, write_periods_csv, write_summary, write_trajectories

__all__ = ["RestTimeout", "ExperimentResult", "simulate", "write_results"]


class RestTimeout(RuntimeError):
    """The state did not return within b after a period in the allowed rest time."""


@dataclass
class ExperimentResult:
    """Reports per period, the freeze period, and the per-period signals."""

    config: ExperimentConfig
    reports: list[PeriodReport] = field(default_factory=list)
    frozen_at: int | None = None
    outputs: dict[int, np.ndarray] = field(default_factory=dict)
    inputs: dict[int, np.ndarray] = field(default_factory=dict)

    def summary(self) -> dict:
        return summarize(self.reports, self.frozen_at, mode=self.config.mode,
                         config=self.config.source, runner="simulate")


def simulate(
    config: ExperimentConfig,
    on_report: Callable[[PeriodReport], None] | None = None,
    keep_signals: bool = True,
) -> ExperimentResult:
    """Run the experiment of ``config`` to its end and return the reports."""
    plant = config.plant()
    learner = ReversalLearner(config.cost(), config.n_samples)
    procedure = RepetitiveProcedure(config.procedure_settings())
    result = ExperimentResult(config)
    rate = config.rate_hz
    max_rest = config.max_rest_samples()
    plan = procedure.start()
    while plan is not None:
        u = learner.input_for(plan)
        t0 = plant.time
        y = plant.run(u)
        end = plant.time
        if keep_signals:
            result.outputs[plan.period] = y
            result.inputs[plan.period] = u
        cost = learner.record(plan.period, y)
        next_plan = procedure.on_period_result(PeriodResult(plan.period, cost, True))
        waited = plant.rest_until(plan.error_bound, max_rest)
        if waited is None:
            raise RestTimeout(
                f"period {plan.period}: ‖x‖ did not fall below b = {plan.error_bound} "
                f"within {max_rest / rate:g} s"
            )
        procedure.on_rest(plan.period, t0, end, plant.time)
        for report in procedure.pop_reports():
            result.reports.append(report)
            if on_report is not None:
                on_report(report)
        plan = next_plan
    result.frozen_at = procedure.frozen_at
    return result


def write_results(result: ExperimentResult, out_dir: Path) -> None:
    """Write ``periods.csv``, ``summary.json`` and ``trajectories.npz`` into ``out_dir``."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    write_periods_csv(out_dir / "periods.csv", result.reports)
    write_summary(out_dir / "summary.json", result.summary())
    write_trajectories(out_dir / "trajectories.npz", result.config.times(), result.config.reference(),
                       result.outputs, result.inputs)
