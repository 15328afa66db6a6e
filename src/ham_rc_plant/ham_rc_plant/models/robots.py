"""Where arms come from: a URDF, by name or path, built into a checked Pinocchio model.

:func:`load_robot` takes a name — ``paper_two_link`` (shipped with ham_rc_plant), or an arm of
the ``example-robot-data`` package (``ur5``, ``panda``, …, see :data:`ROBOTS`) — or the path
of any ``.urdf`` file. It builds the fixed-base ``pin.Model``, locks the joints asked for
(``pin.buildReducedModel``; the Panda's two fingers by default) and checks that what is left is
what the paper's method needs: a serial chain of one-degree-of-freedom joints, every one of
them driven (fully actuated), with ``nq = nv``. Anything else is a :class:`RobotModelError`
with a one-line message.

Limits come from the URDF: ``model.effortLimit``, ``lower/upperPositionLimit`` and
``velocityLimit``. urdfdom reads a missing effort or velocity as 0; such a limit is reported as
``inf`` (none given).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pinocchio as pin

from ham_rc_plant.models.files import (
    ERD_ENV,
    PACKAGE,
    ROBOTS,
    NamedRobot,
    RobotModelError,
    example_robot_data_dir,
    package_urdf_dir,
    robot_path,
)

__all__ = [
    "ERD_ENV",
    "PACKAGE",
    "ROBOTS",
    "NamedRobot",
    "Robot",
    "RobotModelError",
    "example_robot_data_dir",
    "load_robot",
    "package_urdf_dir",
    "robot_path",
]


@dataclass(frozen=True, eq=False)
class Robot:
    """A checked arm: its name (as asked for, or the URDF's), URDF file and reduced model."""

    name: str
    path: Path
    model: pin.Model = field(repr=False)
    locked_joints: tuple[str, ...] = ()

    @property
    def n_joints(self) -> int:
        return int(self.model.nv)

    @property
    def joint_names(self) -> tuple[str, ...]:
        """The driven joints in chain order (the order of q)."""
        return tuple(str(name) for name in list(self.model.names)[1:])

    @property
    def effort_limit(self) -> tuple[float, ...]:
        """|u| allowed per joint [N m or N] (URDF ``<limit effort>``; inf if not given)."""
        return _given(self.model.effortLimit)

    @property
    def velocity_limit(self) -> tuple[float, ...]:
        """|q̇| allowed per joint [rad/s or m/s] (URDF ``<limit velocity>``; inf if not given)."""
        return _given(self.model.velocityLimit)

    @property
    def lower_position_limit(self) -> tuple[float, ...]:
        return tuple(float(v) for v in self.model.lowerPositionLimit)

    @property
    def upper_position_limit(self) -> tuple[float, ...]:
        return tuple(float(v) for v in self.model.upperPositionLimit)

    @property
    def damping(self) -> tuple[float, ...]:
        """Joint friction D per joint [N m s/rad] (URDF ``<dynamics damping>``)."""
        return tuple(float(v) for v in self.model.damping)

    def urdf(self) -> str:
        """The URDF text (what a plant publishes on ``/robot_description``)."""
        return self.path.read_text()


def _given(limits: np.ndarray) -> tuple[float, ...]:
    return tuple(float(v) if v > 0 else math.inf for v in limits)


# -- building and checking the model -------------------------------------------------------------
def load_robot(robot: str, locked_joints: Sequence[str] | None = None) -> Robot:
    """Return the checked fixed-base model of ``robot`` (a name of :data:`ROBOTS` or a path).

    ``locked_joints`` are held at their neutral position and removed from the model (None:
    the named robot's default, e.g. the Panda's fingers; ``()`` locks nothing).
    """
    path = robot_path(robot)
    if locked_joints is None:
        named = ROBOTS.get(robot)
        locked_joints = named.locked if named is not None else ()
    try:
        model = pin.buildModelFromUrdf(str(path))
    except (RuntimeError, ValueError) as exc:
        first = (str(exc).strip().splitlines() or ["unreadable"])[0]
        raise RobotModelError(f"{path}: not a valid URDF ({first})") from exc
    locked = tuple(locked_joints)
    if locked:
        model = _reduced(model, locked, path)
    check_arm(model, str(path))
    name = robot if robot in ROBOTS else (str(model.name) or path.stem)
    return Robot(name=name, path=path, model=model, locked_joints=locked)


def _reduced(model: pin.Model, locked: tuple[str, ...], path: Path) -> pin.Model:
    ids = []
    for name in locked:
        if not model.existJointName(name):
            raise RobotModelError(f"{path}: cannot lock {name!r}, the model has no such joint")
        ids.append(model.getJointId(name))
    return pin.buildReducedModel(model, ids, pin.neutral(model))


def check_arm(model: pin.Model, where: str) -> None:
    """Raise :class:`RobotModelError` unless ``model`` is a serial chain of driven 1-DoF joints
    with ``nq = nv`` (revolute or prismatic, so that q is integrated by plain addition)."""
    if model.njoints < 2:
        raise RobotModelError(f"{where}: the model has no moving joint")
    for i in range(1, model.njoints):
        joint, name = model.joints[i], model.names[i]
        kind = joint.shortname()
        if joint.nv != 1:
            raise RobotModelError(
                f"{where}: joint {name!r} ({kind}) has {joint.nv} degrees of freedom; only "
                f"1-DoF joints can each be driven by one motor (the arm must be fully actuated "
                f"with a fixed base)"
            )
        if joint.nq != joint.nv:
            raise RobotModelError(
                f"{where}: joint {name!r} ({kind}) has nq = {joint.nq} != nv = {joint.nv} (a "
                f"continuous joint); give it a revolute joint with limits"
            )
        if model.parents[i] != i - 1:
            parent = model.names[model.parents[i]]
            raise RobotModelError(
                f"{where}: not a serial chain, joint {name!r} hangs on {parent!r} beside "
                f"another branch; lock the extra joints (e.g. a gripper's fingers)"
            )
