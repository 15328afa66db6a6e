"""The layout of a ham_rc bag: topics and their types, storages, custom data, QoS.

A ham_rc bag is a rosbag2 directory written by rosbags (bag version 9), storage ``mcap``
(``<bag>/<bag>.mcap``, the default) or ``sqlite3`` (``<bag>/<bag>.db3``). It holds the topics of
:data:`TOPIC_TYPES`, each message as the CDR bytes the recorder received, stamped with the
recorder's receive time in ns (sim time in a sim-time run). Its ``custom_data`` says what
produced it: the config text (:data:`KEY_CONFIG_YAML`) and path, sim time or not, the version
and the recorder.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Iterator
from functools import lru_cache
from pathlib import Path
from typing import Any

from ham_rc_msgs_py import names
from ham_rc_msgs_py.errors import BagError

__all__ = [
    "KEY_CONFIG_PATH",
    "KEY_CONFIG_YAML",
    "KEY_RECORDER",
    "KEY_SIM_TIME",
    "KEY_VERSION",
    "RECORDER_ID",
    "RECORDING_MARKER",
    "STORAGES",
    "SUFFIX",
    "TOPIC_TYPES",
    "VERSION",
    "make_custom_data",
    "msgdef_from_share",
    "storage_files",
    "topic_qos",
    "typestore",
]

#: The topic → type table of ham_rc bags (the standard ROS 2 types of the project topics).
TOPIC_TYPES: dict[str, str] = {
    names.JOINT_STATES: "sensor_msgs/msg/JointState",
    names.CLOCK: "rosgraph_msgs/msg/Clock",
    names.FEEDFORWARD: "std_msgs/msg/Float64MultiArray",
    names.PLANT_EVENTS: "diagnostic_msgs/msg/DiagnosticStatus",
    names.PLAN: "diagnostic_msgs/msg/DiagnosticStatus",
    names.PERIOD_RESULT: "diagnostic_msgs/msg/DiagnosticStatus",
    names.PERIOD_REPORT: "diagnostic_msgs/msg/DiagnosticStatus",
    names.SUPERVISOR_STATE: "diagnostic_msgs/msg/DiagnosticStatus",
    "/parameter_events": "rcl_interfaces/msg/ParameterEvent",
}
assert set(TOPIC_TYPES) == set(names.PROJECT_TOPICS)

#: Storage plugins by the name the recorder's ``storage`` parameter takes, and file suffixes.
STORAGES = ("mcap", "sqlite3")
SUFFIX = {"mcap": ".mcap", "sqlite3": ".db3"}

KEY_CONFIG_YAML = "ham_rc.config_yaml"
KEY_CONFIG_PATH = "ham_rc.config_path"
KEY_SIM_TIME = "ham_rc.sim_time"
KEY_VERSION = "ham_rc.version"
KEY_RECORDER = "ham_rc.recorder"
VERSION = "0.1.0"
RECORDER_ID = "ham_rc recorder"

#: Side file in a bag being recorded: the custom data, for repair (removed on close).
RECORDING_MARKER = "ham_rc_recording.yaml"


@lru_cache(maxsize=1)
def typestore() -> Any:
    """The rosbags type store of ROS 2 Jazzy (all the standard types ham_rc uses)."""
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_JAZZY)


def make_custom_data(config_path: str | Path | None, sim_time: bool) -> dict[str, str]:
    """Return the custom data of a bag; BagError if the config file cannot be read."""
    text = ""
    if config_path:
        try:
            text = Path(config_path).read_text()
        except (OSError, UnicodeDecodeError) as exc:
            why = getattr(exc, "strerror", None) or str(exc)
            raise BagError(f"cannot read config file {config_path}: {why}") from None
    return {
        KEY_CONFIG_YAML: text,
        KEY_CONFIG_PATH: str(config_path or ""),
        KEY_SIM_TIME: "true" if sim_time else "false",
        KEY_VERSION: VERSION,
        KEY_RECORDER: RECORDER_ID,
    }


def topic_qos(topic: str) -> Any:
    """The rclpy QoS profile the project publishes ``topic`` with (None for other topics)."""
    from rclpy.qos import qos_profile_parameter_events

    from ham_rc_msgs_py import qos

    return {
        names.JOINT_STATES: qos.SAMPLES,
        names.CLOCK: qos.CLOCK,
        names.FEEDFORWARD: qos.CONTROL,
        names.PLANT_EVENTS: qos.CONTROL,
        names.PLAN: qos.CONTROL,
        names.PERIOD_RESULT: qos.CONTROL,
        names.PERIOD_REPORT: qos.REPORTS,
        names.SUPERVISOR_STATE: qos.LATCHED,
        "/parameter_events": qos_profile_parameter_events,
    }.get(topic)


def storage_files(path: Path) -> list[Path]:
    """The ``.mcap`` and ``.db3`` files directly in the bag directory ``path``."""
    if not path.is_dir():
        return []
    return sorted(p for p in path.iterdir() if p.suffix in (".mcap", ".db3") and p.is_file())


def _msg_file(pkg: str, base: str) -> Path | None:
    """``share/<pkg>/msg/<base>.msg`` under AMENT_PREFIX_PATH or this Python's prefix."""
    prefixes = [p for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    for prefix in [*prefixes, sys.prefix]:
        candidate = Path(prefix, "share", pkg, "msg", f"{base}.msg")
        if candidate.is_file():
            return candidate
    return None


def msgdef_from_share(msgtype: str) -> tuple[str, str]:
    """Message definition and RIHS01 hash of a type that is not in the Jazzy store.

    Reads ``share/<pkg>/msg/<Type>.msg`` (and the same for its dependencies not in the store).
    """
    from rosbags.typesys import get_types_from_msg
    from rosbags.typesys.store import Typestore

    jazzy = typestore()
    store = Typestore()
    todo, done = [msgtype], set()
    while todo:
        name = todo.pop()
        if name in done:
            continue
        done.add(name)
        parts = name.split("/")
        if len(parts) != 3:
            raise BagError(f"message type {name} is not of the form pkg/msg/Name")
        path = _msg_file(parts[0], parts[2])
        if path is not None:
            types = get_types_from_msg(path.read_text(), name)
        elif name in jazzy.fielddefs:
            types = {name: jazzy.fielddefs[name]}
        else:
            raise BagError(f"message type {name} is unknown (no {parts[0]}/msg/{parts[2]}.msg)")
        store.register(types)
        for _, desc in types[name][1]:
            todo.extend(_type_refs(desc))
    msgdef, _ = store.generate_msgdef(msgtype, ros_version=2)
    return msgdef, store.hash_rihs01(msgtype)


def _type_refs(desc: Any) -> Iterator[str]:
    """Names of message types a rosbags field description refers to."""
    if isinstance(desc, tuple):
        for item in desc:
            yield from _type_refs(item)
    elif isinstance(desc, str) and desc.count("/") == 2:
        yield desc
