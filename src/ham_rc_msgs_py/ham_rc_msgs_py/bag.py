"""Bags of ham_rc runs: layout, writing, validated opening and repair after a crash.

The layout (shared with ``ham-rc analyze``):

* a rosbag2 directory written by :class:`rosbags.rosbag2.Writer` (bag version 9), storage
  ``mcap`` (default, ``<bag>/<bag>.mcap``) or ``sqlite3`` (``<bag>/<bag>.db3``);
* the topics of :data:`TOPIC_TYPES` (names in :data:`ham_rc_msgs_py.names.PROJECT_TOPICS`) with
  their standard types; each message is stored as the CDR bytes the recorder received, never
  re-serialized; the bag timestamp is the recorder's receive time on its node clock (sim time
  when the run is in sim time) in ns; connections carry the publishers' offered QoS;
* ``custom_data`` (strings): :data:`KEY_CONFIG_YAML` (the full text of the experiment config
  file), :data:`KEY_CONFIG_PATH`, :data:`KEY_SIM_TIME` (``"true"``/``"false"``),
  :data:`KEY_VERSION` and :data:`KEY_RECORDER`.

Crash safety of :class:`BagWriter` (what the recorder node uses): rosbags' MCAP writer keeps
the open chunk in memory until it exceeds 1 MiB (≈ 7 s of 1 kHz joint states) and its sqlite3
writer commits only on close, so a SIGKILL would lose seconds, or everything. The writer
therefore closes the MCAP chunk (``McapWriter.close_chunk``) and flushes the file, or commits
the sqlite3 transaction, at least every ``flush_period_s`` (0.5 s), checked on every write and by
the recorder's timer. After a SIGKILL the file holds every chunk but the last
``flush_period_s`` of data (plus a record cut short by the kill); :func:`repair` rebuilds a
complete bag from it. metadata.yaml is written only on close, so the custom data is also kept
from the start in a small side file, :data:`RECORDING_MARKER`, which :func:`repair` uses and a
clean close removes.

Every user-facing problem is raised as :class:`BagError` with a one-line message.
"""

from __future__ import annotations

import os
import shutil
import sqlite3
import struct
import sys
import time
from binascii import crc32
from collections.abc import Iterable, Iterator, Mapping
from contextlib import suppress
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any

import yaml

from ham_rc_msgs_py import names

__all__ = [
    "BagError",
    "TOPIC_TYPES",
    "STORAGES",
    "KEY_CONFIG_YAML",
    "KEY_CONFIG_PATH",
    "KEY_SIM_TIME",
    "KEY_VERSION",
    "KEY_RECORDER",
    "VERSION",
    "RECORDER_ID",
    "RECORDING_MARKER",
    "BagReader",
    "BagWriter",
    "RepairResult",
    "custom_data",
    "make_custom_data",
    "open_bag",
    "repair",
    "topic_qos",
    "typestore",
]


class BagError(Exception):
    """A bag cannot be written, opened or repaired; the message is one line saying why."""

    def __init__(self, message: str) -> None:
        super().__init__(" ".join(str(message).split()))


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
_SUFFIX = {"mcap": ".mcap", "sqlite3": ".db3"}

KEY_CONFIG_YAML = "ham_rc.config_yaml"
KEY_CONFIG_PATH = "ham_rc.config_path"
KEY_SIM_TIME = "ham_rc.sim_time"
KEY_VERSION = "ham_rc.version"
KEY_RECORDER = "ham_rc.recorder"
VERSION = "0.1.0"
RECORDER_ID = "ham_rc recorder"

#: Side file in a bag being recorded: the custom data, for :func:`repair` (removed on close).
RECORDING_MARKER = "ham_rc_recording.yaml"

_MCAP_MAGIC = b"\x89MCAP0\r\n"


@lru_cache(maxsize=1)
def typestore():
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


def _os_error(exc: OSError) -> str:
    return exc.strerror or str(exc)


def topic_qos(topic: str):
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


