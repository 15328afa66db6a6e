"""The repetitive-control procedure of §3.1 (Step 0, Step i(a), Step i(b)) as a state machine.

The machine never touches signals. It decides, period after period, *what* is applied
(a :class:`PeriodPlan` naming earlier periods by number) and keeps the bookkeeping of Table 1
(costs, ``t0``, ``Δt``). A :class:`~ham_rc_learner.core.memory.ReversalLearner` turns plans into
inputs. Events drive it, so the offline twin and the ROS supervisor run the same object:

* :meth:`RepetitiveProcedure.start` — Step 0: the first plan (period 1, base, ū = ū_init);
* :meth:`RepetitiveProcedure.on_period_result` — the cost of a finished period (and whether its
  buffer was complete); returns the next plan, or None when stopped or finished;
* :meth:`RepetitiveProcedure.on_rest` — the rest after a period ended: ``t0``, ``t_L`` and the
  first time τ with ‖x(τ)‖ < b (eq. 8), giving ``Δt = τ − t_L`` (eq. 9);
* commands: stop / resume / reset / freeze / unfreeze and new gain or error bound, which
  apply from the next plan on.

Learning alternates base and perturbed periods: base(ū) → perturbed(ū + εR∂Γ/∂y) → base(ū⁺).
The stop rule (eq. 10) compares successive *base* periods. Two rules are available:

* ``paper``: on the first base period whose cost is not lower than the last accepted one,
  freeze (i_stp) and replay from then on (Step i(b));
* ``safeguarded``: instead back off, K ← β K, and retry the update from the last accepted base
  (its perturbed response is already measured, so a retry costs one base period); freeze only
  after ``max_backoffs`` consecutive failures.

What is replayed after a freeze is ``freeze_replay``: ``stopped`` is the paper's literal
ū(i_stp), the input of the period that triggered the stop; ``best`` is the last accepted one.

Beyond the paper (the paper's behaviour is the default of every setting):

* ``perturbation: bounded``: plans carry a torque amplitude and the learner picks ε per update
  so that the perturbation peaks at it (:func:`~ham_rc_learner.core.laws.bounded_epsilon`);
* ``step_size: measured``: base → perturbed → *trial* → base. The trial plays ``ū + α p`` along
  a descent direction p; the learner measures the exact line-search factor t* from the base and
  trial outputs (:func:`~ham_rc_learner.core.line_search.line_step`) and reports it with the
  trial's cost; the next base plays ``ū + t* α p`` and is judged by the stop rule as any base.
  The first trial step is K(1); each later one is the last accepted step t* α. A trial that
  measures no descent (t* ≤ 0 or no curvature) restarts a conjugate direction along −∇Γ once,
  and is otherwise treated as a rejected base (back-off or freeze);
* ``direction: conjugate`` (with ``measured``): PR+ conjugate directions over the accepted line
  steps (:func:`~ham_rc_learner.core.line_search.conjugate_direction`);
* ``min_improvement`` > 0: a base that lowers the cost by less than this fraction of the last
  accepted cost is accepted and learning freezes on it (perturbed periods disturb the task; once
  a step gains less than that, they no longer pay).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any, NamedTuple

from ham_rc_learner.core.plans import (
    Action,
    Direction,
    FreezeReplay,
    PeriodPlan,
    PeriodReport,
    PeriodResult,
    Perturbation,
    Phase,
    ProcedureSettings,
    StepSize,
    StopRule,
)
from ham_rc_msgs_py.errors import HamRcError

__all__ = [
    "Action",
    "FreezeReplay",
    "PeriodPlan",
    "PeriodReport",
    "PeriodResult",
    "Phase",
    "ProcedureError",
    "ProcedureSettings",
    "RepetitiveProcedure",
    "StopRule",
    "plant_fault",
]


class ProcedureError(HamRcError):
    """An event arrived that the procedure cannot accept in its current state."""


@dataclass
class _Accepted:
    period: int
    cost: float
    perturbed: int | None = None
    line: bool = False  # reached by a measured line step (a conjugate direction may follow)


class _Next(NamedTuple):
    """What the next plan does (gain None: K(i) of the schedule)."""

    phase: Phase
    action: Action
    base: int | None
    perturbed: int | None
    trial: int | None = None
    conjugate: bool = False
    gain: float | None = None


class RepetitiveProcedure:
    """Step 0 / i(a) / i(b) of §3.1 driven by events; see the module docstring."""

    _accepted: _Accepted | None  # the last accepted base period and its cost
    _next: _Next | None  # what the next plan does
    _last_cost: float  # the cost of the last complete period

    def __init__(self, settings: ProcedureSettings) -> None:
        self.settings = settings
        self._reset_learning()
        self.current: PeriodPlan | None = None
        self.finished = False
        self.stopped = False
        self.frozen_at: int | None = None  # i_stp, as a period number
        self._awaiting_result = False
        self._measured_after_fault = False  # the awaited period ended before a fault
        self._requests: list[str] = []
        self._costs: dict[int, float | None] = {}
        self.fault: str | None = None
        self._phases: dict[int, Phase] = {}
        self._rests: dict[int, tuple[float, float]] = {}
        self._reports: list[PeriodReport] = []
        self.history: list[PeriodReport] = []

    # -- saving and restoring (plain values: JSON checkpoints) --------------------------------
    def state_dict(self) -> dict[str, Any]:
        """Everything the procedure knows, as plain values (see :meth:`from_state_dict`)."""
        s = self.settings
        acc = self._accepted
        return {
            "settings": s.to_dict(),
            "current": None if self.current is None else self.current.to_dict(),
            "finished": self.finished,
            "stopped": self.stopped,
            "frozen_at": self.frozen_at,
            "fault": self.fault,
            "awaiting_result": self._awaiting_result,
            "measured_after_fault": self._measured_after_fault,
            "requests": list(self._requests),
            "costs": [[p, c] for p, c in self._costs.items()],
            "phases": [[p, ph.value] for p, ph in self._phases.items()],
            "rests": [[p, t0, dt] for p, (t0, dt) in self._rests.items()],
            "pending_reports": [r.to_list() for r in self._reports],
            "history": [r.to_list() for r in self.history],
            "accepted": None if acc is None else [acc.period, acc.cost, acc.perturbed, acc.line],
            "step": self._step,
            "updates": self._updates,
            "gain_scale": self._gain_scale,
            "backoffs": self._backoffs,
            "last_cost": None if math.isnan(self._last_cost) else self._last_cost,
            "next": None
            if self._next is None
            else [self._next.phase.value, self._next.action.value, *self._next[2:]],
        }

    @classmethod
    def from_state_dict(cls, d: dict[str, Any]) -> RepetitiveProcedure:
        """The procedure of :meth:`state_dict` (ValueError, KeyError, TypeError if malformed)."""
        settings = dict(d["settings"])
        proc = cls(ProcedureSettings(**settings))
        proc.current = None if d["current"] is None else PeriodPlan.from_dict(d["current"])
        proc.finished, proc.stopped = bool(d["finished"]), bool(d["stopped"])
        proc.frozen_at, proc.fault = d["frozen_at"], d["fault"]
        proc._awaiting_result = bool(d["awaiting_result"])
        proc._measured_after_fault = bool(d["measured_after_fault"])
        proc._requests = [str(r) for r in d["requests"]]
        proc._costs = {int(p): None if c is None else float(c) for p, c in d["costs"]}
        proc._phases = {int(p): Phase(ph) for p, ph in d["phases"]}
        proc._rests = {int(p): (float(t0), float(dt)) for p, t0, dt in d["rests"]}
        proc._reports = [PeriodReport.from_list(r) for r in d["pending_reports"]]
        proc.history = [PeriodReport.from_list(r) for r in d["history"]]
        acc = d["accepted"]
        proc._accepted = (
            None
            if acc is None
            else _Accepted(int(acc[0]), float(acc[1]), acc[2], len(acc) > 3 and bool(acc[3]))
        )
        proc._step = None if d.get("step") is None else float(d["step"])
        proc._updates, proc._backoffs = int(d["updates"]), int(d["backoffs"])
        proc._gain_scale = float(d["gain_scale"])
        proc._last_cost = math.nan if d["last_cost"] is None else float(d["last_cost"])
        nxt = d["next"]
        proc._next = None if nxt is None else _Next(Phase(nxt[0]), Action(nxt[1]), *nxt[2:])
        return proc

    # -- tuning ----------------------------------------------------------------------------
    def update_settings(self, **changes: Any) -> None:
        """Replace settings (validated); they apply from the next plan on."""
        self.settings = replace(self.settings, **changes)

    # -- commands --------------------------------------------------------------------------
    def stop(self) -> None:
        """Stop issuing plans after the current period (the plant rests at ū = 0)."""
        self.stopped = True

    def resume(self) -> PeriodPlan | None:
        """Resume after :meth:`stop` or a fault; return the plan to apply now if one is due."""
        self.stopped = False
        self.fault = None
        if self.current is None or self._awaiting_result or self.finished:
            return None
        return self._issue_next()

    def reset(self) -> None:
        """Go back to Step 0 at the next period: ū = ū_init, learning history forgotten."""
        self._requests.append("reset")

    def freeze(self) -> None:
        """Stop learning at the next period and replay the last accepted input."""
        self._requests.append("freeze")

    def unfreeze(self) -> None:
        """Resume learning at the next period from the input being replayed."""
        self._requests.append("unfreeze")

    def on_fault(self, reason: str, period: int | None = None, aborted: bool = True) -> None:
        """A fault (divergence, rejected input, lost node): stop learning, keep what was learned.

        No further plan is issued (the plant rests at ū = 0, held by its PD pre-feedback). The
        last accepted input stays the base; :meth:`resume` then replays it with learning frozen
        (``freeze_replay`` does not apply: after a fault only the last *accepted* input is safe).

        ``period`` is the period the fault concerns and ``aborted`` whether it was cut short.
        If the awaited period is a later one, it was planned but never played: it is dropped
        unreported. If it is that period and it was played to its end (a rest timeout after
        it), its result is still awaited and reported with its cost, but not learned from.
        Otherwise (aborted, or unknown) the awaited period is reported without a cost.
        """
        self.fault = reason
        self.stopped = True
        cur = self.current
        self._measured_after_fault = False
        if self._awaiting_result and cur is not None:
            if period is not None and cur.period == period and not aborted:
                self._measured_after_fault = True  # its result is on its way
            elif period is not None and cur.period > period:
                self._awaiting_result = False  # never played: no report
            else:
                self._awaiting_result = False
                self._costs[cur.period] = None
                self._phases[cur.period] = cur.phase
        base = self._accepted.period if self._accepted is not None else None
        self._next = _Next(
            Phase.FROZEN, Action.REPLAY if base is not None else Action.INITIAL, base, None
        )
        self._requests.clear()
        self.frozen_at = self.current.period if self.current is not None else None

    @property
    def is_frozen(self) -> bool:
        return self.current is not None and self.current.phase is Phase.FROZEN

    # -- events ----------------------------------------------------------------------------
    def start(self) -> PeriodPlan:
        """Step 0: the state is stationary; period 1 applies ū_init."""
        if self.current is not None:
            raise ProcedureError("start: the procedure has already started")
        return self._issue(self._initial_plan(1))

    def on_period_result(self, result: PeriodResult) -> PeriodPlan | None:
        """Take the cost of the current period; return the next plan (None: stopped/finished)."""
        plan = self.current
        if plan is None or not self._awaiting_result or result.period != plan.period:
            expected = plan.period if plan is not None and self._awaiting_result else None
            raise ProcedureError(
                f"result for period {result.period} unexpected (awaiting {expected})"
            )
        if result.complete and (result.cost is None or not math.isfinite(result.cost)):
            raise ProcedureError(f"period {result.period}: cost is not finite ({result.cost!r})")
        self._awaiting_result = False
        self._costs[plan.period] = result.cost if result.complete else None
        self._phases[plan.period] = plan.phase
        self._collect(plan.period)
        if self._measured_after_fault:  # reported, not learned from
            self._measured_after_fault = False
            return None if self.stopped or self.finished else self._issue_next()
        if result.complete:
            assert result.cost is not None  # checked above
            self._last_cost = result.cost
            self._judge(plan, result.cost, result.step)
        else:
            # An incomplete period teaches nothing: the same step is repeated.
            measured = plan.action in (Action.TRIAL, Action.LINE)
            self._next = _Next(
                plan.phase,
                plan.action,
                plan.base,
                plan.perturbed,
                plan.trial,
                plan.conjugate,
                plan.gain if measured else None,
            )
        if plan.period >= self.settings.max_periods:
            self.finished = True
            return None
        if self.stopped:
            return None
        return self._issue_next()

    def on_rest(self, period: int, t0_s: float, end_s: float, ready_s: float) -> None:
        """Record the rest after ``period``: it ran on [t0, t_L) and ‖x‖ < b first at τ."""
        if ready_s < end_s:
            raise ProcedureError(f"period {period}: τ = {ready_s} precedes t_L = {end_s}")
        self._rests[period] = (t0_s, ready_s - end_s)
        self._collect(period)

    def pop_reports(self) -> list[PeriodReport]:
        """Return the reports completed since the last call, in period order."""
        out, self._reports = self._reports, []
        return out

    # -- internals -------------------------------------------------------------------------
    def _reset_learning(self) -> None:
        self._accepted = None
        self._updates = 0  # i: accepted updates so far
        self._gain_scale = 1.0
        self._backoffs = 0
        self._last_cost = math.nan
        self._next = None
        self._step: float | None = None  # the last accepted measured step t* α

    def _collect(self, period: int) -> None:
        if period in self._costs and period in self._rests:
            t0, dt = self._rests.pop(period)
            report = PeriodReport(period, self._phases[period], self._costs.pop(period), dt, t0)
            self._reports.append(report)
            self.history.append(report)

    def _gain(self) -> float:
        s = self.settings
        # The i-th update (i = accepted updates so far + 1) gets K(i) = gain · decay^(i − 1).
        return s.gain * s.gain_decay**self._updates * self._gain_scale

    def _trial_gain(self) -> float:
        return self._step if self._step is not None else self._gain()

    def _judge(self, plan: PeriodPlan, cost: float, step: float | None = None) -> None:
        """Decide what follows ``plan`` given its cost (Step i(a) and the stop rule (10))."""
        s = self.settings
        acc = self._accepted
        if plan.phase is Phase.FROZEN:
            self._next = _Next(Phase.FROZEN, plan.action, plan.base, None)
        elif plan.phase is Phase.PERTURBED:
            assert acc is not None
            acc.perturbed = plan.period
            if s.step_size is StepSize.MEASURED:
                conjugate = s.direction is Direction.CONJUGATE and acc.line
                self._next = _Next(
                    Phase.TRIAL,
                    Action.TRIAL,
                    acc.period,
                    plan.period,
                    None,
                    conjugate,
                    self._trial_gain(),
                )
            else:
                self._next = _Next(Phase.BASE, Action.UPDATE, acc.period, plan.period)
        elif plan.phase is Phase.TRIAL:
            assert acc is not None
            if step is not None and math.isfinite(step) and step > 0:
                self._next = _Next(
                    Phase.BASE,
                    Action.LINE,
                    acc.period,
                    acc.perturbed,
                    plan.period,
                    False,
                    step * plan.gain,
                )
            elif plan.conjugate:  # the conjugate direction does not descend: restart along −∇Γ
                self._next = _Next(
                    Phase.TRIAL, Action.TRIAL, acc.period, acc.perturbed, None, False, plan.gain
                )
            else:  # no descent measured along −∇Γ: as a rejected base
                self._reject(plan)
        elif acc is None or cost < acc.cost:
            if acc is not None:
                self._updates += 1
            line = plan.action is Action.LINE
            if line:
                self._step = plan.gain
            converged = acc is not None and cost > (1.0 - s.min_improvement) * acc.cost
            self._accepted = _Accepted(plan.period, cost, line=line)
            self._backoffs = 0
            if converged and s.min_improvement > 0:  # accepted, but learning no longer pays
                self.frozen_at = plan.period
                self._next = _Next(Phase.FROZEN, Action.REPLAY, plan.period, None)
            else:
                self._next = _Next(Phase.PERTURBED, Action.PERTURB, plan.period, None)
        else:
            self._reject(plan)

    def _reject(self, plan: PeriodPlan) -> None:
        """A base did not lower the cost (or a trial measured no descent): back off or freeze."""
        s = self.settings
        acc = self._accepted
        assert acc is not None
        if s.stop_rule is StopRule.SAFEGUARDED and self._backoffs < s.max_backoffs:
            self._backoffs += 1
            if s.step_size is StepSize.MEASURED:  # a shorter trial along −∇Γ, same gradient
                self._step = self._trial_gain() * s.backoff_factor
                self._next = _Next(
                    Phase.TRIAL, Action.TRIAL, acc.period, acc.perturbed, None, False, self._step
                )
            else:
                self._gain_scale *= s.backoff_factor
                self._next = _Next(Phase.BASE, Action.UPDATE, acc.period, acc.perturbed)
        else:
            self.frozen_at = plan.period
            stopped = s.freeze_replay is FreezeReplay.STOPPED and plan.phase is Phase.BASE
            replay = plan.period if stopped else acc.period
            self._next = _Next(Phase.FROZEN, Action.REPLAY, replay, None)

    def _apply_requests(self, last: PeriodPlan) -> None:
        for request in self._requests:
            if request == "reset":
                self._reset_learning()
                self.frozen_at = None
                self._next = _Next(Phase.BASE, Action.INITIAL, None, None)
            elif (
                request == "freeze" and self._next is not None and self._next[0] is not Phase.FROZEN
            ):
                base = self._accepted.period if self._accepted is not None else None
                action = Action.REPLAY if base is not None else Action.INITIAL
                self.frozen_at = last.period
                self._next = _Next(Phase.FROZEN, action, base, None)
            elif request == "unfreeze" and self._next is not None and self._next[0] is Phase.FROZEN:
                # The replayed input, just measured, becomes the accepted base.
                self.frozen_at = None
                self._accepted = _Accepted(last.period, self._last_cost)
                self._backoffs = 0
                self._gain_scale = 1.0
                self._step = None
                self._next = _Next(Phase.PERTURBED, Action.PERTURB, last.period, None)
        self._requests.clear()

    def _issue_next(self) -> PeriodPlan:
        last = self.current
        assert last is not None and self._next is not None
        self._apply_requests(last)
        nxt = self._next
        if nxt.gain is not None:
            gain = nxt.gain
        else:
            gain = self._gain() if nxt.action is Action.UPDATE else 0.0
        plan = PeriodPlan(
            period=last.period + 1,
            phase=nxt.phase,
            action=nxt.action,
            base=nxt.base,
            perturbed=nxt.perturbed,
            gain=gain,
            epsilon=self.settings.epsilon,
            error_bound=self.settings.error_bound,
            trial=nxt.trial,
            amplitude=self._amplitude() if nxt.action is Action.PERTURB else (),
            conjugate=nxt.conjugate,
        )
        return self._issue(plan)

    def _amplitude(self) -> tuple[float, ...]:
        s = self.settings
        return s.perturbation_amplitude if s.perturbation is Perturbation.BOUNDED else ()

    def _initial_plan(self, period: int) -> PeriodPlan:
        return PeriodPlan(
            period=period,
            phase=Phase.BASE,
            action=Action.INITIAL,
            base=None,
            perturbed=None,
            gain=0.0,
            epsilon=self.settings.epsilon,
            error_bound=self.settings.error_bound,
        )

    def _issue(self, plan: PeriodPlan) -> PeriodPlan:
        self.current = plan
        self._awaiting_result = True
        return plan


def plant_fault(kind: str, fields: dict[str, Any]) -> tuple[str, int | None, bool] | None:
    """The fault a plant event means for the procedure, as ``on_fault``'s arguments, or None.

    A watchdog (a period aborted, or a rest too long) and a refused input (``input_refused``)
    are faults; a clipped input (``input_clipped``, its own event kind) is not: it is played,
    saturated.
    """
    if kind == "watchdog":
        return fields["reason"], fields["period"], bool(fields["aborted"])
    if kind == "input_refused":
        return fields["reason"], fields["period"], True
    return None
