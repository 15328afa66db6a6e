"""Bags of ham_rc runs: the layout, a crash-safe writer, a checked reader, and repair.

``from ham_rc_msgs_py import bag`` gives all of it: :mod:`~ham_rc_msgs_py.bag.layout` (topics,
types, custom data keys), :class:`BagWriter`, :func:`open_bag` / :func:`deserialized` and
:func:`repair`. Every problem is a :class:`BagError` with a one-line message.
"""

from ham_rc_msgs_py.bag.layout import (
    KEY_CONFIG_PATH,
    KEY_CONFIG_YAML,
    KEY_RECORDER,
    KEY_SIM_TIME,
    KEY_VERSION,
    RECORDER_ID,
    RECORDING_MARKER,
    STORAGES,
    TOPIC_TYPES,
    VERSION,
    make_custom_data,
    topic_qos,
    typestore,
)
from ham_rc_msgs_py.bag.reader import BagReader, deserialized, open_bag
from ham_rc_msgs_py.bag.repair import RepairResult, repair
from ham_rc_msgs_py.bag.writer import BagWriter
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
    "TOPIC_TYPES",
    "VERSION",
    "BagError",
    "BagReader",
    "BagWriter",
    "RepairResult",
    "deserialized",
    "make_custom_data",
    "open_bag",
    "repair",
    "topic_qos",
    "typestore",
]
