"""The offline twin: a whole experiment in one process, on the same code as the ROS run.

The plant is driven by the plant node's own :class:`~ham_rc_plant.player.PeriodPlayer`
(sample-exact periods, rest condition ‖x‖ < b, input saturation, watchdog), the learner by
the learner node's :class:`~ham_rc_learner.core.memory.ReversalLearner` and the procedure by the
supervisor's :class:`~ham_rc_learner.core.procedure.RepetitiveProcedure`. Events happen in the
order the distributed sim-time run produces them: the player plays period n; its output buffer
gives the cost; the procedure plans period n + 1, whose input is queued at once; the plant
rests (ū ≡ 0) until ‖x‖ < b, which closes period n's report with Δt (eq. 9); period n + 1
starts at that very sample. The output the learner learns from is the plant's *published*
position (:meth:`~ham_rc_plant.simulator.SampledPlant.measured_position`, sensor noise
included), as the learner node receives it on ``/joint_states``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ham_rc_learner.core.config import ExperimentConfig
from ham_rc_learner.core.procedure import (
    PeriodPlan,
    PeriodReport,
    PeriodResult,
    RepetitiveProcedure,
    plant_fault,
)
from ham_rc_learner.core.results import (
    summarize,
    write_periods_csv,
    write_summary,
    write_trajectories,
)
from ham_rc_msgs_py.errors import HamRcError
from ham_rc_plant.factory import player_from_parameters
from ham_rc_plant.player import Command

__all__ = ["ExperimentResult", "RestTimeout", "simulate", "write_results"]


class RestTimeout(HamRcError):
    """A rest did not reach ‖x‖ < b in time (raised by the baselines' loop; :func:`simulate`
    reports every fault, this one included, in :attr:`ExperimentResult.fault` instead)."""


@dataclass
class ExperimentResult:
    """Reports per period, the freeze period, the per-period signals and any fault."""

    config: ExperimentConfig
    reports: list[PeriodReport] = field(default_factory=list)
    frozen_at: int | None = None
    outputs: dict[int, np.ndarray] = field(default_factory=dict)
    inputs: dict[int, np.ndarray] = field(default_factory=dict)
    fault: str | None = None
    epsilons: dict[int, float] = field(default_factory=dict)  # ε of each perturbed period
    clipped: list[int] = field(default_factory=list)  # periods whose input the plant clipped

    def summary(self) -> dict:
        return summarize(
            self.reports,
            self.frozen_at,
            mode=self.config.mode,
            config=self.config.source,
            runner="simulate",
            fault=self.fault,
            **({"clipped_periods": self.clipped} if self.clipped else {}),
        )


def simulate(
    config: ExperimentConfig,
    on_report: Callable[[PeriodReport], None] | None = None,
    keep_signals: bool = True,
) -> ExperimentResult:
    """Run the experiment of ``config`` to its end and return the reports.

    After a fault (``ExperimentResult.fault``) no period is played any more; the plant rests on
    until its rest ends (at most ``max_rest_s``), so the period played before the fault is
    reported, as the supervisor reports it in the distributed run.
    """
    n = config.n_samples
    player = player_from_parameters(config.values, n)
    plant = player.plant
    if plant.n_joints != config.n_joints:  # pragma: no cover - the factory checks the names
        raise HamRcError(f"the plant has {plant.n_joints} joints, joint_names {config.n_joints}")
    learner = config.learner()
    procedure = RepetitiveProcedure(config.procedure_settings())
    result = ExperimentResult(config)
    rate = config.rate_hz

    def offer(plan: PeriodPlan | None) -> None:
        if plan is not None:
            u = learner.input_for(plan)
            if plan.period in learner.epsilons:
                result.epsilons[plan.period] = learner.epsilons[plan.period]
            if keep_signals:
                result.inputs[plan.period] = u
            player.offer(Command(plan.period, plan.error_bound, u))

    offer(procedure.start())
    y = np.empty((n, plant.n_joints))
    playing: int | None = None
    k = after_fault = 0
    while True:
        due = player.tick(wait_for_command=True)
        for kind, f in player.outbox:
            if kind == "period_started":
                playing, k = f["period"], 0
            elif kind == "rest_ended":
                procedure.on_rest(
                    f["period"],
                    f["start_sample"] / rate,
                    f["end_sample"] / rate,
                    f["ready_sample"] / rate,
                )
            elif kind == "input_clipped":  # learn from the input actually applied
                learner.input_applied(f["period"], f["limit"])
                result.clipped.append(f["period"])
                if keep_signals:
                    result.inputs[f["period"]] = learner.inputs[f["period"]]
            elif (fault := plant_fault(kind, f)) is not None and result.fault is None:
                result.fault = fault[0]
                procedure.on_fault(*fault)
        player.outbox.clear()
        for report in procedure.pop_reports():
            result.reports.append(report)
            if on_report is not None:
                on_report(report)
        if not due:
            break  # the rest after the last period is over and nothing is queued
        if result.fault is not None:  # the plant rests on; the period before is reported
            after_fault += 1
            if after_fault > config.max_rest_samples():
                break
        if playing is not None:
            y[k] = plant.measured_position()  # the position the plant node publishes
            k += 1
        player.advance()
        if playing is not None and player.playing is None:  # the period just ended
            if k == n:
                done = y.copy()
                if keep_signals:
                    result.outputs[playing] = done
                cost = learner.record(playing, done)
                step = learner.line_step(playing)
                offer(procedure.on_period_result(PeriodResult(playing, cost, True, step)))
            playing = None
    result.frozen_at = procedure.frozen_at
    return result


def write_results(result: ExperimentResult, out_dir: Path) -> None:
    """Write ``periods.csv``, ``summary.json`` and ``trajectories.npz`` into ``out_dir``."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    write_periods_csv(out_dir / "periods.csv", result.reports)
    write_summary(out_dir / "summary.json", result.summary())
    write_trajectories(
        out_dir / "trajectories.npz",
        result.config.times(),
        result.config.reference(),
        result.outputs,
        result.inputs,
    )
