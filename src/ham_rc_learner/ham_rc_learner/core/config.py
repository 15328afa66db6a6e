"""Experiment configuration: validated parameters and builders for the core objects.

The schema and the reading of ROS 2 parameter files live in :mod:`ham_rc_msgs_py.params`
(shared with the nodes); this module turns validated values into the core's objects.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ham_rc_learner.core.laws import OptimalCost, ReversalCost, TrackingCost
from ham_rc_learner.core.plans import (
    Direction,
    FreezeReplay,
    Perturbation,
    ProcedureSettings,
    StepSize,
    StopRule,
)
from ham_rc_learner.core.references import (
    sample_times,
    tracking_reference,
    via_reference,
    window,
)
from ham_rc_msgs_py.params import (
    SCHEMA,
    ConfigError,
    merge_sections,
    params_for,
    read_parameter_file,
    rest_samples,
    samples_per_period,
    validate_parameters,
)
from ham_rc_plant.factory import plant_from_parameters
from ham_rc_plant.simulator import SampledPlant

__all__ = [
    "SCHEMA",
    "ConfigError",
    "ExperimentConfig",
    "config_from_parameters",
    "load_config",
    "node_parameters",
]


def config_from_parameters(
    values: dict[str, Any], source: str = "<parameters>"
) -> ExperimentConfig:
    """Validate a flat ``{name: value}`` dict against the whole schema and build the config."""
    return ExperimentConfig(validate_parameters(values), source)


def node_parameters(path: str | Path, node: str) -> dict[str, Any]:
    """The validated parameter values that ``node`` gets from the config file at ``path``."""
    params = params_for(node)
    names = {p.name for p in params}
    values = {k: v for k, v in merge_sections(read_parameter_file(path)).items() if k in names}
    return validate_parameters(values, params)


def load_config(path: str | Path) -> ExperimentConfig:
    """Load and validate an experiment config file (a ROS 2 parameter file)."""
    return config_from_parameters(merge_sections(read_parameter_file(path)), str(path))


@dataclass(frozen=True)
class ExperimentConfig:
    """A validated experiment: the flat parameter values and builders for the core objects."""

    values: dict[str, Any]
    source: str = "<parameters>"
    n_samples: int = field(init=False)

    def __post_init__(self) -> None:
        v = self.values
        n = samples_per_period(v["period_s"], v["rate_hz"])
        object.__setattr__(self, "n_samples", n)
        joints = len(v["joint_names"])
        amplitude = v.get("perturbation_amplitude", [])  # a supervisor's parameter
        if amplitude and len(amplitude) not in (1, joints):
            raise ConfigError(
                f"perturbation_amplitude: needs 1 value or one per joint ({joints}), "
                f"got {len(amplitude)}"
            )
        if v.get("direction") == "conjugate" and v.get("step_size") != "measured":
            raise ConfigError("direction: conjugate needs step_size: measured (a line search)")
        if v["mode"] == "optimal":
            times, poses = v["optimal.via_times_s"], v["optimal.via_poses"]
            if not times:
                raise ConfigError("optimal.via_times_s: needs at least one time")
            if len(poses) != 2 * len(times):
                raise ConfigError(
                    f"optimal.via_poses: needs 2 values per via time ({2 * len(times)}), "
                    f"got {len(poses)}"
                )
            if any(not 0.0 <= t <= v["period_s"] for t in times):
                raise ConfigError(f"optimal.via_times_s: must lie in [0, period_s], got {times}")

    def __getitem__(self, name: str) -> Any:
        return self.values[name]

    @property
    def mode(self) -> str:
        return self.values["mode"]

    @property
    def rate_hz(self) -> float:
        return self.values["rate_hz"]

    @property
    def period_s(self) -> float:
        return self.values["period_s"]

    def times(self):
        """Return the sample times of one period."""
        return sample_times(self.period_s, self.rate_hz)

    def reference(self):
        """Return y_d on the period grid (tracking reference, or the §4.2 via reference)."""
        t = self.times()
        v = self.values
        if self.mode == "tracking":
            return tracking_reference(
                t,
                self.period_s,
                v["reference.theta2_start_fraction"],
                v["reference.theta2_amplitude"],
            )
        poses = [
            v["optimal.via_poses"][2 * i : 2 * i + 2] for i in range(len(v["optimal.via_times_s"]))
        ]
        return via_reference(t, v["optimal.via_times_s"], np.asarray(poses, dtype=float))

    def cost(self) -> ReversalCost:
        """Return the cost of the experiment: (26) for tracking, (28) for optimal."""
        v = self.values
        if self.mode == "tracking":
            return TrackingCost(self.reference(), self.rate_hz)
        return OptimalCost(
            reference=self.reference(),
            window=window(self.times(), v["optimal.via_times_s"], v["optimal.delta_s"]),
            rate_hz=self.rate_hz,
            k_d=v["optimal.k_d"],
            k_t=v["optimal.k_t"],
            k_u=v["optimal.k_u"],
        )

    def procedure_settings(self) -> ProcedureSettings:
        """Return the settings of the §3.1 procedure."""
        v = self.values
        return ProcedureSettings(
            gain=v["gain"],
            error_bound=v["error_bound"],
            epsilon=v["epsilon"],
            max_periods=v["max_periods"],
            gain_decay=v["gain_decay"],
            stop_rule=StopRule(v["stop_rule"]),
            freeze_replay=FreezeReplay(v["freeze_replay"]),
            backoff_factor=v["backoff_factor"],
            max_backoffs=v["max_backoffs"],
            perturbation=Perturbation(v["perturbation"]),
            perturbation_amplitude=tuple(v["perturbation_amplitude"]),
            step_size=StepSize(v["step_size"]),
            direction=Direction(v["direction"]),
            min_improvement=v["min_improvement"],
        )

    def plant(self) -> SampledPlant:
        """Return a fresh sampled plant at Step 0."""
        return plant_from_parameters(self.values)

    def max_rest_samples(self) -> int:
        return rest_samples(self.values["max_rest_s"], self.rate_hz)
