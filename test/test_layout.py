"""The architecture holds: the math is ROS-free, and every module stays small.

The core (``ham_rc_learner.core``) and the plant's simulation (``ham_rc_plant.models``,
``simulator``, ``player``) are imported in a fresh interpreter, which must then have no rclpy
(nor any ROS message package) loaded: the offline twin and the tests of the math run without
ROS. The twin itself is checked too: it drives the player and the core only.
"""

from __future__ import annotations

import pkgutil
import subprocess
import sys
from pathlib import Path

import pytest

import ham_rc_learner.core
import ham_rc_learner.sweep
import ham_rc_plant.models

SRC = Path(__file__).resolve().parents[1] / "src"
MAX_LINES = 500


def _modules(package) -> list[str]:
    return [f"{package.__name__}.{m.name}" for m in pkgutil.iter_modules(package.__path__)]


ROS_FREE = [
    *_modules(ham_rc_learner.core),
    *_modules(ham_rc_plant.models),
    *_modules(ham_rc_learner.sweep),  # a sweep runs the twin: no ROS on its workers either
    "ham_rc_plant.simulator",
    "ham_rc_plant.player",
    "ham_rc_plant.factory",
    "ham_rc_learner.twin",
]


@pytest.mark.parametrize("module", ROS_FREE)
def test_core_module_imports_no_ros(module: str) -> None:
    code = (
        f"import sys, {module}\n"
        "ros = sorted(m for m in sys.modules if m.split('.')[0] in "
        "('rclpy', 'rcl_interfaces', 'std_msgs', 'sensor_msgs', 'diagnostic_msgs', 'ham_rc_msgs', "
        "'builtin_interfaces', 'rosgraph_msgs'))\n"
        "print(','.join(ros))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "", f"{module} loads {out.stdout.strip()}"


def test_core_has_its_modules() -> None:
    """A guard against an empty parametrization: the core package is where the math is."""
    names = {m.rsplit(".", 1)[1] for m in _modules(ham_rc_learner.core)}
    assert {"laws", "procedure", "memory", "references", "config", "buffer"} <= names


def test_no_module_over_500_lines() -> None:
    sizes = {p.relative_to(SRC): len(p.read_text().splitlines()) for p in SRC.rglob("*.py")}
    assert sizes, "no sources found"
    long = {str(p): n for p, n in sizes.items() if n > MAX_LINES}
    assert not long, f"modules over {MAX_LINES} lines: {long}"