# -- writing ---------------------------------------------------------------------------------
class BagWriter:
    """A rosbags Writer that reaches the file every ``flush_period_s`` (see module docstring).

    ``open()`` creates the bag (BagError if it exists, cannot be created, or if less than
    ``min_free_bytes`` are free on its file system); ``add_topic`` then ``write`` raw CDR;
    ``flush()`` forces data to the file; ``close()`` writes the summary and metadata.yaml.
    """

    def __init__(self, path: str | Path, storage: str = "mcap",
                 custom: Mapping[str, str] | None = None, flush_period_s: float = 0.5,
                 min_free_bytes: int = 0) -> None:
        if storage not in STORAGES:
            raise BagError(f"storage must be one of {', '.join(STORAGES)}, got {storage!r}")
        self.path = Path(path)
        self.storage = storage
        self.custom = dict(custom or {})
        self.flush_period_s = float(flush_period_s)
        self.min_free_bytes = int(min_free_bytes)
        self.counts: dict[str, int] = {}
        self._writer: Any = None
        self._connections: dict[str, Any] = {}
        self._last_flush = time.monotonic()
        self._dirty = False

    # lifetime
    def open(self) -> BagWriter:
        from rosbags.rosbag2 import StoragePlugin, Writer, WriterError

        if self.path.exists() or self.path.is_symlink():
            raise BagError(f"{self.path} exists already; a bag is never overwritten")
        parent = self.path.absolute().parent
        while not parent.exists() and parent != parent.parent:  # the writer creates parents
            parent = parent.parent
        if not parent.is_dir():
            raise BagError(f"cannot create bag {self.path}: {parent} is not a directory")
        plugin = StoragePlugin.MCAP if self.storage == "mcap" else StoragePlugin.SQLITE3
        writer = Writer(self.path, version=9, storage_plugin=plugin)
        for key, value in self.custom.items():
            writer.set_custom_data(key, value)
        try:
            writer.open()
        except WriterError as exc:
            raise BagError(f"cannot create bag {self.path}: {exc}") from None
        except OSError as exc:
            with suppress(OSError):
                self.path.rmdir()
            raise BagError(f"cannot create bag {self.path}: {_os_error(exc)}") from None
        self._writer = writer
        try:
            self.check_space()
        except BagError:
            self.abort()
            shutil.rmtree(self.path, ignore_errors=True)  # just created by us, empty
            raise
        try:
            marker = self.path / RECORDING_MARKER
            marker.write_text(yaml.safe_dump(
                {"storage": self.storage, "custom_data": self.custom}, sort_keys=True))
            if self.storage == "sqlite3":
                # Short transactions; the journal makes a commit atomic under SIGKILL.
                writer.storage.conn.commit()
            self.flush()
        except OSError as exc:
            self.abort()
            raise BagError(f"cannot write bag {self.path}: {_os_error(exc)}") from None
        return self

    @property
    def is_open(self) -> bool:
        return self._writer is not None

    def close(self) -> None:
        """Write the last chunk, the summary and metadata.yaml; remove the side file.

        On an I/O error (disk full) the storage file is left as it is (complete up to the last
        flush) together with the side file, and BagError says to run ``repair``.
        """
        writer, self._writer = self._writer, None
        if writer is None:
            return
        try:
            writer.close()
        except OSError as exc:
            with suppress(Exception):
                writer.abort()
            raise BagError(f"could not close bag {self.path} ({_os_error(exc)}); what was "
                           f"flushed is kept: `ham-rc bag repair {self.path}` rebuilds it") from None
        with suppress(OSError):
            (self.path / RECORDING_MARKER).unlink()

    def abort(self) -> None:
        """Close the storage file without summary (keeps what was flushed, for repair)."""
        writer, self._writer = self._writer, None
        if writer is not None:
            with suppress(Exception):
                writer.abort()

    # topics and messages
    def has_topic(self, topic: str) -> bool:
        return topic in self._connections

    def add_topic(self, topic: str, msgtype: str, offered_qos: Iterable[Any] = ()) -> None:
        """Add a connection (``offered_qos``: rosbags ``Qos`` values)."""
        store = typestore()
        if msgtype in store.types:
            kwargs: dict[str, Any] = {"typestore": store}
        else:
            msgdef, rihs01 = _msgdef_from_share(msgtype)
            kwargs = {"msgdef": msgdef, "rihs01": rihs01}
        self._connections[topic] = self._writer.add_connection(
            topic, msgtype, offered_qos_profiles=list(offered_qos), **kwargs)
        self.counts[topic] = 0

    def write(self, topic: str, timestamp_ns: int, data: bytes) -> None:
        """Write one message (raw CDR); flush if the last flush is ``flush_period_s`` old."""
        self._writer.write(self._connections[topic], timestamp_ns, data)
        self.counts[topic] += 1
        self._dirty = True
        if time.monotonic() - self._last_flush >= self.flush_period_s:
            self.flush()

    def flush_due(self) -> bool:
        """Whether data is waiting and the last flush is at least ``flush_period_s`` old."""
        return self._dirty and time.monotonic() - self._last_flush >= self.flush_period_s

    def flush(self) -> None:
        """Make everything written so far reach the file (OSError passes through)."""
        self._last_flush = time.monotonic()
        writer = self._writer
        if writer is None or writer.storage is None:
            return
        storage = writer.storage
        if self.storage == "mcap":
            if storage.chunk.msgs:  # never an empty chunk (it would have no valid times)
                storage.close_chunk()
            storage.bio.flush()
        elif self._dirty:
            storage.conn.commit()
        self._dirty = False

    def check_space(self, where: Path | None = None) -> None:
        """BagError if fewer than ``min_free_bytes`` are free where the bag is written."""
        if self.min_free_bytes <= 0:
            return
        where = where or self.path
        try:
            stat = os.statvfs(where)
        except OSError:
            return
        free = stat.f_bavail * stat.f_frsize
        if free < self.min_free_bytes:
            raise BagError(f"only {free / 2**20:.1f} MiB free on the file system of {where} "
                           f"(need {self.min_free_bytes / 2**20:.0f} MiB)")


