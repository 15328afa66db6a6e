"""The learner's memory: turns a :class:`PeriodPlan` into an input and records outputs.

A plan names earlier periods by number (its ``base`` and ``perturbed`` periods); the learner
keeps the inputs it produced and the outputs it measured for the periods that later plans may
still name, and applies the reversal-based law of :mod:`ham_rc_learner.core.laws` to them.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ham_rc_learner.core.laws import ReversalCost, perturbed_input, updated_input
from ham_rc_learner.core.plans import Action, PeriodPlan
from ham_rc_msgs_py.errors import HamRcError

__all__ = ["LearnerError", "ReversalLearner"]


class LearnerError(HamRcError):
    """A plan names data the learner does not have, or a buffer has the wrong shape."""


class ReversalLearner:
    """Inputs and outputs of recent periods, and the law that combines them.

    :param cost: the cost Γ (tracking (26) or optimal (28)) on the period grid.
    :param n_samples: samples per period, ``N = L · rate``.
    :param initial_input: ū_init of Step 0 (default ū ≡ 0).
    :param keep: how many of the most recent periods are kept besides those the current plan
        names (older ones are dropped: plans only ever name recent or referenced periods).
    """

    def __init__(
        self,
        cost: ReversalCost,
        n_samples: int,
        initial_input: np.ndarray | None = None,
        keep: int = 4,
    ) -> None:
        self.cost = cost
        self.n_samples = int(n_samples)
        shape = (self.n_samples, 2)
        self.initial_input = (
            np.zeros(shape) if initial_input is None else np.array(initial_input, dtype=float)
        )
        if self.initial_input.shape != shape:
            raise LearnerError(f"initial input must have shape {shape}")
        self.keep = keep
        self.inputs: dict[int, np.ndarray] = {}
        self.outputs: dict[int, np.ndarray] = {}
        self._plan: PeriodPlan | None = None

    def input_for(self, plan: PeriodPlan) -> np.ndarray:
        """Return (and remember) the feed-forward input ū of ``plan.period``."""
        if plan.action is Action.INITIAL:
            u = self.initial_input.copy()
        elif plan.action is Action.PERTURB:
            u = perturbed_input(
                self.cost, self._input(plan.base), self._output(plan.base), plan.epsilon
            )
        elif plan.action is Action.UPDATE:
            u = updated_input(
                self.cost,
                self._input(plan.base),
                self._output(plan.base),
                self._output(plan.perturbed),
                plan.gain,
                plan.epsilon,
            )
        elif plan.action is Action.REPLAY:
            u = self._input(plan.base).copy()
        else:  # pragma: no cover - Action is closed
            raise LearnerError(f"unknown action {plan.action!r}")
        self.inputs[plan.period] = u
        self._plan = plan
        self._prune()
        return u

    def record(self, period: int, y: np.ndarray) -> float:
        """Store the output buffer of ``period`` and return its cost Γ(y, ū)."""
        y = np.array(y, dtype=float)  # a copy: the caller may reuse its buffer
        expected = (self.n_samples, 2)
        if y.shape != expected:
            raise LearnerError(
                f"period {period}: output buffer has shape {y.shape}, expected {expected}"
            )
        self.outputs[period] = y
        return self.cost.value(y, self._input(period))

    def state_dict(self) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
        """The memory as plain values and arrays (``u_<p>``, ``y_<p>``), for a checkpoint."""
        state = {
            "inputs": sorted(self.inputs),
            "outputs": sorted(self.outputs),
            "plan": None if self._plan is None else self._plan.to_dict(),
        }
        arrays = {f"u_{p}": u for p, u in self.inputs.items()}
        arrays.update({f"y_{p}": y for p, y in self.outputs.items()})
        return state, arrays

    def load_state_dict(self, state: dict[str, Any], arrays: dict[str, np.ndarray]) -> None:
        """Restore what :meth:`state_dict` gave (LearnerError if it does not fit this run)."""
        shape = (self.n_samples, self.initial_input.shape[1])
        try:
            inputs = {int(p): np.array(arrays[f"u_{p}"], dtype=float) for p in state["inputs"]}
            outputs = {int(p): np.array(arrays[f"y_{p}"], dtype=float) for p in state["outputs"]}
            plan = None if state["plan"] is None else PeriodPlan.from_dict(state["plan"])
        except (KeyError, TypeError, ValueError) as exc:
            raise LearnerError(f"learner memory is damaged ({type(exc).__name__}: {exc})") from None
        for p, a in (*inputs.items(), *outputs.items()):
            if a.shape != shape or not np.all(np.isfinite(a)):
                raise LearnerError(
                    f"period {p}: stored signal has shape {a.shape}, not {shape}, "
                    "or non-finite values"
                )
        self.inputs, self.outputs, self._plan = inputs, outputs, plan

    def _input(self, period: int | None) -> np.ndarray:
        if period is None or period not in self.inputs:
            raise LearnerError(f"no input stored for period {period}")
        return self.inputs[period]

    def _output(self, period: int | None) -> np.ndarray:
        if period is None or period not in self.outputs:
            raise LearnerError(f"no output stored for period {period}")
        return self.outputs[period]

    def _prune(self) -> None:
        plan = self._plan
        assert plan is not None
        named = {p for p in (plan.base, plan.perturbed, plan.period) if p is not None}
        recent = set(sorted(self.inputs)[-self.keep :])
        for store in (self.inputs, self.outputs):
            for period in list(store):
                if period not in named and period not in recent:
                    del store[period]
