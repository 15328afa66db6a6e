"""The recorder node: writes the project topics into a rosbag2 bag, as received (raw CDR).

Each message is stamped with its receive time on the node clock (sim time in a sim-time run),
in the layout of :mod:`ham_rc_msgs_py.bag`. In sim time it acknowledges samples like the
learner (``/ham_rc/ack/recorder``), so the plant must list it in ``sim_time_consumers``. Its
crash tolerance (flush every ``flush_period_s``, repair) is explained in docs/recording.md.
Exit status: 2 on a bad parameter; 1 if the bag cannot be written (then closed with what it
holds); 0 after Ctrl-C / SIGTERM.
"""

from __future__ import annotations

import functools
import struct
import sys
from typing import Any

from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import UInt64

from ham_rc_msgs_py import names, qos
from ham_rc_msgs_py.bag import (
    TOPIC_TYPES,
    BagError,
    BagWriter,
    make_custom_data,
    topic_qos,
)
from ham_rc_msgs_py.interfaces import message_class
from ham_rc_msgs_py.params import ConfigError, params_for, validate_parameters
from ham_rc_msgs_py.ros_params import declare_schema_parameters
from ham_rc_msgs_py.runtime import guarded, run_node

__all__ = ["FIRST_MESSAGE", "RECORDER_NODE", "RecorderNode", "main", "to_bag_qos"]

RECORDER_NODE = "recorder"
#: Logged (with the topic) when the first message of a topic is written; ham-rc run waits for
#: it on /joint_states in real time before starting the learner.
FIRST_MESSAGE = "first message on"
ACK_EVERY = 50
_RECORD_DEPTH = 1000


def _qos_time(duration: Any):
    from rosbags.interfaces import QosTime

    ns = int(duration.nanoseconds)
    if ns >= 2**63 - 1 or ns < 0:  # infinite, written as rosbag2 writes it
        return QosTime(2147483647, 4294967295)
    return QosTime(ns // 1_000_000_000, ns % 1_000_000_000)


def to_bag_qos(profile: QoSProfile):
    """The rosbags ``Qos`` of an rclpy QoS profile (as an offered profile in the bag)."""
    from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability

    return Qos(
        QosHistory(int(profile.history)),
        int(profile.depth),
        QosReliability(int(profile.reliability)),
        QosDurability(int(profile.durability)),
        _qos_time(profile.deadline),
        _qos_time(profile.lifespan),
        QosLiveliness(int(profile.liveliness)),
        _qos_time(profile.liveliness_lease_duration),
        bool(profile.avoid_ros_namespace_conventions),
    )


def recording_qos(topic: str, offered: list[QoSProfile] | None = None) -> QoSProfile:
    """The subscription QoS the recorder uses for ``topic``: matching, with a deep queue.

    Project topics: the project profile (so transient-local history is received on joining).
    Other topics: reliable / transient-local only if every publisher offers it (as rosbag2).
    """
    base = topic_qos(topic)
    if base is not None:
        reliability, durability = base.reliability, base.durability
        depth = max(base.depth, _RECORD_DEPTH)
    else:
        offered = offered or []
        reliable = bool(offered) and all(
            p.reliability == ReliabilityPolicy.RELIABLE for p in offered
        )
        latched = bool(offered) and all(
            p.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in offered
        )
        reliability = ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT
        durability = DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE
        depth = _RECORD_DEPTH
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=depth, reliability=reliability, durability=durability
    )


