"""Build the sampled plant from validated parameter values (see ham_rc_msgs_py.params).

``model`` selects the arm: ``paper_two_link`` (the paper's arm, built in, ``arm.*``; the
default) or ``urdf`` (any serial, fully actuated arm from ``robot``, an example-robot-data name
or a URDF path, simulated with Pinocchio, :mod:`ham_rc_plant.models.urdf`). For a URDF arm the
config's ``joint_names`` must be the robot's driven joints in chain order, and its limits come
from the URDF unless the config gives them: ``input_limit`` from ``<limit effort>`` (500 N m
where the URDF gives none), the watchdog's ``position_limits`` from ``<limit lower upper>``.
Pinocchio is imported only for a URDF arm.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from ham_rc_msgs_py.errors import ConfigError, HamRcError
from ham_rc_msgs_py.joints import PAPER_INPUT_LIMIT
from ham_rc_msgs_py.params import rest_samples
from ham_rc_plant.models.base import ClosedLoopModel
from ham_rc_plant.models.paper_two_link import ArmParameters, ClosedLoopArm, PDPreFeedback
from ham_rc_plant.player import PeriodPlayer
from ham_rc_plant.sensors import SensorModel
from ham_rc_plant.simulator import SampledPlant

if TYPE_CHECKING:
    from ham_rc_plant.models.robots import Robot

__all__ = [
    "PlantLimits",
    "closed_loop_from_parameters",
    "plant_from_parameters",
    "plant_limits",
    "player_from_parameters",
    "robot_description",
    "robot_from_parameters",
]


def robot_from_parameters(values: dict[str, Any]) -> Robot:
    """Load the URDF arm of ``robot`` (``locked_joints``) and check it against ``joint_names``.

    ConfigError (one line, naming the key) if it cannot be loaded or has other joints.
    """
    from ham_rc_plant.models.robots import load_robot

    try:
        robot = load_robot(values["robot"], values["locked_joints"] or None)
    except HamRcError as exc:
        key = "locked_joints" if "lock" in str(exc) else "robot"
        raise ConfigError(f"{key}: {exc}") from None
    names = tuple(values["joint_names"])
    if names != robot.joint_names:
        raise ConfigError(
            f"joint_names: must be the driven joints of robot {robot.name!r} in chain order, "
            f"{list(robot.joint_names)}, got {list(names)}"
        )
    return robot


def closed_loop_from_parameters(values: dict[str, Any]) -> ClosedLoopModel:
    """Return the arm with its PD pre-feedback: ``arm.*`` (paper_two_link) or the URDF's
    (urdf, with ``home_position`` and ``friction``), and ``kp``, ``kd``."""
    if values.get("model", "paper_two_link") == "paper_two_link":
        arm = ArmParameters(
            values["arm.b1"], values["arm.b2"], values["arm.b3"], values["arm.d1"], values["arm.d2"]
        )
        kp, kd = values["kp"], values["kd"]
        return ClosedLoopArm(arm, PDPreFeedback((kp[0], kp[1]), (kd[0], kd[1])))
    from ham_rc_plant.models.urdf import UrdfArm

    friction = values["friction"]
    return UrdfArm(
        robot_from_parameters(values),
        values["kp"],
        values["kd"],
        values["home_position"],
        None if not friction else (friction[0] if len(friction) == 1 else friction),
    )


def plant_from_parameters(values: dict[str, Any]) -> SampledPlant:
    """Return a fresh sampled plant at Step 0 (rest at ``initial_position``)."""
    system = closed_loop_from_parameters(values)
    return _sampled(system, values)


def _sampled(system: ClosedLoopModel, values: dict[str, Any]) -> SampledPlant:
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


@dataclass(frozen=True)
class PlantLimits:
    """The saturation of ū and the watchdog's position bounds, one entry per joint."""

    input_limit: tuple[float, ...]
    position_limits: tuple[tuple[float, float], ...] | None  # None: no per-joint bounds


def plant_limits(values: dict[str, Any], robot: Robot | None = None) -> PlantLimits:
    """Return the limits of the config, or of the URDF where the config gives none."""
    n = len(values["joint_names"])
    given = list(values["input_limit"])
    if given:
        limit = tuple(float(v) for v in (given * n if len(given) == 1 else given))
    elif robot is not None:
        limit = tuple(v if math.isfinite(v) else PAPER_INPUT_LIMIT for v in robot.effort_limit)
    else:
        limit = (PAPER_INPUT_LIMIT,) * n
    pairs = list(values["position_limits"])
    bounds: tuple[tuple[float, float], ...] | None = None
    if pairs:
        bounds = tuple((float(pairs[2 * j]), float(pairs[2 * j + 1])) for j in range(n))
    elif robot is not None:
        bounds = tuple(zip(robot.lower_position_limit, robot.upper_position_limit, strict=True))
    return PlantLimits(limit, bounds)


def player_from_parameters(values: dict[str, Any], n_samples: int) -> PeriodPlayer:
    """Return the period player of the plant node (saturation, watchdog) on a fresh plant."""
    system = closed_loop_from_parameters(values)
    robot = _robot_of(system)
    limits = plant_limits(values, robot)
    home: Sequence[float] = values["home_position"]
    return PeriodPlayer(
        _sampled(system, values),
        n_samples,
        input_limit=limits.input_limit,
        input_policy=values["input_policy"],
        max_position=values["max_position"],
        max_velocity=values["max_velocity"],
        max_rest_samples=rest_samples(values["max_rest_s"], values["rate_hz"]),
        home=None if not any(home) else tuple(home),
        position_limits=limits.position_limits,
    )


def _robot_of(system: ClosedLoopModel) -> Robot | None:
    return getattr(system, "robot", None)


def robot_description(values: dict[str, Any]) -> str:
    """Return the URDF text the plant publishes on ``/robot_description``: the robot's
    (urdf) or the shipped URDF of the paper's arm (paper_two_link, joints joint1, joint2)."""
    from ham_rc_plant.models.files import robot_path

    robot = values["robot"] if values.get("model") == "urdf" else "paper_two_link"
    try:
        return robot_path(robot).read_text()
    except (HamRcError, OSError) as exc:
        raise ConfigError(f"robot: cannot read its URDF ({exc})") from None
