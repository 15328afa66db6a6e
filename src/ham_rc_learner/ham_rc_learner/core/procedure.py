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
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from enum import Enum
from typing import Any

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
]


class ProcedureError(HamRcError):
    """An event arrived that the procedure cannot accept in its current state."""


class Phase(str, Enum):
    """What a period is for."""

    BASE = "base"
    PERTURBED = "perturbed"
    FROZEN = "frozen"


class Action(str, Enum):
    """How a period's input is formed from earlier periods (see ReversalLearner.input_for)."""

    INITIAL = "initial"  # ū = ū_init (Step 0 and after a reset)
    PERTURB = "perturb"  # ū = ū[base] + ε R ∂Γ/∂y(y[base])
    UPDATE = "update"  # ū = ū[base](1 − k_u K) − (K/ε) R(y[perturbed] − y[base])
    REPLAY = "replay"  # ū = ū[base]


class StopRule(str, Enum):
    """What happens when a base period does not lower the cost."""

    PAPER = "paper"
    SAFEGUARDED = "safeguarded"


class FreezeReplay(str, Enum):
    """Which input is replayed once learning is frozen."""

    STOPPED = "stopped"
    BEST = "best"


@dataclass(frozen=True)
class ProcedureSettings:
    """Parameters of the procedure; all are checked on construction.

    ``gain_decay`` schedules the gain: ``K(i) = gain · gain_decay**(i − 1)`` for the i-th
    update (1.0 keeps K constant, as in the paper).
    """

    gain: float
    error_bound: float
    epsilon: float = 1.0
    max_periods: int = 60
    gain_decay: float = 1.0
    stop_rule: StopRule = StopRule.PAPER
    freeze_replay: FreezeReplay = FreezeReplay.STOPPED
    backoff_factor: float = 0.5
    max_backoffs: int = 3

    def __post_init__(self) -> None:
        for name in ("gain", "error_bound", "epsilon"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"{name}: must be a positive finite number, got {value!r}")
        if not (math.isfinite(self.gain_decay) and 0 < self.gain_decay <= 1):
            raise ValueError(f"gain_decay: must lie in (0, 1], got {self.gain_decay!r}")
        if not (math.isfinite(self.backoff_factor) and 0 < self.backoff_factor < 1):
            raise ValueError(f"backoff_factor: must lie in (0, 1), got {self.backoff_factor!r}")
        if not (isinstance(self.max_periods, int) and self.max_periods >= 1):
            raise ValueError(f"max_periods: must be a whole number >= 1, got {self.max_periods!r}")
        if not (isinstance(self.max_backoffs, int) and self.max_backoffs >= 0):
            raise ValueError(
                f"max_backoffs: must be a whole number >= 0, got {self.max_backoffs!r}"
            )
        object.__setattr__(self, "stop_rule", StopRule(self.stop_rule))
        object.__setattr__(self, "freeze_replay", FreezeReplay(self.freeze_replay))


@dataclass(frozen=True)
class PeriodPlan:
    """What period ``period`` applies; ``error_bound`` is the b of the rest that follows it."""

    period: int
    phase: Phase
    action: Action
    base: int | None
    perturbed: int | None
    gain: float
    epsilon: float
    error_bound: float


@dataclass(frozen=True)
class PeriodResult:
    """The learner's verdict on a finished period (cost None when it was incomplete)."""

    period: int
    cost: float | None
    complete: bool = True


@dataclass(frozen=True)
class PeriodReport:
    """One row of ``periods.csv``: period, phase, cost, Δt (eq. 9) and t0.

    ``cost`` is None for a period whose buffer was incomplete (it was not learned from).
    """

    period: int
    phase: Phase
    cost: float | None
    excess_time_s: float
    t0_s: float


@dataclass
class _Accepted:
    period: int
    cost: float
    perturbed: int | None = None


