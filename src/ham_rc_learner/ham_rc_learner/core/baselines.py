"""Baseline learning laws run in the repetitive framework of §3.1, for comparison with (27).

:func:`simulate_arimoto` runs an Arimoto-type PD iterative learning controller

    ū⁺_k = ū_k + Γ_p e_{k+s} + Γ_d ė_{k+s},   e = y_d − y of the period just measured,

in the same harness as the offline twin (:func:`ham_rc_learner.twin.simulate`): the same
sampled plant, the same rest rule ‖(q, q̇)‖ < b (eq. 8) between periods with ū ≡ 0, the same
Δt and t0 bookkeeping (eq. 9), the same cost (26) of each period, and it returns the same
:class:`~ham_rc_learner.twin.ExperimentResult`. Differences from the reversal law:

* every period is a learning period (there are no perturbed periods): each measured period
  yields the next input directly;
* ė is the finite-difference derivative of e on the sample grid (:func:`numpy.gradient`:
  central differences inside, one-sided at the two ends), so the law needs only the sampled
  output y, like the reversal law;
* ``lead`` = s shifts the error s samples ahead, the classic account of relative degree: on the
  ZOH sample grid ū_k first shows in y_{k+1}. Samples past the end of the period repeat the last
  one (edge hold).

The stop rule is the one of the procedure with ``stop_rule: paper`` (eq. 10), applied to every
period: the first period whose cost is not lower than the last accepted period's freezes
learning (i_stp), and from then on the input chosen by ``freeze_replay`` is replayed
(``stopped``: ū(i_stp), the input of the period that triggered the stop; ``best``: the last
accepted one). With ``freeze=False`` the law keeps learning from every period whatever its cost.
This module is pure numpy and never imports rclpy.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from ham_rc_learner.core.config import ExperimentConfig
from ham_rc_learner.core.procedure import FreezeReplay, PeriodReport, Phase
from ham_rc_learner.twin import ExperimentResult, RestTimeout

__all__ = ["ArimotoGains", "arimoto_update", "simulate_arimoto"]

Gain = float | Sequence[float]


def _per_joint(value: Gain, name: str, joints: int | None = None) -> np.ndarray:
    gain = np.asarray(value, dtype=float)
    if gain.ndim > 1 or (joints is not None and gain.ndim == 1 and gain.size not in (1, joints)):
        raise ValueError(f"{name}: needs one value or one per joint ({joints}), got {value!r}")
    if joints is not None:
        gain = np.broadcast_to(gain, (joints,)).copy()
    if not np.all(np.isfinite(gain)) or np.any(gain < 0):
        raise ValueError(
            f"{name}: must be finite and >= 0 (one value or one per joint), got {value!r}"
        )
    return gain


@dataclass(frozen=True)
class ArimotoGains:
    """Gains of the PD learning law: Γ_p [N m/rad], Γ_d [N m s/rad], the lead s [samples].

    Γ_p and Γ_d are diagonal: one value for every joint, or one per joint.
    """

    proportional: Gain
    derivative: Gain
    lead: int = 1

    def __post_init__(self) -> None:
        _per_joint(self.proportional, "proportional")
        _per_joint(self.derivative, "derivative")
        if not (isinstance(self.lead, int) and self.lead >= 0):
            raise ValueError(f"lead: must be a whole number >= 0, got {self.lead!r}")


def _shift_ahead(signal: np.ndarray, lead: int) -> np.ndarray:
    """Return ``s_{k+lead}`` for every k, holding the last sample past the end."""
    if lead == 0:
        return signal
    index = np.minimum(np.arange(len(signal)) + lead, len(signal) - 1)
    return signal[index]


def arimoto_update(
    u: np.ndarray,
    y: np.ndarray,
    reference: np.ndarray,
    rate_hz: float,
    gains: ArimotoGains,
) -> np.ndarray:
    """Return the next input ``ū + Γ_p e_{k+s} + Γ_d ė_{k+s}`` with ``e = y_d − y``.

    ``u``, ``y`` and ``reference`` have shape ``(N, n)`` on the period grid ``t_k = k / rate``
    (n joints, one learning law per joint); ė is ``numpy.gradient(e, 1 / rate)`` along time.
    """
    u = np.asarray(u, dtype=float)
    e = np.asarray(reference, dtype=float) - np.asarray(y, dtype=float)
    if u.shape != e.shape or u.ndim != 2:
        raise ValueError(f"u, y and reference must share a shape (N, n), got {u.shape}, {e.shape}")
    edot = np.gradient(e, 1.0 / rate_hz, axis=0)
    joints = u.shape[1]
    kp = _per_joint(gains.proportional, "proportional", joints)
    kd = _per_joint(gains.derivative, "derivative", joints)
    return u + kp * _shift_ahead(e, gains.lead) + kd * _shift_ahead(edot, gains.lead)


def simulate_arimoto(
    config: ExperimentConfig,
    gains: ArimotoGains,
    freeze: bool = True,
    initial_input: np.ndarray | None = None,
    on_report: Callable[[PeriodReport], None] | None = None,
    keep_signals: bool = True,
) -> ExperimentResult:
    """Run ``config``'s tracking experiment with the PD learning law; see the module docstring.

    ``config`` supplies the plant, reference, cost (26), b (``error_bound``), ``max_periods``,
    ``max_rest_s`` and ``freeze_replay``; its ``gain``, ``epsilon`` and ``stop_rule`` are not
    used. Learning periods are reported as ``base``, replayed ones as ``frozen``. Raises
    :class:`~ham_rc_learner.twin.RestTimeout` if a rest does not reach ‖x‖ < b in time and
    ValueError for a config that is not a tracking experiment.
    """
    if config.mode != "tracking":
        raise ValueError(
            f"the PD learning law needs a tracking reference, got mode {config.mode!r}"
        )
    plant = config.plant()
    cost = config.cost()
    reference = config.reference()
    rate = config.rate_hz
    bound = config["error_bound"]
    max_rest = config.max_rest_samples()
    replay_best = FreezeReplay(config["freeze_replay"]) is FreezeReplay.BEST
    shape = (config.n_samples, plant.n_joints)
    u = np.zeros(shape) if initial_input is None else np.array(initial_input, dtype=float)
    if u.shape != shape:
        raise ValueError(f"initial input must have shape {shape}, got {u.shape}")

    result = ExperimentResult(config)
    accepted: tuple[float, np.ndarray] | None = None  # (cost, input) of the last accepted period
    replay: np.ndarray | None = None  # set once frozen
    for period in range(1, config["max_periods"] + 1):
        phase = Phase.BASE if replay is None else Phase.FROZEN
        t0 = plant.time
        y = plant.run(u)
        end = plant.time
        value = cost.value(y, u)
        if keep_signals:
            result.outputs[period] = y
            result.inputs[period] = u
        if replay is not None:
            next_u = replay
        elif not freeze or accepted is None or value < accepted[0]:
            if accepted is None or value < accepted[0]:
                accepted = (value, u)
            next_u = arimoto_update(u, y, reference, rate, gains)
        else:  # the paper's stop rule (10): freeze at i_stp = period
            result.frozen_at = period
            replay = accepted[1] if replay_best else u
            next_u = replay
        waited = plant.rest_until(bound, max_rest)
        if waited is None:
            raise RestTimeout(
                f"period {period}: ‖x‖ did not fall below b = {bound} within {max_rest / rate:g} s"
            )
        report = PeriodReport(period, phase, value, plant.time - end, t0)
        result.reports.append(report)
        if on_report is not None:
            on_report(report)
        u = next_u
    return result
