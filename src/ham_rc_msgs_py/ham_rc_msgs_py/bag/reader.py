"""Opening a ham_rc bag with checks, and reading its messages: the one way to read a bag.

``with open_bag(path) as reader:`` gives an opened rosbags Reader (its ``connections``,
``messages()``, ``custom_data``…); :func:`deserialized` yields its messages decoded with the
Jazzy type store and the bag's own message definitions. Every problem is a
:class:`~ham_rc_msgs_py.errors.BagError` with one line.
"""

from __future__ import annotations

import sqlite3
import struct
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any

from rosbags.rosbag2 import Reader, ReaderError

from ham_rc_msgs_py.bag.layout import reading_typestore, storage_files
from ham_rc_msgs_py.errors import BagError

__all__ = ["BagReader", "deserialized", "open_bag"]

#: What rosbags raises on a damaged file, besides its own ReaderError.
_DAMAGE = (
    OSError,
    sqlite3.Error,
    struct.error,
    ValueError,
    KeyError,
    TypeError,
    AttributeError,
    AssertionError,
    IndexError,
)


class BagReader(Reader):
    """An opened rosbags Reader; ``with`` does not open it a second time."""

    def __enter__(self) -> BagReader:
        if not self.is_open:
            self.open()
        return self

    @property
    def custom_data(self) -> dict[str, str]:
        """The bag's custom data (metadata.yaml ``custom_data``), empty if none."""
        self._check_open()
        return dict(getattr(self.storage.metadata, "custom", None) or {})

    @property
    def storage_name(self) -> str:
        """``mcap`` or ``sqlite3``: the storage plugin of the bag's files."""
        plugins = {
            type(s).__module__.rsplit("_", 1)[-1] for s in getattr(self.storage, "storages", [])
        }
        return ", ".join(sorted(plugins)) or type(self.storage).__name__


def open_bag(path: str | Path, require_topics: Iterable[str] = ()) -> BagReader:
    """Open and check the bag at ``path``; return an opened :class:`BagReader`.

    Raises BagError if ``path`` does not exist, is not a directory, is not a rosbag2 bag, was
    not closed (the recorder was killed: repair it), has invalid metadata, a missing, truncated
    or damaged storage file, or has no messages on one of ``require_topics``.
    """
    path = Path(path)
    if not path.exists():
        raise BagError(f"{path}: no such bag (the path does not exist)")
    if not path.is_dir():
        hint = (
            " (give the bag directory, not its storage file)"
            if path.suffix in (".mcap", ".db3")
            else ""
        )
        raise BagError(f"{path}: not a bag: a rosbag2 bag is a directory{hint}")
    if not (path / "metadata.yaml").is_file():
        if storage_files(path):
            raise BagError(
                f"{path}: the bag was not closed (no metadata.yaml; was the recorder "
                f"killed?): `ham-rc bag repair {path}` rebuilds it"
            )
        raise BagError(f"{path}: not a rosbag2 bag (no metadata.yaml)")
    reader = BagReader(path)
    try:
        reader.open()
    except ReaderError as exc:
        raise BagError(f"{path}: {_reader_problem(str(exc), path)}") from None
    except _DAMAGE as exc:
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


def deserialized(
    reader: BagReader, connections: Iterable[Any] | None = None
) -> Iterator[tuple[Any, int, Any]]:
    """Yield ``(connection, timestamp_ns, message)`` in bag order, decoded from CDR with the
    types as the bag defines them (:func:`~ham_rc_msgs_py.bag.layout.reading_typestore`).

    BagError if the storage file turns out to be truncated or damaged while reading.
    """
    chosen = list(reader.connections if connections is None else connections)
    store = reading_typestore(chosen)
    try:
        for conn, timestamp, raw in reader.messages(connections=chosen):
            yield conn, timestamp, store.deserialize_cdr(raw, conn.msgtype)
    except (ReaderError, *_DAMAGE) as exc:
        raise BagError(
            f"{reader.path}: cannot read the bag's messages, truncated or corrupt? "
            f"({type(exc).__name__}: {exc})"
        ) from None


def _reader_problem(text: str, path: Path) -> str:
    text = " ".join(text.split()).rstrip(".")
    low = text.lower()
    if any(
        w in low
        for w in (
            "magic",
            "footer",
            "summary",
            "malformed",
            "not a database",
            "truncated",
            "missing tables",
        )
    ):
        return (
            f"the storage file is truncated or damaged ({text}): "
            f"`ham-rc bag repair {path}` rebuilds what it holds"
        )
    if "metadata" in low or "yaml" in low:
        return f"invalid metadata.yaml ({text})"
    return text
