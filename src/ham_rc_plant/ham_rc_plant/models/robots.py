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

import importlib.metadata
import math
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pinocchio as pin

from ham_rc_msgs_py.errors import HamRcError

__all__ = [
    "ROBOTS",
    "NamedRobot",
    "Robot",
    "RobotModelError",
    "example_robot_data_dir",
    "load_robot",
    "package_urdf_dir",
    "robot_path",
]

PACKAGE = "ham_rc_plant"
# Overrides where example-robot-data's robots/ folder is (the variable its own loaders read).
ERD_ENV = "EXAMPLE_ROBOT_DATA_MODEL_DIR"


class RobotModelError(HamRcError, ValueError):
    """A robot cannot be loaded, or is not a serial, fully actuated arm; the message says why."""


@dataclass(frozen=True)
class NamedRobot:
    """A robot known by name: its URDF, relative to its package's robots folder."""

    package: str  # "ham_rc_plant" or "example-robot-data"
    urdf: str
    locked: tuple[str, ...] = ()  # joints locked unless the caller says otherwise


ROBOTS: dict[str, NamedRobot] = {
    "paper_two_link": NamedRobot(PACKAGE, "paper_two_link.urdf"),
    "ur3": NamedRobot("example-robot-data", "ur_description/urdf/ur3_robot.urdf"),
    "ur5": NamedRobot("example-robot-data", "ur_description/urdf/ur5_robot.urdf"),
    "ur10": NamedRobot("example-robot-data", "ur_description/urdf/ur10_robot.urdf"),
    "panda": NamedRobot(
        "example-robot-data",
        "panda_description/urdf/panda.urdf",
        locked=("panda_finger_joint1", "panda_finger_joint2"),
    ),
    "z1": NamedRobot("example-robot-data", "z1_description/urdf/z1.urdf"),
    "xarm7": NamedRobot("example-robot-data", "xarm_description/urdf/xarm7.urdf"),
    "so100": NamedRobot("example-robot-data", "so_arm_description/urdf/so100.urdf"),
    "so101": NamedRobot("example-robot-data", "so_arm_description/urdf/so101.urdf"),
    "double_pendulum": NamedRobot(
        "example-robot-data", "double_pendulum_description/urdf/double_pendulum.urdf"
    ),
}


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


# -- finding URDF files --------------------------------------------------------------------------
def package_urdf_dir() -> Path:
    """Return ham_rc_plant's ``urdf/`` folder: installed ``share/ham_rc_plant/urdf`` (colcon,
    pip) or, for an editable install, ``src/ham_rc_plant/urdf`` of the source tree."""
    here = Path(__file__).resolve()
    for folder in here.parents:
        for candidate in (folder / "share" / PACKAGE / "urdf", folder / "urdf"):
            if (candidate / "paper_two_link.urdf").is_file():
                return candidate
    raise RobotModelError(f"the urdf/ folder of {PACKAGE} is not installed next to {here}")


def example_robot_data_dir() -> Path:
    """Return the ``robots/`` folder of example-robot-data (``$EXAMPLE_ROBOT_DATA_MODEL_DIR``
    if set, else where pip installed the package)."""
    if os.environ.get(ERD_ENV):
        return Path(os.environ[ERD_ENV])
    try:
        dist = importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError as exc:
        raise RobotModelError(
            f"example-robot-data is not installed (pip install example-robot-data, or set "
            f"{ERD_ENV})"
        ) from exc
    return Path(str(dist.locate_file("cmeel.prefix/share/example-robot-data/robots")))


def robot_path(robot: str) -> Path:
    """Return the URDF file of a named robot, or ``robot`` itself if it is a path."""
    named = ROBOTS.get(robot)
    if named is not None:
        folder = package_urdf_dir() if named.package == PACKAGE else example_robot_data_dir()
        path = folder / named.urdf
        if not path.is_file():
            raise RobotModelError(f"robot {robot!r}: its URDF {path} is missing")
        return path
    path = Path(robot).expanduser()
    if path.suffix.lower() != ".urdf" and os.sep not in robot:
        raise RobotModelError(
            f"unknown robot {robot!r}: name one of {', '.join(sorted(ROBOTS))} or give a "
            f"path to a .urdf file"
        )
    if not path.is_file():
        raise RobotModelError(f"no URDF file at {path}")
    return path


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
