"""Build the sampled plant from validated parameter values (see ham_rc_msgs_py.params)."""

from __future__ import annotations

from typing import Any

from ham_rc_msgs_py.params import rest_samples
from ham_rc_plant.models.paper_two_link import ArmParameters, ClosedLoopArm, PDPreFeedback
from ham_rc_plant.player import PeriodPlayer
from ham_rc_plant.sensors import SensorModel
from ham_rc_plant.simulator import SampledPlant

__all__ = ["closed_loop_from_parameters", "plant_from_parameters", "player_from_parameters"]


def closed_loop_from_parameters(values: dict[str, Any]) -> ClosedLoopArm:
    """Return the arm with its PD pre-feedback from ``arm.*``, ``kp`` and ``kd``."""
    arm = ArmParameters(
        values["arm.b1"], values["arm.b2"], values["arm.b3"], values["arm.d1"], values["arm.d2"]
    )
    return ClosedLoopArm(arm, PDPreFeedback(tuple(values["kp"]), tuple(values["kd"])))


def plant_from_parameters(values: dict[str, Any]) -> SampledPlant:
    """Return a fresh sampled plant at Step 0 (rest at ``initial_position``)."""
    system = closed_loop_from_parameters(values)
    sensor = SensorModel(
        system.n_joints,
        values["sensor.position_noise"],
        values["sensor.velocity_noise"],
        values["sensor.encoder_resolution"],
        values["sensor.seed"],
    )
    return SampledPlant(
        system, values["rate_hz"], tuple(values["initial_position"]), values["substeps"], sensor
    )


def player_from_parameters(values: dict[str, Any], n_samples: int) -> PeriodPlayer:
    """Return the period player of the plant node (saturation, watchdog) on a fresh plant."""
    return PeriodPlayer(
        plant_from_parameters(values),
        n_samples,
        input_limit=tuple(values["input_limit"]),
        input_policy=values["input_policy"],
        max_position=values["max_position"],
        max_velocity=values["max_velocity"],
        max_rest_samples=rest_samples(values["max_rest_s"], values["rate_hz"]),
    )
