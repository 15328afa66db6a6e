"""The learner's memory: turns a :class:`PeriodPlan` into an input and records outputs.

A plan names earlier periods by number (its ``base`` and ``perturbed`` periods); the learner
keeps the inputs it produced and the outputs it measured for the periods that later plans may
still name, and applies the reversal-based law of :mod:`ham_rc_learner.core.laws` to them.
"""

from __future__ import annotations

import os
import pickle
from pathlib import Path
from typing import Any

import numpy as np

from ham_rc_learner.core.laws import ReversalCost, perturbed_input, updated_input
from ham_rc_learner.core.procedure import Action, PeriodPlan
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

    def save(self, path: str | Path, **extra: object) -> None:
        """Write the learner's memory to ``path`` atomically (temp file, fsync, rename)."""
        path = Path(path)
        tmp = path.with_name(path.name + ".tmp")
        state = {"inputs": self.inputs, "outputs": self.outputs, "plan": self._plan, **extra}
        with tmp.open("wb") as fh:
            pickle.dump(state, fh, protocol=pickle.HIGHEST_PROTOCOL)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)

    def restore(self, path: str | Path) -> dict[str, Any]:
        """Load the memory written by :meth:`save`; return the extra fields saved with it."""
        with Path(path).open("rb") as fh:
            state = pickle.load(fh)
        self.inputs = state.pop("inputs")
        self.outputs = state.pop("outputs")
        self._plan = state.pop("plan")
        return state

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
