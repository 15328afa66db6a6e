"""Writing a ham_rc bag so that a crash loses at most ``flush_period_s`` of data.

rosbags' MCAP writer keeps the open chunk in memory until it exceeds 1 MiB (≈ 7 s of 1 kHz
joint states) and its sqlite3 writer commits only on close, so a SIGKILL would lose seconds, or
everything. :class:`BagWriter` therefore closes the MCAP chunk and flushes the file, or commits
the sqlite3 transaction, at least every ``flush_period_s`` (0.5 s). metadata.yaml is written only
on close, so the custom data is also kept from the start in a side file
(:data:`~ham_rc_msgs_py.bag.layout.RECORDING_MARKER`) that :func:`~ham_rc_msgs_py.bag.repair.repair`
uses and a clean close removes.
"""

from __future__ import annotations

import os
import shutil
import time
from collections.abc import Iterable, Mapping
from contextlib import suppress
from pathlib import Path
from typing import Any

import yaml

from ham_rc_msgs_py.bag.layout import RECORDING_MARKER, STORAGES, msgdef_from_share, typestore
from ham_rc_msgs_py.errors import BagError

__all__ = ["BagWriter", "os_error_text"]


def os_error_text(exc: OSError) -> str:
    """The one-line reason of an OSError (its strerror when it has one)."""
    return exc.strerror or str(exc)


class BagWriter:
    """A rosbags Writer that reaches the file every ``flush_period_s`` (see module docstring).

    ``open()`` creates the bag (BagError if it exists, cannot be created, or if less than
    ``min_free_bytes`` are free on its file system); ``add_topic`` then ``write`` raw CDR;
    ``flush()`` forces data to the file; ``close()`` writes the summary and metadata.yaml.
    """

    def __init__(
        self,
        path: str | Path,
        storage: str = "mcap",
        custom: Mapping[str, str] | None = None,
        flush_period_s: float = 0.5,
        min_free_bytes: int = 0,
    ) -> None:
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
            raise BagError(f"cannot create bag {self.path}: {os_error_text(exc)}") from None
        self._writer = writer
        try:
            self.check_space()
        except BagError:
            self.abort()
            shutil.rmtree(self.path, ignore_errors=True)  # just created by us, empty
            raise
        try:
            marker = self.path / RECORDING_MARKER
            marker.write_text(
                yaml.safe_dump(
                    {"storage": self.storage, "custom_data": self.custom}, sort_keys=True
                )
            )
            if self.storage == "sqlite3":
                # Short transactions; the journal makes a commit atomic under SIGKILL.
                storage: Any = writer.storage  # rosbags' sqlite3 storage: its connection
                storage.conn.commit()
            self.flush()
        except OSError as exc:
            self.abort()
            raise BagError(f"cannot write bag {self.path}: {os_error_text(exc)}") from None
        return self

    def __enter__(self) -> BagWriter:
        return self if self.is_open else self.open()

    def __exit__(self, exc_type: Any, exc: Any, tb: Any) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()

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
            raise BagError(
                f"could not close bag {self.path} ({os_error_text(exc)}); what was "
                f"flushed is kept: `ham-rc bag repair {self.path}` rebuilds it"
            ) from None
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
            msgdef, rihs01 = msgdef_from_share(msgtype)
            kwargs = {"msgdef": msgdef, "rihs01": rihs01}
        self._connections[topic] = self._writer.add_connection(
            topic, msgtype, offered_qos_profiles=list(offered_qos), **kwargs
        )
        self.counts[topic] = 0

    def add_recorded_topic(
        self,
        topic: str,
        msgtype: str,
        msgdef: str,
        rihs01: str,
        encoding: str,
        offered_qos: Iterable[Any] = (),
    ) -> None:
        """Add a connection with a given message definition (a type not installed here)."""
        self._connections[topic] = self._writer.add_connection(
            topic,
            msgtype,
            msgdef=msgdef,
            rihs01=rihs01,
            serialization_format=encoding,
            offered_qos_profiles=list(offered_qos),
        )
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
            raise BagError(
                f"only {free / 2**20:.1f} MiB free on the file system of {where} "
                f"(need {self.min_free_bytes / 2**20:.0f} MiB)"
            )