class RepetitiveProcedure:
    """Step 0 / i(a) / i(b) of §3.1 driven by events; see the module docstring."""

    _accepted: _Accepted | None  # the last accepted base period and its cost
    _next: tuple[Phase, Action, int | None, int | None] | None  # what the next plan does
    _last_cost: float  # the cost of the last complete period

    def __init__(self, settings: ProcedureSettings) -> None:
        self.settings = settings
        self._reset_learning()
        self.current: PeriodPlan | None = None
        self.finished = False
        self.stopped = False
        self.frozen_at: int | None = None  # i_stp, as a period number
        self._awaiting_result = False
        self._requests: list[str] = []
        self._costs: dict[int, float | None] = {}
        self.fault: str | None = None
        self._phases: dict[int, Phase] = {}
        self._rests: dict[int, tuple[float, float]] = {}
        self._reports: list[PeriodReport] = []
        self.history: list[PeriodReport] = []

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

    def on_fault(self, reason: str) -> None:
        """A fault (divergence, rejected input, lost node): stop learning, keep what was learned.

        No further plan is issued (the plant rests at ū = 0, held by its PD pre-feedback). The
        last accepted input stays the base; :meth:`resume` then replays it with learning frozen
        (``freeze_replay`` does not apply: after a fault only the last *accepted* input is safe).
        A period whose result is still awaited is dropped.
        """
        self.fault = reason
        self.stopped = True
        if self._awaiting_result and self.current is not None:
            self._awaiting_result = False
            self._costs[self.current.period] = None
            self._phases[self.current.period] = self.current.phase
        base = self._accepted.period if self._accepted is not None else None
        self._next = (
            Phase.FROZEN,
            Action.REPLAY if base is not None else Action.INITIAL,
            base,
            None,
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
        if result.complete:
            assert result.cost is not None  # checked above
            self._last_cost = result.cost
            self._judge(plan, result.cost)
        else:
            # An incomplete period teaches nothing: the same step is repeated.
            self._next = (plan.phase, plan.action, plan.base, plan.perturbed)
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

    def _collect(self, period: int) -> None:
        if period in self._costs and period in self._rests:
            t0, dt = self._rests.pop(period)
            report = PeriodReport(period, self._phases[period], self._costs.pop(period), dt, t0)
            self._reports.append(report)
            self.history.append(report)

    def _gain(self) -> float:
        s = self.settings
        return s.gain * s.gain_decay ** max(self._updates - 1, 0) * self._gain_scale

    def _judge(self, plan: PeriodPlan, cost: float) -> None:
        """Decide what follows ``plan`` given its cost (Step i(a) and the stop rule (10))."""
        s = self.settings
        if plan.phase is Phase.FROZEN:
            self._next = (Phase.FROZEN, plan.action, plan.base, None)
        elif plan.phase is Phase.PERTURBED:
            assert self._accepted is not None
            self._accepted.perturbed = plan.period
            self._next = (Phase.BASE, Action.UPDATE, self._accepted.period, plan.period)
        elif self._accepted is None or cost < self._accepted.cost:
            if self._accepted is not None:
                self._updates += 1
            self._accepted = _Accepted(plan.period, cost)
            self._backoffs = 0
            self._next = (Phase.PERTURBED, Action.PERTURB, plan.period, None)
        elif s.stop_rule is StopRule.SAFEGUARDED and self._backoffs < s.max_backoffs:
            self._backoffs += 1
            self._gain_scale *= s.backoff_factor
            acc = self._accepted
            self._next = (Phase.BASE, Action.UPDATE, acc.period, acc.perturbed)
        else:
            self.frozen_at = plan.period
            replay = (
                plan.period if s.freeze_replay is FreezeReplay.STOPPED else self._accepted.period
            )
            self._next = (Phase.FROZEN, Action.REPLAY, replay, None)

    def _apply_requests(self, last: PeriodPlan) -> None:
        for request in self._requests:
            if request == "reset":
                self._reset_learning()
                self.frozen_at = None
                self._next = (Phase.BASE, Action.INITIAL, None, None)
            elif (
                request == "freeze" and self._next is not None and self._next[0] is not Phase.FROZEN
            ):
                base = self._accepted.period if self._accepted is not None else None
                action = Action.REPLAY if base is not None else Action.INITIAL
                self.frozen_at = last.period
                self._next = (Phase.FROZEN, action, base, None)
            elif request == "unfreeze" and self._next is not None and self._next[0] is Phase.FROZEN:
                # The replayed input, just measured, becomes the accepted base.
                self.frozen_at = None
                self._accepted = _Accepted(last.period, self._last_cost)
                self._backoffs = 0
                self._gain_scale = 1.0
                self._next = (Phase.PERTURBED, Action.PERTURB, last.period, None)
        self._requests.clear()

    def _issue_next(self) -> PeriodPlan:
        last = self.current
        assert last is not None and self._next is not None
        self._apply_requests(last)
        phase, action, base, perturbed = self._next
        plan = PeriodPlan(
            period=last.period + 1,
            phase=phase,
            action=action,
            base=base,
            perturbed=perturbed,
            gain=self._gain() if action is Action.UPDATE else 0.0,
            epsilon=self.settings.epsilon,
            error_bound=self.settings.error_bound,
        )
        return self._issue(plan)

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