def _msg_file(pkg: str, base: str) -> Path | None:
    """``share/<pkg>/msg/<base>.msg`` under AMENT_PREFIX_PATH or this Python's prefix."""
    prefixes = [p for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    for prefix in prefixes + [sys.prefix]:
        candidate = Path(prefix, "share", pkg, "msg", f"{base}.msg")
        if candidate.is_file():
            return candidate
    return None


def _msgdef_from_share(msgtype: str) -> tuple[str, str]:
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


# -- reading ---------------------------------------------------------------------------------
def _reader_class():
    from rosbags.rosbag2 import Reader

    class _BagReader(Reader):
        """An opened rosbags Reader; ``with`` does not open it a second time."""

        def __enter__(self):
            if not self.is_open:
                self.open()
            return self

        @property
        def custom_data(self) -> dict[str, str]:
            """The bag's custom data (metadata.yaml ``custom_data``), empty if none."""
            self._check_open()
            return dict(getattr(self.storage.metadata, "custom", None) or {})

    return _BagReader


BagReader = Any  # an opened rosbags.rosbag2.Reader (see open_bag)


def _storage_files(path: Path) -> list[Path]:
    return sorted(p for p in path.iterdir()
                  if p.suffix in (".mcap", ".db3") and p.is_file()) if path.is_dir() else []


def open_bag(path: str | Path, require_topics: Iterable[str] = ()) -> BagReader:
    """Open and check the bag at ``path``; return an opened rosbags Reader.

    Use it as ``with open_bag(path) as reader:`` (or close it). Raises BagError, one line, if
    ``path`` does not exist, is not a directory, is not a rosbag2 bag, was not closed (the
    recorder was killed: run :func:`repair`), has invalid metadata, a missing, truncated or
    damaged storage file, or has no messages on one of ``require_topics``.
    """
    from rosbags.rosbag2 import ReaderError

    path = Path(path)
    if not path.exists():
        raise BagError(f"{path}: no such bag (the path does not exist)")
    if not path.is_dir():
        hint = " (give the bag directory, not its storage file)" if path.suffix in (
            ".mcap", ".db3") else ""
        raise BagError(f"{path}: not a bag: a rosbag2 bag is a directory{hint}")
    if not (path / "metadata.yaml").is_file():
        if _storage_files(path):
            raise BagError(f"{path}: the bag was not closed (no metadata.yaml; was the recorder "
                           f"killed?): `ham-rc bag repair {path}` rebuilds it")
        raise BagError(f"{path}: not a rosbag2 bag (no metadata.yaml)")
    reader = _reader_class()(path)
    try:
        reader.open()
    except ReaderError as exc:
        raise BagError(f"{path}: {_reader_problem(str(exc), path)}") from None
    except (OSError, sqlite3.Error, struct.error, ValueError, KeyError, TypeError,
            AttributeError, AssertionError, IndexError) as exc:
        raise BagError(f"{path}: unreadable bag ({type(exc).__name__}: {exc})") from None
    try:
        counts: dict[str, int] = {}
        for conn in reader.connections:
            counts[conn.topic] = counts.get(conn.topic, 0) + conn.msgcount
        for topic in require_topics:
            if not counts.get(topic):
                raise BagError(f"{path}: the bag has no {topic} messages")
    except BaseException:
        reader.close()
        raise
    return reader


def _reader_problem(text: str, path: Path) -> str:
    text = " ".join(text.split()).rstrip(".")
    low = text.lower()
    if any(w in low for w in ("magic", "footer", "summary", "malformed", "not a database",
                              "truncated", "missing tables")):
        return (f"the storage file is truncated or damaged ({text}): "
                f"`ham-rc bag repair {path}` rebuilds what it holds")
    if "metadata" in low or "yaml" in low:
        return f"invalid metadata.yaml ({text})"
    return text


def custom_data(reader: BagReader) -> dict[str, str]:
    """The custom data of an opened bag (empty if it has none)."""
    return dict(getattr(reader.storage.metadata, "custom", None) or {})


# -- repair ----------------------------------------------------------------------------------
@dataclass
class RepairResult:
    """What :func:`repair` did."""

    path: Path
    storage: str
    repaired: bool
    messages: int = 0
    topics: dict[str, int] = field(default_factory=dict)
    original: Path | None = None
    damage: str | None = None  # why the scan stopped before the end, if it did
    custom_data: bool = False

    def summary(self) -> str:
        if not self.repaired:
            return f"{self.path}: the bag is complete, nothing to repair"
        stop = f"; scan stopped at {self.damage}" if self.damage else ""
        custom = "" if self.custom_data else "; no custom data found"
        return (f"{self.path}: rebuilt with {self.messages} messages on {len(self.topics)} "
                f"topics{stop}{custom}; original kept as {self.original}")


def repair(path: str | Path, force: bool = False) -> RepairResult:
    """Rebuild a complete bag from the storage file of a recording that was killed.

    Like ``ros2 bag reindex``, but also recovering the data of an MCAP file without summary or
    footer: the MCAP file is scanned record by record from the start and the scan stops at the
    first record that is cut short or damaged (length beyond the end, bad chunk size, CRC or
    compression, malformed record); a chunk is kept whole or not at all. A sqlite3 file is
    read with sqlite's own recovery (an interrupted transaction is rolled back), up to the last
    commit. What the recorder had not flushed yet (≤ ``flush_period_s`` = 0.5 s) is lost.

    The repaired bag is written with rosbags (bag version 9, same storage) beside the bag
    and moved in: ``<bag>/<bag>.mcap`` (or ``.db3``) and ``metadata.yaml`` are the new ones; the
    original storage file is kept as ``<bag>/<bag>.mcap.orig`` (``.db3.orig``, with its
    ``-journal``), a former metadata.yaml as ``metadata.yaml.orig``. Custom data comes from the
    recorder's side file (:data:`RECORDING_MARKER`, then removed) or the old metadata.yaml.

    A bag that opens fine is left alone unless ``force``. Raises BagError (one line) if
    ``path`` is not a bag directory with one storage file, or if the repaired bag cannot be
    written.
    """
    path = Path(path)
    if not path.is_dir():
        raise BagError(f"{path}: not a bag directory" if path.exists() else
                       f"{path}: no such bag (the path does not exist)")
    files = [p for p in _storage_files(path) if p.stem == path.name] or _storage_files(path)
    if len(files) != 1:
        raise BagError(f"{path}: expected one .mcap or .db3 storage file in the bag, found "
                       f"{len(files)}")
    source = files[0]
    storage = "mcap" if source.suffix == ".mcap" else "sqlite3"
    if not force and (path / "metadata.yaml").exists():
        try:
            open_bag(path).close()
        except BagError:
            pass
        else:
            return RepairResult(path, storage, repaired=False)
    custom = _recover_custom_data(path)
    original = _free_name(source.with_name(source.name + ".orig"))
    work = path.absolute().parent / f".{path.name}.repair-{os.getpid()}"
    if work.exists():
        shutil.rmtree(work)
    work.mkdir()
    try:
        new = work / path.name
        writer = BagWriter(new, storage, custom, flush_period_s=float("inf"))
        writer.open()
        result = RepairResult(path, storage, repaired=True, custom_data=bool(custom))
        try:
            if storage == "mcap":
                result.damage = _copy_mcap(source, writer)
            else:
                result.damage = _copy_sqlite(source, writer, work)
            writer.close()
        except BaseException:
            writer.abort()
            raise
        result.topics = dict(writer.counts)
        result.messages = sum(writer.counts.values())
        # Swap in: keep the original, then move the new files into the bag directory.
        source.rename(original)
        for suffix in ("-journal", "-wal", "-shm"):
            side = source.with_name(source.name + suffix)
            if side.exists():
                side.rename(original.with_name(original.name + suffix))
        if (path / "metadata.yaml").exists():
            (path / "metadata.yaml").rename(_free_name(path / "metadata.yaml.orig"))
        new_storage = new / f"{path.name}{_SUFFIX[storage]}"
        new_storage.rename(path / new_storage.name)
        (new / "metadata.yaml").rename(path / "metadata.yaml")
        with suppress(OSError):
            (path / RECORDING_MARKER).unlink()
        result.original = original
        return result
    except OSError as exc:
        raise BagError(f"{path}: cannot write the repaired bag: {_os_error(exc)}") from None
    finally:
        shutil.rmtree(work, ignore_errors=True)


def _free_name(candidate: Path) -> Path:
    n, name = 1, candidate
    while name.exists():
        n += 1
        name = candidate.with_name(f"{candidate.name}{n}")
    return name


def _recover_custom_data(path: Path) -> dict[str, str]:
    for source, key in ((path / RECORDING_MARKER, None),
                        (path / "metadata.yaml", "rosbag2_bagfile_information")):
        try:
            tree = yaml.safe_load(source.read_text())
            if key is not None:
                tree = tree[key]
            custom = tree["custom_data"]
            if isinstance(custom, dict) and custom:
                return {str(k): str(v) for k, v in custom.items()}
        except Exception:  # noqa: BLE001 - missing or damaged: try the next source
            continue
    return {}


class _Damaged(Exception):
    pass


def _rd_str(buf: memoryview, pos: int) -> tuple[str, int]:
    (n,) = struct.unpack_from("<I", buf, pos)
    end = pos + 4 + n
    if end > len(buf):
        raise _Damaged("string beyond its record")
    return bytes(buf[pos + 4:end]).decode(), end


def _rd_bytes(buf: memoryview, pos: int, fmt: str = "<I") -> tuple[bytes, int]:
    size = struct.calcsize(fmt)
    (n,) = struct.unpack_from(fmt, buf, pos)
    end = pos + size + n
    if end > len(buf):
        raise _Damaged("field beyond its record")
    return bytes(buf[pos + size:end]), end


class _McapCopy:
    """Feeds the schemas, channels and messages of an MCAP data section to a BagWriter."""

    def __init__(self, writer: BagWriter) -> None:
        self.writer = writer
        self.schemas: dict[int, tuple[str, str, str]] = {}
        self.topics: dict[int, str] = {}

    def record(self, op: int, body: memoryview) -> None:
        try:
            if op == 0x03:  # Schema
                (sid,) = struct.unpack_from("<H", body, 0)
                name, pos = _rd_str(body, 2)
                encoding, pos = _rd_str(body, pos)
                data, _ = _rd_bytes(body, pos)
                self.schemas[sid] = (name, encoding, data.decode())
            elif op == 0x04:  # Channel
                cid, sid = struct.unpack_from("<HH", body, 0)
                topic, pos = _rd_str(body, 4)
                encoding, pos = _rd_str(body, pos)
                meta, _ = _rd_bytes(body, pos)
                if cid not in self.topics:
                    self._add_channel(cid, sid, topic, encoding, meta)
            elif op == 0x05:  # Message
                cid, _seq, log_time, _pub = struct.unpack_from("<HIQQ", body, 0)
                topic = self.topics.get(cid)
                if topic is None:
                    raise _Damaged(f"message on undeclared channel {cid}")
                self.writer.write(topic, log_time, bytes(body[22:]))
        except (struct.error, UnicodeDecodeError) as exc:
            raise _Damaged(f"malformed record 0x{op:02x} ({exc})") from None

    def _add_channel(self, cid: int, sid: int, topic: str, encoding: str, meta: bytes) -> None:
        from rosbags.rosbag2.metadata import parse_qos

        if sid not in self.schemas:
            raise _Damaged(f"channel {topic} refers to unknown schema {sid}")
        msgtype, schema_encoding, msgdef = self.schemas[sid]
        qos_text = ""
        mbuf, pos = memoryview(meta), 0
        while pos < len(mbuf):
            key, pos = _rd_str(mbuf, pos)
            value, pos = _rd_str(mbuf, pos)
            if key == "offered_qos_profiles":
                qos_text = value
        try:
            offered = parse_qos(qos_text)
        except Exception:  # noqa: BLE001 - QoS is informational only
            offered = []
        if self.writer.has_topic(topic):
            raise _Damaged(f"channel {topic} declared twice")
        try:
            self.writer.add_topic(topic, msgtype, offered)
        except BagError:
            # A type outside the Jazzy store and not installed: keep the recorded definition.
            rihs01 = _hash_msgdef(msgtype, msgdef)
            conn = self.writer._writer.add_connection(
                topic, msgtype, msgdef=msgdef, rihs01=rihs01, serialization_format=encoding,
                offered_qos_profiles=offered)
            self.writer._connections[topic] = conn
            self.writer.counts[topic] = 0
        del schema_encoding
        self.topics[cid] = topic


def _hash_msgdef(msgtype: str, msgdef: str) -> str:
    from rosbags.typesys import get_types_from_msg
    from rosbags.typesys.store import Typestore

    try:
        store = Typestore()
        store.register(get_types_from_msg(msgdef, msgtype))
        return store.hash_rihs01(msgtype)
    except Exception:  # noqa: BLE001
        return "RIHS01_" + "0" * 64


def _decompress(data: bytes, compression: str) -> bytes:
    if compression == "":
        return data
    if compression == "zstd":
        try:
            from compression import zstd  # type: ignore[import-not-found]
        except ImportError:
            from backports import zstd
        return zstd.decompress(data)
    if compression == "lz4":
        from lz4.frame import decompress

        return decompress(data)
    raise _Damaged(f"unknown chunk compression {compression!r}")


def _copy_mcap(source: Path, writer: BagWriter) -> str | None:
    """Copy the readable prefix of an MCAP file; return where and why it stopped (or None)."""
    copy = _McapCopy(writer)
    with source.open("rb") as f:
        size = os.fstat(f.fileno()).st_size
        if f.read(8) != _MCAP_MAGIC:
            raise BagError(f"{source}: not an MCAP file (bad or missing magic)")
        pos = 8
        while True:
            if pos == size:
                return None
            if size - pos < 9:
                return f"byte {pos} (record header cut short)"
            op, length = struct.unpack("<BQ", f.read(9))
            if op == 0:
                return f"byte {pos} (invalid record opcode 0)"
            if length > size - pos - 9:
                return f"byte {pos} (record 0x{op:02x} of {length} bytes cut short)"
            body = memoryview(f.read(length))
            try:
                if op == 0x06:  # Chunk: all of it or nothing
                    _copy_chunk(copy, body)
                elif op in (0x0F, 0x02):  # DataEnd / Footer: the data section ends
                    return None
                else:
                    copy.record(op, body)
            except _Damaged as exc:
                return f"byte {pos} ({exc})"
            pos += 9 + length


def _copy_chunk(copy: _McapCopy, body: memoryview) -> None:
    try:
        _start, _end, usize, crc = struct.unpack_from("<QQQI", body, 0)
        compression, pos = _rd_str(body, 28)
        data, _ = _rd_bytes(body, pos, "<Q")
    except struct.error as exc:
        raise _Damaged(f"malformed chunk ({exc})") from None
    try:
        records = _decompress(data, compression)
    except _Damaged:
        raise
    except Exception as exc:  # noqa: BLE001 - any decoder error is damage
        raise _Damaged(f"chunk does not decompress ({exc})") from None
    if len(records) != usize:
        raise _Damaged(f"chunk size {len(records)} != {usize}")
    if crc and crc32(records) != crc:
        raise _Damaged("chunk CRC mismatch")
    # Parse the whole chunk first so that a damaged chunk contributes nothing.
    inner = memoryview(records)
    items, pos = [], 0
    while pos < len(inner):
        if len(inner) - pos < 9:
            raise _Damaged("chunk record header cut short")
        op, length = struct.unpack_from("<BQ", inner, pos)
        if pos + 9 + length > len(inner):
            raise _Damaged("chunk record cut short")
        items.append((op, inner[pos + 9:pos + 9 + length]))
        pos += 9 + length
    for op, rec in items:
        copy.record(op, rec)


def _copy_sqlite(source: Path, writer: BagWriter, work: Path) -> str | None:
    """Copy the committed content of a rosbag2 sqlite3 file; return why it stopped early."""
    # Work on a copy (with the journal, so sqlite rolls an interrupted transaction back):
    # the original stays byte for byte as it was.
    copy = work / f"work{_SUFFIX['sqlite3']}"
    shutil.copyfile(source, copy)
    for suffix in ("-journal", "-wal"):
        side = source.with_name(source.name + suffix)
        if side.exists():
            shutil.copyfile(side, copy.with_name(copy.name + suffix))
    from rosbags.rosbag2.metadata import parse_qos

    try:
        conn = sqlite3.connect(f"file:{copy}", uri=True)
    except sqlite3.Error as exc:
        raise BagError(f"{source}: not a sqlite3 file ({exc})") from None
    try:
        try:
            topics = conn.execute("SELECT id, name, type, serialization_format, "
                                  "offered_qos_profiles FROM topics").fetchall()
        except sqlite3.Error as exc:
            raise BagError(f"{source}: not a rosbag2 sqlite3 file ({exc})") from None
        by_id: dict[int, str] = {}
        for tid, name, msgtype, _fmt, qos_text in topics:
            try:
                offered = parse_qos(qos_text)
            except Exception:  # noqa: BLE001
                offered = []
            writer.add_topic(name, msgtype, offered)
            by_id[tid] = name
        try:
            for tid, stamp, data in conn.execute(
                    "SELECT topic_id, timestamp, data FROM messages ORDER BY id"):
                if tid in by_id:
                    writer.write(by_id[tid], stamp, bytes(data))
        except sqlite3.Error as exc:
            return f"a damaged page ({exc})"
        return None
    finally:
        conn.close()
