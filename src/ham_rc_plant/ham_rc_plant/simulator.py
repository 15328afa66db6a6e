"""Sample-exact fixed-step simulation of the closed-loop arm (RK4, zero-order-hold input).

Sample ``n`` of the simulation is the state at time ``n / rate``; the feed-forward ``ū_n`` given
to :meth:`SampledPlant.step` is held constant over ``[n / rate, (n + 1) / rate)``. A period that
starts at sample ``s`` therefore has its sample ``k`` at ``t0 + k / rate`` with ``t0 = s / rate``,
and its output buffer holds ``q`` at samples ``s, …, s + N − 1`` (``N = L · rate``) while
``ū_0, …, ū_{N−1}`` are applied. The PD pre-feedback is evaluated inside every RK4 stage: it is
the continuous inner loop of the paper's Fig. 3, not a sampled controller.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ham_rc_plant.models.paper_two_link import ClosedLoopArm

__all__ = ["PlantSample", "SampledPlant", "state_norm"]


def state_norm(q: np.ndarray, qdot: np.ndarray) -> float:
    """Return ``‖(q, q̇)‖₂``, the norm used by the rest condition ‖x‖ < b (eq. 8).

    A model-free supervisor sees joint positions and velocities, not momenta, so eq. (8) is
    evaluated on ``(q, q̇)`` rather than on the paper's ``x = (q, p)``.
    """
    return math.sqrt(float(np.dot(q, q)) + float(np.dot(qdot, qdot)))


@dataclass(frozen=True)
class PlantSample:
    """One published sample: index, time, positions, velocities and applied torque."""

    index: int
    time: float
    position: tuple[float, float]
    velocity: tuple[float, float]
    effort: tuple[float, float]


class SampledPlant:
    """The closed-loop arm advanced one sample at a time at a fixed rate.

    :param system: the closed-loop dynamics.
    :param rate_hz: sample rate (default 1 kHz in every config).
    :param q0: initial joint angles; the arm starts at rest (``q̇ = 0``).
    :param substeps: RK4 steps per sample (the input is held over all of them).
    """

    def __init__(
        self,
        system: ClosedLoopArm,
        rate_hz: float,
        q0: tuple[float, float] = (0.0, 0.0),
        substeps: int = 1,
    ) -> None:
        if not (math.isfinite(rate_hz) and rate_hz > 0):
            raise ValueError(f"rate_hz must be a positive finite number, got {rate_hz!r}")
        if substeps < 1:
            raise ValueError(f"substeps must be >= 1, got {substeps!r}")
        self.system = system
        self.rate_hz = float(rate_hz)
        self.substeps = int(substeps)
        self._h = 1.0 / (self.rate_hz * self.substeps)
        self.index = 0
        self._x = [float(q0[0]), float(q0[1]), 0.0, 0.0]

    # -- state ---------------------------------------------------------------------------
    @property
    def time(self) -> float:
        """Return the time of the current sample, exactly ``index / rate``."""
        return self.index / self.rate_hz

    @property
    def state(self) -> np.ndarray:
        """Return the state ``x = (q1, q2, p1, p2)`` at the current sample."""
        return np.array(self._x)

    def set_state(self, x: np.ndarray) -> None:
        """Overwrite the state ``(q, p)`` (tests and restarts)."""
        self._x = [float(v) for v in x]

    @property
    def position(self) -> tuple[float, float]:
        """Return the joint angles ``q`` at the current sample."""
        return self._x[0], self._x[1]

    @property
    def velocity(self) -> tuple[float, float]:
        """Return the joint velocities ``q̇ = M(q)⁻¹p`` at the current sample."""
        v1, v2, _, _ = self.system.derivative_scalar(*self._x, 0.0, 0.0)
        return v1, v2

    def torque(self, ubar: tuple[float, float]) -> tuple[float, float]:
        """Return the applied torque ``u`` at the current sample for feed-forward ``ū``."""
        u = self.system.feedback.torque(np.asarray(ubar, dtype=float), np.array(self.position),
                                        np.array(self.velocity))
        return float(u[0]), float(u[1])

    def norm(self) -> float:
        """Return ``‖(q, q̇)‖`` at the current sample (see :func:`state_norm`)."""
        q1, q2 = self._x[0], self._x[1]
        v1, v2 = self.velocity
        return math.sqrt(q1 * q1 + q2 * q2 + v1 * v1 + v2 * v2)

    def sample(self, ubar: tuple[float, float] = (0.0, 0.0)) -> PlantSample:
        """Return the current sample with the torque that ``ū`` produces now."""
        return PlantSample(self.index, self.time, self.position, self.velocity, self.torque(ubar))

    # -- integration ---------------------------------------------------------------------
    def step(self, u1: float, u2: float) -> None:
        """Advance one sample with ``ū = (u1, u2)`` held over the interval (RK4)."""
        f = self.system.derivative_scalar
        h = self._h
        x1, x2, x3, x4 = self._x
        for _ in range(self.substeps):
            a1, a2, a3, a4 = f(x1, x2, x3, x4, u1, u2)
            hh = 0.5 * h
            b1, b2, b3, b4 = f(x1 + hh * a1, x2 + hh * a2, x3 + hh * a3, x4 + hh * a4, u1, u2)
            c1, c2, c3, c4 = f(x1 + hh * b1, x2 + hh * b2, x3 + hh * b3, x4 + hh * b4, u1, u2)
            d1, d2, d3, d4 = f(x1 + h * c1, x2 + h * c2, x3 + h * c3, x4 + h * c4, u1, u2)
            s = h / 6.0
            x1 += s * (a1 + 2.0 * (b1 + c1) + d1)
            x2 += s * (a2 + 2.0 * (b2 + c2) + d2)
            x3 += s * (a3 + 2.0 * (b3 + c3) + d3)
            x4 += s * (a4 + 2.0 * (b4 + c4) + d4)
        self._x = [x1, x2, x3, x4]
        self.index += 1

    def run(self, ubar: np.ndarray) -> np.ndarray:
        """Play the feed-forward samples ``ubar`` (shape ``(N, 2)``) and return the outputs.

        Row ``k`` of the result is ``q`` at sample ``k`` of the run, i.e. *before* ``ū_k`` is
        applied; after the call the plant sits at sample ``N`` of the run (``t0 + L``).
        """
        u = np.asarray(ubar, dtype=float)
        if u.ndim != 2 or u.shape[1] != 2:
            raise ValueError(f"ubar must have shape (N, 2), got {u.shape}")
        if not np.all(np.isfinite(u)):
            raise ValueError("ubar contains non-finite values")
        y = np.empty_like(u)
        for k, (u1, u2) in enumerate(u.tolist()):
            y[k, 0] = self._x[0]
            y[k, 1] = self._x[1]
            self.step(u1, u2)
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
                self.step(0.0, 0.0)
        return None
