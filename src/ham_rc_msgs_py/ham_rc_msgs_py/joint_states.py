"""Reading ``sensor_msgs/JointState`` by joint name, in the config's joint order.

A JointState names its joints; the order of its arrays is the publisher's. The learner learns
from q in the order of its config's ``joint_names`` (the order of the feed-forward, of the
cost and of every per-joint parameter), so it maps each message by name. A message that does not
carry every configured joint exactly once, with one finite position each, is refused with a
one-line :class:`~ham_rc_msgs_py.errors.MessageError` (a foreign or broken publisher): never a
traceback, never a wrongly ordered sample. Pure Python: duck-typed messages, no rclpy.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

from ham_rc_msgs_py.errors import MessageError

__all__ = ["JointStateReader"]

_CACHE = 8  # name orders remembered (a publisher sends one; a few foreign ones are bounded)


class JointStateReader:
    """Positions of a JointState in the order of ``joint_names``; see the module docstring."""

    def __init__(self, joint_names: Sequence[str]) -> None:
        self.joint_names = tuple(str(n) for n in joint_names)
        if not self.joint_names or len(set(self.joint_names)) != len(self.joint_names):
            raise ValueError(f"joint names must be distinct and at least one: {joint_names!r}")
        self._columns: dict[tuple[str, ...], tuple[int, ...] | str] = {}

    def columns(self, names: Sequence[str]) -> tuple[int, ...]:
        """Return, per configured joint, its index in a message naming ``names``."""
        key = tuple(names)
        found = self._columns.get(key)
        if found is None:
            found = self._map(key)
            if len(self._columns) >= _CACHE:
                self._columns.pop(next(iter(self._columns)))
            self._columns[key] = found
        if isinstance(found, str):
            raise MessageError(found)
        return found

    def _map(self, names: tuple[str, ...]) -> tuple[int, ...] | str:
        if not names:
            return "joint state names no joints"
        if len(set(names)) != len(names):
            return f"joint state repeats a joint name: {list(names)}"
        missing = [n for n in self.joint_names if n not in names]
        if missing:
            return (
                f"joint state lacks joint{'s' if len(missing) > 1 else ''} {missing} "
                f"(it names {list(names)}; expected {list(self.joint_names)})"
            )
        return tuple(names.index(n) for n in self.joint_names)

    def positions(self, msg: Any) -> tuple[float, ...]:
        """Return q of ``msg`` in the configured order; MessageError if it is malformed."""
        try:
            names = [str(n) for n in msg.name]
            position = msg.position
            count = len(position)
        except (AttributeError, TypeError) as exc:
            raise MessageError(f"malformed joint state ({exc})") from None
        columns = self.columns(names)
        if count != len(names):
            raise MessageError(f"joint state has {count} positions for {len(names)} joint names")
        q = tuple(float(position[c]) for c in columns)
        if not all(math.isfinite(v) for v in q):
            raise MessageError(f"joint state has a non-finite position: {list(q)}")
        return q
