"""The records of the §3.1 procedure: phases, actions, settings, plans, results, reports.

Plain frozen dataclasses and enums, shared by the procedure (which issues plans and reports),
the learner memory (which turns plans into inputs), the nodes (which send them) and the files
(``periods.csv``, checkpoints). Each converts to plain values and back.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from enum import Enum
from typing import Any

__all__ = [
    "Action",
    "Direction",
    "FreezeReplay",
    "PeriodPlan",
    "PeriodReport",
    "PeriodResult",
    "Perturbation",
    "Phase",
    "ProcedureSettings",
    "StepSize",
    "StopRule",
]


class Phase(str, Enum):
    """What a period is for."""

    BASE = "base"
    PERTURBED = "perturbed"
    FROZEN = "frozen"
    TRIAL = "trial"

    @property
    def judged(self) -> bool:
        """True for periods whose cost the stop rule (10) compares (base and frozen ones)."""
        return self in (Phase.BASE, Phase.FROZEN)


class Action(str, Enum):
    """How a period's input is formed from earlier periods (see ReversalLearner.input_for)."""

    INITIAL = "initial"  # ū = ū_init (Step 0 and after a reset)
    PERTURB = "perturb"  # ū = ū[base] + ε R ∂Γ/∂y(y[base])
    UPDATE = "update"  # ū = ū[base](1 − k_u K) − (K/ε) R(y[perturbed] − y[base])
    REPLAY = "replay"  # ū = ū[base]
    TRIAL = "trial"  # ū = ū[base] + K p, p a descent direction from ∇Γ(ū[base]) (measured step)
    LINE = "line"  # ū = ū[base] + K p[trial], K = t* α measured from the trial (measured step)


class StopRule(str, Enum):
    """What happens when a base period does not lower the cost."""

    PAPER = "paper"
    SAFEGUARDED = "safeguarded"


class Perturbation(str, Enum):
    """How the perturbation size ε is chosen."""

    PAPER = "paper"  # ε as configured (1 in the paper)
    BOUNDED = "bounded"  # ε so that max |ε R ∂Γ/∂y| equals perturbation_amplitude


class StepSize(str, Enum):
    """How the length of each learning step is chosen."""

    FIXED = "fixed"  # K(i), the paper
    MEASURED = "measured"  # a trial period and the exact line search it measures


class Direction(str, Enum):
    """The descent direction of a measured step."""

    STEEPEST = "steepest"
    CONJUGATE = "conjugate"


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
    perturbation: Perturbation = Perturbation.PAPER
    perturbation_amplitude: tuple[float, ...] = (5.0,)
    step_size: StepSize = StepSize.FIXED
    direction: Direction = Direction.STEEPEST
    min_improvement: float = 0.0

    def __post_init__(self) -> None:
        for name in ("gain", "error_bound", "epsilon"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"{name}: must be a positive finite number, got {value!r}")
        if not (math.isfinite(self.gain_decay) and 0 < self.gain_decay <= 1):
            raise ValueError(f"gain_decay: must lie in (0, 1], got {self.gain_decay!r}")
        if not (math.isfinite(self.min_improvement) and 0 <= self.min_improvement < 1):
            raise ValueError(f"min_improvement: must lie in [0, 1), got {self.min_improvement!r}")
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
        object.__setattr__(self, "perturbation", Perturbation(self.perturbation))
        object.__setattr__(self, "step_size", StepSize(self.step_size))
        object.__setattr__(self, "direction", Direction(self.direction))
        amplitude = tuple(float(a) for a in self.perturbation_amplitude)
        if not amplitude or not all(math.isfinite(a) and a > 0 for a in amplitude):
            raise ValueError(
                "perturbation_amplitude: must be one or more positive finite torques, "
                f"got {self.perturbation_amplitude!r}"
            )
        object.__setattr__(self, "perturbation_amplitude", amplitude)
        if self.direction is Direction.CONJUGATE and self.step_size is not StepSize.MEASURED:
            raise ValueError("direction: conjugate needs step_size: measured (a line search)")

    def to_dict(self) -> dict[str, Any]:
        """The settings as plain values (enums by value, tuples as lists)."""
        d = asdict(self)
        for key in ("stop_rule", "freeze_replay", "perturbation", "step_size", "direction"):
            d[key] = getattr(self, key).value
        d["perturbation_amplitude"] = list(self.perturbation_amplitude)
        return d


@dataclass(frozen=True)
class PeriodPlan:
    """What period ``period`` applies; ``error_bound`` is the b of the rest that follows it.

    ``amplitude`` (bounded perturbation: the peak torque per joint, or one for all; empty: use
    ``epsilon``), ``trial`` (the trial period a LINE step follows) and ``conjugate`` (a TRIAL may
    use a conjugate direction) are only set by the modes beyond the paper.
    """

    period: int
    phase: Phase
    action: Action
    base: int | None
    perturbed: int | None
    gain: float
    epsilon: float
    error_bound: float
    trial: int | None = None
    amplitude: tuple[float, ...] = ()
    conjugate: bool = False

    def to_dict(self) -> dict[str, Any]:
        """The plan as plain values (enums by value), for checkpoints and messages."""
        return {
            **asdict(self),
            "phase": self.phase.value,
            "action": self.action.value,
            "amplitude": list(self.amplitude),
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> PeriodPlan:
        """The plan of :meth:`to_dict` (ValueError or KeyError if malformed)."""
        return cls(
            int(d["period"]),
            Phase(d["phase"]),
            Action(d["action"]),
            None if d["base"] is None else int(d["base"]),
            None if d["perturbed"] is None else int(d["perturbed"]),
            float(d["gain"]),
            float(d["epsilon"]),
            float(d["error_bound"]),
            None if d.get("trial") is None else int(d["trial"]),
            tuple(float(a) for a in d.get("amplitude", ())),
            bool(d.get("conjugate", False)),
        )


@dataclass(frozen=True)
class PeriodResult:
    """The learner's verdict on a finished period (cost None when it was incomplete).

    ``step`` is the line-search factor t* the learner measured on a trial period (None else).
    """

    period: int
    cost: float | None
    complete: bool = True
    step: float | None = None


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

    def to_list(self) -> list[Any]:
        return [self.period, self.phase.value, self.cost, self.excess_time_s, self.t0_s]

    @classmethod
    def from_list(cls, v: list[Any]) -> PeriodReport:
        return cls(
            int(v[0]), Phase(v[1]), None if v[2] is None else float(v[2]), float(v[3]), float(v[4])
        )
