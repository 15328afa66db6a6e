"""Sample-exact fixed-step simulation of a closed-loop arm (RK4, zero-order-hold input).

Sample ``n`` of the simulation is the state at time ``n / rate``; the feed-forward ``ū_n`` given
to :meth:`SampledPlant.step` is held constant over ``[n / rate, (n + 1) / rate)``. A period that
starts at sample ``s`` therefore has its sample ``k`` at ``t0 + k / rate`` with ``t0 = s / rate``,
and its output buffer holds ``q`` at samples ``s, …, s + N − 1`` (``N = L · rate``) while
``ū_0, …, ū_{N−1}`` are applied. The PD pre-feedback is evaluated inside every RK4 stage by the
model: it is the continuous inner loop of the paper's Fig. 3, not a sampled controller.

What the plant publishes (:meth:`SampledPlant.sample`) and what :meth:`SampledPlant.run` returns
are *measured* values: the state through the plant's :class:`~ham_rc_plant.sensors.SensorModel`
(noise and quantisation; none by default). :attr:`position`, :attr:`velocity` and :meth:`norm`
(the rest rule) are the plant's own state.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ham_rc_plant.models.base import ClosedLoopModel
from ham_rc_plant.sensors import SensorModel

__all__ = ["PlantSample", "SampledPlant"]


@dataclass(frozen=True)
class PlantSample:
    """One published sample: index, time, positions, velocities and applied torque."""

    index: int
    time: float
    position: tuple[float, ...]
    velocity: tuple[float, ...]
    effort: tuple[float, ...]


class SampledPlant:
    """A closed-loop arm model advanced one sample at a time at a fixed rate.

    :param system: the closed-loop dynamics (a :class:`~ham_rc_plant.models.base.ClosedLoopModel`).
    :param rate_hz: sample rate (1 kHz in every config).
    :param q0: initial joint angles; the arm starts at rest (``q̇ = 0``).
    :param substeps: RK4 steps per sample (the input is held over all of them).
    :param sensor: what the published samples add to the state (None: nothing).
    """

    def __init__(
        self,
        system: ClosedLoopModel,
        rate_hz: float,
        q0: Sequence[float] | None = None,
        substeps: int = 1,
        sensor: SensorModel | None = None,
    ) -> None:
        if not (math.isfinite(rate_hz) and rate_hz > 0):
            raise ValueError(f"rate_hz must be a positive finite number, got {rate_hz!r}")
        if substeps < 1:
            raise ValueError(f"substeps must be >= 1, got {substeps!r}")
        n = system.n_joints
        q0 = [0.0] * n if q0 is None else list(q0)
        if len(q0) != n:
            raise ValueError(f"q0 must have {n} joint angles, got {len(q0)}")
        self.system = system
        self.n_joints = n
        self.rate_hz = float(rate_hz)
        self.substeps = int(substeps)
        self._h = 1.0 / (self.rate_hz * self.substeps)
        self.index = 0
        self._x = system.rest_state(q0)
        self._zero = (0.0,) * n
        self.sensor = sensor if sensor is not None and sensor.active else None

    # -- state ---------------------------------------------------------------------------
    @property
    def time(self) -> float:
        """Return the time of the current sample, exactly ``index / rate``."""
        return self.index / self.rate_hz

    @property
    def state(self) -> np.ndarray:
        """Return the model's state ``x`` at the current sample."""
        return np.array(self._x)

    def set_state(self, x: Sequence[float]) -> None:
        """Overwrite the model's state (tests and restarts)."""
        self._x = [float(v) for v in x]

    @property
    def position(self) -> tuple[float, ...]:
        """Return the joint angles ``q`` at the current sample."""
        return self.system.position(self._x)

    @property
    def velocity(self) -> tuple[float, ...]:
        """Return the joint velocities ``q̇`` at the current sample."""
        return self.system.velocity(self._x)

    def torque(self, ubar: Sequence[float]) -> tuple[float, ...]:
        """Return the applied torque ``u`` at the current sample for feed-forward ``ū``."""
        return self.system.torque(self._x, ubar)

    def norm(self) -> float:
        """Return ``‖(q − q_home, q̇)‖₂`` at the current sample: the norm of eq. (8).

        A model-free supervisor sees joint positions and velocities, not momenta, so eq. (8)
        is evaluated on ``(q, q̇)`` rather than on the paper's ``x = (q, p)``.
        """
        return self.system.rest_norm(self._x)

    def measured(self) -> tuple[tuple[float, ...], tuple[float, ...]]:
        """Return the measured (q, q̇) of the current sample (the state if there is no sensor)."""
        if self.sensor is None:
            return self.position, self.velocity
        return self.sensor.measure(self.index, self.position, self.velocity)

    def measured_position(self) -> tuple[float, ...]:
        """Return the measured q of the current sample: what the learner receives."""
        return self.position if self.sensor is None else self.measured()[0]

    def sample(self, ubar: Sequence[float] | None = None) -> PlantSample:
        """Return the current (published) sample with the torque that ``ū`` produces now."""
        u = self._zero if ubar is None else ubar
        position, velocity = self.measured()
        return PlantSample(self.index, self.time, position, velocity, self.torque(u))

    # -- integration ---------------------------------------------------------------------
    def step(self, ubar: Sequence[float]) -> None:
        """Advance one sample with ``ū`` held over the interval (RK4)."""
        self._x = self.system.step(self._x, ubar, self._h, self.substeps)
        self.index += 1

    def run(self, ubar: np.ndarray) -> np.ndarray:
        """Play the feed-forward samples ``ubar`` (shape ``(N, n)``) and return the outputs.

        Row ``k`` of the result is the measured ``q`` at sample ``k`` of the run, i.e. *before*
        ``ū_k`` is applied; after the call the plant sits at sample ``N`` of the run (``t0 + L``).
        """
        u = np.asarray(ubar, dtype=float)
        if u.ndim != 2 or u.shape[1] != self.n_joints:
            raise ValueError(f"ubar must have shape (N, {self.n_joints}), got {u.shape}")
        if not np.all(np.isfinite(u)):
            raise ValueError("ubar contains non-finite values")
        y = np.empty_like(u)
        for k, row in enumerate(u.tolist()):
            y[k] = self.measured_position()
            self.step(row)
        return y

    def rest_until(self, bound: float, max_samples: int) -> int | None:
        """Apply ``ū = 0`` until ``‖(q, q̇)‖ < bound`` (eq. 8); return the samples waited.

        The check is made at the current sample first, so 0 means the state was already in the
        ball. Returns None if the ball was not reached within ``max_samples`` samples.
        """
        for waited in range(max_samples + 1):
            if self.norm() < bound:
                return waited
            if waited < max_samples:
                self.step(self._zero)
        return None
