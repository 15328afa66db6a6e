"""The learner's memory: turns a :class:`PeriodPlan` into an input and records outputs.

A plan names earlier periods by number (its ``base``, ``perturbed`` and ``trial`` periods); the
learner keeps the inputs it produced and the outputs it measured for the periods that later plans
may still name, and applies the reversal-based law of :mod:`ham_rc_learner.core.laws` to them.

Besides signals it keeps, as plain numbers and arrays (checkpointed with them): the ε each
perturbed period used (``epsilons``: the update divides by that ε, whatever a later plan says),
and for each trial period its measured gradient and direction (``gradients``, ``directions``) and
for each line-step base the trial it lies on (``lines``), from which a conjugate direction is
formed. Signals have shape ``(N, n)``; n is taken from ``initial_input`` (default 2 joints).

The learning gain K of a plan may be weighted per joint (``gain_weights`` w: K_j = K w_j, a
diagonal gain acting on the input side): the update is ``ū − diag(K w) ∇Γ`` and a trial's
direction ``−diag(w) ∇Γ`` (preconditioned PR+ for conjugate directions), still descent
directions of Γ. Without weights K is the same on every joint (the paper).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from ham_rc_learner.core.laws import (
    ReversalCost,
    bounded_epsilon,
    perturbed_input,
    updated_input,
)
from ham_rc_learner.core.line_search import conjugate_direction, line_step, measured_gradient
from ham_rc_learner.core.plans import Action, PeriodPlan
from ham_rc_msgs_py.errors import HamRcError

__all__ = ["LearnerError", "ReversalLearner"]


class LearnerError(HamRcError):
    """A plan names data the learner does not have, or a buffer has the wrong shape."""


class ReversalLearner:
    """Inputs and outputs of recent periods, and the law that combines them.

    :param cost: the cost Γ (tracking (26) or optimal (28)) on the period grid.
    :param n_samples: samples per period, ``N = L · rate``.
    :param initial_input: ū_init of Step 0 (default ū ≡ 0 on ``joints`` joints).
    :param keep: how many of the most recent periods are kept besides those the current plan
        names (older ones are dropped: plans only ever name recent or referenced periods).
    :param gain_weights: w, one positive weight per joint (None: the same K on every joint).
    """

    def __init__(
        self,
        cost: ReversalCost,
        n_samples: int,
        initial_input: np.ndarray | None = None,
        keep: int = 4,
        joints: int = 2,
        gain_weights: np.ndarray | None = None,
    ) -> None:
        self.cost = cost
        self.n_samples = int(n_samples)
        if initial_input is not None:
            joints = np.shape(initial_input)[-1]
        shape = (self.n_samples, int(joints))
        self.initial_input = (
            np.zeros(shape) if initial_input is None else np.array(initial_input, dtype=float)
        )
        if self.initial_input.shape != shape:
            raise LearnerError(f"initial input must have shape {shape}")
        self.shape = shape
        self.keep = keep
        self.gain_weights: np.ndarray | None = None
        if gain_weights is not None:
            weights = np.array(gain_weights, dtype=float)
            if weights.shape != (shape[1],) or not np.all(np.isfinite(weights) & (weights > 0)):
                raise LearnerError(
                    f"gain weights must be {shape[1]} positive numbers, got {weights.tolist()}"
                )
            self.gain_weights = weights
        self.inputs: dict[int, np.ndarray] = {}
        self.outputs: dict[int, np.ndarray] = {}
        self.epsilons: dict[int, float] = {}
        self.gradients: dict[int, np.ndarray] = {}
        self.directions: dict[int, np.ndarray] = {}
        self.lines: dict[int, int] = {}
        self.trials: dict[int, int] = {}
        self._plan: PeriodPlan | None = None

    def input_for(self, plan: PeriodPlan) -> np.ndarray:
        """Return (and remember) the feed-forward input ū of ``plan.period``."""
        if plan.action is Action.INITIAL:
            u = self.initial_input.copy()
        elif plan.action is Action.PERTURB:
            y = self._output(plan.base)
            epsilon = plan.epsilon
            if plan.amplitude:
                epsilon = bounded_epsilon(self.cost.output_gradient(y), plan.amplitude, epsilon)
            u = perturbed_input(self.cost, self._input(plan.base), y, epsilon)
            self.epsilons[plan.period] = epsilon
        elif plan.action is Action.UPDATE:
            u = updated_input(
                self.cost,
                self._input(plan.base),
                self._output(plan.base),
                self._output(plan.perturbed),
                self._gain(plan.gain),
                self.epsilon_of(plan.perturbed, plan.epsilon),
            )
        elif plan.action is Action.TRIAL:
            u = self._trial(plan)
        elif plan.action is Action.LINE:
            if plan.trial not in self.directions:
                raise LearnerError(f"no direction stored for trial period {plan.trial}")
            u = self._input(plan.base) + plan.gain * self.directions[plan.trial]
            self.lines[plan.period] = plan.trial
        elif plan.action is Action.REPLAY:
            u = self._input(plan.base).copy()
        else:  # pragma: no cover - Action is closed
            raise LearnerError(f"unknown action {plan.action!r}")
        self.inputs[plan.period] = u
        self._plan = plan
        self._prune()
        return u

    def _gain(self, gain: float) -> float | np.ndarray:
        """K, or K w per joint (broadcast along the joints of a signal)."""
        return gain if self.gain_weights is None else gain * self.gain_weights

    def epsilon_of(self, perturbed: int | None, default: float) -> float:
        """Return the ε the perturbed period used (``default`` for one this memory never saw)."""
        return self.epsilons.get(perturbed, default) if perturbed is not None else default

    def _trial(self, plan: PeriodPlan) -> np.ndarray:
        """ū[base] + K p: p = −∇Γ, or a PR+ direction when the base lies on an earlier line."""
        base = plan.base
        if base is None:
            raise LearnerError(f"trial period {plan.period} names no base period")
        u, y = self._input(base), self._output(base)
        epsilon = self.epsilon_of(plan.perturbed, plan.epsilon)
        grad = measured_gradient(self.cost, u, y, self._output(plan.perturbed), epsilon)
        previous = self.lines.get(base) if plan.conjugate else None
        w = self.gain_weights
        if previous is not None:
            p = conjugate_direction(
                grad,
                self.gradients.get(previous),
                self.directions.get(previous),
                self.cost.rate_hz,
                w,
            )
        else:
            p = -grad if w is None else -(w * grad)
        self.gradients[plan.period] = grad
        self.directions[plan.period] = p
        self.trials[plan.period] = base
        return u + plan.gain * p

    def line_step(self, period: int) -> float | None:
        """Return the line-search factor t* measured by trial ``period`` (None: not a trial)."""
        base = self.trials.get(period)
        if base is None or period not in self.outputs:
            return None
        return line_step(
            self.cost,
            self._input(base),
            self._output(base),
            self._input(period),
            self._output(period),
        )

    def record(self, period: int, y: np.ndarray) -> float:
        """Store the output buffer of ``period`` and return its cost Γ(y, ū)."""
        y = np.array(y, dtype=float)  # a copy: the caller may reuse its buffer
        expected = self.shape
        if y.shape != expected:
            raise LearnerError(
                f"period {period}: output buffer has shape {y.shape}, expected {expected}"
            )
        self.outputs[period] = y
        return self.cost.value(y, self._input(period))

    def input_applied(self, period: int, limit: Sequence[float]) -> None:
        """The plant clipped the input of ``period`` to ``±limit`` (saturation): store the input
        actually applied, so that every later step starts from it (a projected update)."""
        if period in self.inputs:
            bound = np.asarray(limit, dtype=float)
            self.inputs[period] = np.clip(self.inputs[period], -bound, bound)

    def state_dict(self) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
        """The memory as plain values and arrays, for a checkpoint.

        Arrays: ``u_<p>``, ``y_<p>`` (signals), ``g_<p>``, ``p_<p>`` (a trial's gradient and
        direction). Values: the periods held, the last plan, ε per perturbed period, and the
        trial/base links of measured steps, as ``[period, value]`` pairs.
        """
        state = {
            "inputs": sorted(self.inputs),
            "outputs": sorted(self.outputs),
            "plan": None if self._plan is None else self._plan.to_dict(),
            "epsilons": [[p, e] for p, e in sorted(self.epsilons.items())],
            "directions": sorted(self.directions),
            "lines": [[p, t] for p, t in sorted(self.lines.items())],
            "trials": [[p, b] for p, b in sorted(self.trials.items())],
        }
        arrays = {f"u_{p}": u for p, u in self.inputs.items()}
        arrays.update({f"y_{p}": y for p, y in self.outputs.items()})
        arrays.update({f"g_{p}": g for p, g in self.gradients.items()})
        arrays.update({f"p_{p}": d for p, d in self.directions.items()})
        return state, arrays

    def load_state_dict(self, state: dict[str, Any], arrays: dict[str, np.ndarray]) -> None:
        """Restore what :meth:`state_dict` gave (LearnerError if it does not fit this run).

        A checkpoint without the fields of the measured steps (an older one) restores as one
        that has none.
        """
        shape = (self.n_samples, self.initial_input.shape[1])
        try:
            inputs = {int(p): np.array(arrays[f"u_{p}"], dtype=float) for p in state["inputs"]}
            outputs = {int(p): np.array(arrays[f"y_{p}"], dtype=float) for p in state["outputs"]}
            plan = None if state["plan"] is None else PeriodPlan.from_dict(state["plan"])
            epsilons = {int(p): float(e) for p, e in state.get("epsilons", [])}
            periods = [int(p) for p in state.get("directions", [])]
            gradients = {p: np.array(arrays[f"g_{p}"], dtype=float) for p in periods}
            directions = {p: np.array(arrays[f"p_{p}"], dtype=float) for p in periods}
            lines = {int(p): int(t) for p, t in state.get("lines", [])}
            trials = {int(p): int(b) for p, b in state.get("trials", [])}
        except (KeyError, TypeError, ValueError) as exc:
            raise LearnerError(f"learner memory is damaged ({type(exc).__name__}: {exc})") from None
        signals = (*inputs.items(), *outputs.items(), *gradients.items(), *directions.items())
        for p, a in signals:
            if a.shape != shape or not np.all(np.isfinite(a)):
                raise LearnerError(
                    f"period {p}: stored signal has shape {a.shape}, not {shape}, "
                    "or non-finite values"
                )
        self.inputs, self.outputs, self._plan = inputs, outputs, plan
        self.epsilons, self.gradients, self.directions = epsilons, gradients, directions
        self.lines, self.trials = lines, trials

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
        named = {p for p in (plan.base, plan.perturbed, plan.trial, plan.period) if p is not None}
        recent = set(sorted(self.inputs)[-self.keep :])
        stores: tuple[dict[int, Any], ...] = (
            self.inputs,
            self.outputs,
            self.epsilons,
            self.gradients,
            self.directions,
            self.lines,
            self.trials,
        )
        for store in stores:
            for period in list(store):
                if period not in named and period not in recent:
                    del store[period]