class RecorderNode(Node):
    """See the module docstring."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(RECORDER_NODE, **kwargs)
        params = params_for(RECORDER_NODE)
        values = validate_parameters(declare_schema_parameters(self, params), params)
        bag_path, storage = values["bag_path"], values["storage"]
        topics, flush_s = values["topics"], values["flush_period_s"]
        self.rate_hz = values["rate_hz"]
        if not bag_path:
            raise ConfigError("bag_path: required (the directory of the new bag)")
        if not topics or any(not t.startswith("/") for t in topics):
            raise ConfigError(f"topics: must be absolute topic names, got {topics!r}")
        self.sim_time = bool(self.get_parameter("use_sim_time").value)
        try:
            custom = make_custom_data(values["config_path"], self.sim_time)
        except BagError as exc:
            raise ConfigError(f"config_path: {exc}") from None
        self.failure: str | None = None
        self.writer = BagWriter(
            bag_path,
            storage,
            custom,
            flush_period_s=flush_s,
            min_free_bytes=int(values["min_free_mb"] * 2**20),
        )
        self.writer.open()  # BagError: exists, cannot be created, disk full

        try:
            self._types: dict[str, str] = {}
            self._pending = [t for t in dict.fromkeys(topics) if t not in TOPIC_TYPES]
            for topic in dict.fromkeys(topics):
                if topic in TOPIC_TYPES:
                    self._subscribe(topic, TOPIC_TYPES[topic])
            steady = Clock(clock_type=ClockType.STEADY_TIME)
            self.create_timer(min(flush_s, 0.5) / 2, self._on_flush_timer, clock=steady)
            if self._pending:
                self._discover()
                self.create_timer(0.5, self._discover, clock=steady)
            self.pub_ack = None
            self._highest = -1
            self._acked = 0
            if self.sim_time:
                self.pub_ack = self.create_publisher(
                    UInt64, names.ack_topic(RECORDER_NODE), qos.ACKS
                )
                self.create_timer(0.1, self._ack, clock=steady)
            self.get_logger().info(
                f"recording {len(self._types)} topics to {bag_path} ({storage})"
                + (f", waiting for {', '.join(self._pending)}" if self._pending else "")
                + (", acknowledging samples (sim time)" if self.sim_time else "")
            )
        except BaseException:
            self.writer.close()
            raise

    # -- subscriptions ----------------------------------------------------------------------
    def _subscribe(self, topic: str, msgtype: str, offered: list[QoSProfile] | None = None) -> None:
        try:
            cls = message_class(msgtype)
        except ValueError as exc:
            self.get_logger().error(f"{topic} not recorded: {exc}")
            return
        # The connection goes into the bag now, so that every recorded topic is listed even
        # without messages. Offered QoS: the publishers' if already discovered, else (project
        # topics) the profile the project publishes with.
        infos = self.get_publishers_info_by_topic(topic)
        profiles = (
            [i.qos_profile for i in infos]
            or offered
            or ([topic_qos(topic)] if topic_qos(topic) is not None else [])
        )
        try:
            self.writer.add_topic(topic, msgtype, [to_bag_qos(q) for q in profiles])
        except BagError as exc:
            self.get_logger().error(f"{topic} not recorded: {exc}")
            return
        self._types[topic] = msgtype
        self.create_subscription(
            cls,
            topic,
            guarded(self, functools.partial(self._on_message, topic), f"{topic} message"),
            recording_qos(topic, profiles),
            raw=True,
        )

    def _discover(self) -> None:
        """Subscribe the pending (non-project) topics once a publisher shows their type."""
        if not self._pending:
            return
        found = dict(self.get_topic_names_and_types())
        for topic in list(self._pending):
            if topic in found:
                self._pending.remove(topic)
                offered = [i.qos_profile for i in self.get_publishers_info_by_topic(topic)]
                self._subscribe(topic, found[topic][0], offered)
                self.get_logger().info(f"recording {topic} ({found[topic][0]})")

    # -- messages ---------------------------------------------------------------------------
    def _on_message(self, topic: str, data: bytes) -> None:
        if self.failure is not None or not self.writer.is_open:
            return
        stamp = self.get_clock().now().nanoseconds
        try:
            if not self.writer.counts[topic]:
                self.get_logger().info(f"{FIRST_MESSAGE} {topic}")
            self.writer.write(topic, stamp, data)
        except (OSError, BagError) as exc:
            self._fail(
                f"writing {self.writer.path} failed: {getattr(exc, 'strerror', None) or exc}"
            )
            return
        if topic == names.JOINT_STATES and self.pub_ack is not None:
            # The ack is the number of consecutive samples received: a sample counts only if it
            # is the next one (the plant's stream is in order and, in sim time, lossless; a
            # stray message stamped elsewhere must not move the ack).
            n = self._sample_index(data)
            if self._highest < 0 or n == self._highest + 1:
                self._highest = n
            if self._highest + 1 - self._acked >= ACK_EVERY:
                self._ack()

    def _sample_index(self, data: bytes) -> int:
        """Index of a JointState sample from its stamp (sim time: the plant's epoch is 0)."""
        try:
            endian = "<" if data[1] & 1 else ">"
            sec, nanosec = struct.unpack_from(endian + "iI", data, 4)
        except (IndexError, struct.error):
            return self._highest
        return round((sec * 1_000_000_000 + nanosec) * self.rate_hz / 1e9)

    def _ack(self) -> None:
        if self.pub_ack is not None:
            self._acked = max(self._acked, self._highest + 1)
            self.pub_ack.publish(UInt64(data=max(self._acked, 0)))

    def _on_flush_timer(self) -> None:
        if self.failure is not None or not self.writer.is_open:
            return
        try:
            if self.writer.flush_due():
                self.writer.flush()
            self.writer.check_space()
        except OSError as exc:
            self._fail(f"writing {self.writer.path} failed: {exc.strerror or exc}")
        except BagError as exc:
            self._fail(f"recording stopped: {exc}")

    def _fail(self, message: str) -> None:
        """Stop recording: close the bag with what it holds; main() exits with status 1."""
        try:
            self.writer.close()
            message += f"; the bag holds what was recorded until then ({self._count()} messages)"
        except BagError as exc:
            message += f"; {exc}"
        self.failure = message
        self.get_logger().error(message)

    def _count(self) -> int:
        return sum(self.writer.counts.values())

    # -- shutdown ---------------------------------------------------------------------------
    def shutdown(self) -> None:
        """Close the bag (summary and metadata.yaml); BagError if that fails."""
        if self.writer.is_open:
            self.writer.close()
            counts = ", ".join(f"{t} {n}" for t, n in sorted(self.writer.counts.items()))
            # rclpy is shut down by now: print instead of logging (no rosout any more)
            print(
                f"{RECORDER_NODE}: closed {self.writer.path}: {self._count()} messages ({counts})",
                flush=True,
            )


def main(args: list[str] | None = None) -> int:
    """Entry point of ``ros2 run ham_rc_learner recorder``.

    Exit status: 0 after Ctrl-C / SIGTERM with the bag closed; 1 if the bag cannot be written;
    2 on a bad parameter. Errors are one line on stderr.
    """
    return run_node(RECORDER_NODE, RecorderNode, args)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
