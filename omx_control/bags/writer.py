"""The recorder's core (no rclpy): serialized CDR messages → a rosbag2 bag, and recovery of a killed one.

A bag is a directory ``DIR`` holding ``DIR.mcap`` (MCAP storage) and ``metadata.yaml`` (rosbag2 version 9),
written with ``rosbags`` (Jazzy typestore: the message definitions and type hashes). Both ``rosbags``
(AnyReader) and the ``mcap`` reader (CRC validation) read what `BagWriter.close` leaves.

Crash safety: rosbags' MCAP writer keeps the open chunk in memory (up to 1 MiB, ~7 s of 1 kHz
JointStates); `BagWriter` closes the chunk and flushes the file once its oldest message is
``chunk_period`` s old (checked on every write and by `flush_due`, which a node calls from a timer), so a
recorder killed with SIGKILL leaves complete chunks on disk up to ``chunk_period`` + one timer period ago.
`reindex` turns such a file (no summary, no footer, maybe a torn last record) back into a complete bag,
like ``ros2 bag reindex``. (The chunk hooks use rosbags' McapWriter internals — ``chunk``, ``close_chunk``,
``bio``, rosbags 0.11 — and fall back to rosbags' own 1 MiB chunks if they are missing.)
"""
from __future__ import annotations

import os
import shutil
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional, Sequence

from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.rosbag2.errors import WriterError
from rosbags.typesys import Stores, get_typestore

__all__ = ["BagError", "BagExistsError", "BagWriter", "ReindexReport", "make_qos", "reindex"]

DEFAULT_CHUNK_PERIOD_S = 0.5
"""s: the longest a message stays in memory before it is on disk (the loss bound of a killed recorder,
plus the flush timer's period)."""


class BagError(Exception):
    """A bag cannot be created, written or recovered; the message says what and where."""


class BagExistsError(BagError):
    """The output directory exists already (a bag is never overwritten)."""


def typestore():
    """The ROS 2 Jazzy typestore (message definitions, RIHS01 hashes) used for every bag here."""
    return get_typestore(Stores.ROS2_JAZZY)


def make_qos(reliability: int, durability: int, depth: int, history: int = 1, liveliness: int = 1) -> Qos:
    """A rosbags Qos from rmw enum values (rclpy's QoSProfile enums have the same numbers: reliable = 1,
    best effort = 2; transient local = 1, volatile = 2; keep last = 1); depth in messages."""
    infinite = QosTime(sec=0x7FFFFFFF, nsec=0xFFFFFFFF)
    return Qos(history=QosHistory(int(history)), depth=int(depth), reliability=QosReliability(int(reliability)),
               durability=QosDurability(int(durability)), deadline=infinite, lifespan=infinite,
               liveliness=QosLiveliness(int(liveliness)), liveliness_lease_duration=infinite,
               avoid_ros_namespace_conventions=False)


def _describe(exc: BaseException) -> str:
    return " ".join(str(exc).split()) or type(exc).__name__


class BagWriter:
    """Writes serialized (CDR) messages into a new rosbag2 MCAP bag.

    Args:
        path: bag directory to create; it must not exist (`BagExistsError`).
        chunk_period: s, the longest a written message waits in memory (see module doc).
        storage: "mcap" (default) or "sqlite3".

    Use: ``add_topic(name, "sensor_msgs/msg/JointState", qos)`` once per topic, ``write(name, cdr_bytes, t_ns)``
    per message (t_ns = the bag time stamp, int nanoseconds), ``flush_due()`` now and then, ``close()``.
    Every failure of the file system is raised as `BagError` naming the file and the reason; after one, the
    writer refuses further writes (`failed` holds the reason) and `close` leaves what it can.
    """

    def __init__(self, path: os.PathLike | str, *, chunk_period: float = DEFAULT_CHUNK_PERIOD_S,
                 storage: str = "mcap") -> None:
        self.path = Path(path)
        if self.path.exists() or self.path.is_symlink():
            raise BagExistsError(f"{self.path} exists already: not overwriting (choose a new output directory)")
        plugins = {"mcap": StoragePlugin.MCAP, "sqlite3": StoragePlugin.SQLITE3}
        if storage not in plugins:
            raise BagError(f"storage {storage!r}: expected 'mcap' or 'sqlite3'")
        self.chunk_period_ns = int(chunk_period * 1e9)
        self.counts: dict[str, int] = {}
        self.failed: Optional[str] = None
        self._types = typestore()
        self._connections: dict = {}
        self._chunk_since: Optional[int] = None  # monotonic ns of the oldest message not yet on disk
        self._writer = Writer(self.path, version=9, storage_plugin=plugins[storage])
        try:
            self._writer.open()
        except WriterError as exc:  # raced with another writer creating it
            raise BagExistsError(_describe(exc)) from None
        except OSError as exc:
            raise BagError(f"cannot create the bag {self.path}: {_describe(exc)}") from None
        storage_writer = self._writer.storage
        self._chunked = all(hasattr(storage_writer, a) for a in ("chunk", "close_chunk", "bio"))
        self.file = Path(getattr(storage_writer, "path", self.path))

    # ------------------------------------------------------------------ topics
    def knows_type(self, msgtype: str) -> bool:
        """True if the typestore has the definition of ``msgtype`` ("pkg/msg/Name")."""
        return msgtype in self._types.fielddefs

    def add_topic(self, topic: str, msgtype: str, qos: Sequence[Qos] = ()) -> None:
        """Register a topic (absolute name, e.g. "/joint_states") with its type and offered QoS profiles."""
        if topic in self._connections:
            raise BagError(f"topic {topic} added twice")
        if not self.knows_type(msgtype):
            raise BagError(f"topic {topic}: message type {msgtype} is not in the ROS 2 Jazzy typestore")
        self._check()
        self._connections[topic] = self._writer.add_connection(topic, msgtype, typestore=self._types,
                                                               offered_qos_profiles=list(qos))
        self.counts[topic] = 0

    @property
    def topics(self) -> list[str]:
        return list(self._connections)

    # ------------------------------------------------------------------ hot path
    def write(self, topic: str, data: bytes, timestamp_ns: int) -> None:
        """Append one serialized message (bytes as received) with its bag time stamp (ns)."""
        if self.failed is not None:
            raise BagError(self.failed)
        self._writer.write(self._connections[topic], timestamp_ns, data)
        self.counts[topic] += 1
        if self._chunked:
            now = time.monotonic_ns()
            if self._chunk_since is None:
                self._chunk_since = now
            elif now - self._chunk_since >= self.chunk_period_ns:
                self.flush()

    def flush_due(self) -> None:
        """Close the open chunk if its oldest message is ``chunk_period`` old (call from a timer)."""
        if self._chunk_since is not None and time.monotonic_ns() - self._chunk_since >= self.chunk_period_ns:
            self.flush()

    def flush(self) -> None:
        """Put every message written so far on disk as a complete MCAP chunk (OS buffers: survives SIGKILL)."""
        self._check()
        if not self._chunked:
            return
        storage = self._writer.storage
        try:
            if storage.chunk.msgs:
                storage.close_chunk()
            storage.bio.flush()
        except OSError as exc:
            self._fail(exc)
        self._chunk_since = None

    # ------------------------------------------------------------------ end
    @property
    def message_count(self) -> int:
        return sum(self.counts.values())

    def close(self) -> None:
        """Write the MCAP summary and metadata.yaml: a complete bag. Raises BagError on a file-system error
        (then the bag lacks its summary or metadata; `reindex` recovers the chunks that reached the disk)."""
        if self._writer.storage is None:
            return
        if self.failed is not None:
            self._abort()
            raise BagError(self.failed)
        try:
            self._writer.close()
        except OSError as exc:
            self._abort()
            raise BagError(f"closing {self.file} failed: {_describe(exc)}; {self._recovery_hint()}") from None

    def _abort(self) -> None:
        try:
            self._writer.abort()
        except OSError:
            pass

    def _check(self) -> None:
        if self.failed is not None:
            raise BagError(self.failed)

    def _fail(self, exc: OSError) -> None:
        self.failed = f"writing {self.file} failed: {_describe(exc)}; {self._recovery_hint()}"
        raise BagError(self.failed) from None

    def _recovery_hint(self) -> str:
        return (f"the messages already on disk stay readable after "
                f"'omx_recorder --reindex {self.path}'")


# ---------------------------------------------------------------------------------------------- reindex
@dataclass
class ReindexReport:
    """What `reindex` did: messages kept per topic, bytes of the torn tail dropped, the reason it stopped."""
    path: Path
    counts: dict[str, int] = field(default_factory=dict)
    dropped_bytes: int = 0
    stopped_by: str = ""
    last_ns: Optional[int] = None

    @property
    def message_count(self) -> int:
        return sum(self.counts.values())


def reindex(path: os.PathLike | str) -> ReindexReport:
    """Recover a bag left by a killed recorder: ``DIR`` with one ``*.mcap`` without summary/footer (or with a
    torn last record) and no metadata.yaml. Every complete chunk is kept (CRCs checked where present); the
    MCAP file is rewritten complete and metadata.yaml created. Raises BagError with the reason if ``path`` is
    not such a bag; a bag that has its metadata.yaml already is left alone (report.stopped_by says so)."""
    import mcap.records as records
    from mcap.stream_reader import StreamReader
    from rosbags.rosbag2.metadata import parse_qos

    path = Path(path)
    if not path.is_dir():
        raise BagError(f"{path}: no such bag directory")
    report = ReindexReport(path)
    if (path / "metadata.yaml").exists():
        report.stopped_by = "complete already (metadata.yaml present): nothing to do"
        return report
    files = sorted(path.glob("*.mcap"))
    if len(files) != 1:
        raise BagError(f"{path}: expected one .mcap file to reindex, found {len(files)}")
    source = files[0]
    scratch = path / ".reindex"
    if scratch.exists():
        shutil.rmtree(scratch)
    scratch.mkdir()
    out = None
    try:
        out = BagWriter(scratch / source.stem, chunk_period=3600.0)
        schemas: dict[int, records.Schema] = {}
        topics: dict[int, str] = {}
        size = source.stat().st_size
        good_end = 0
        with open(source, "rb") as stream:
            reader = StreamReader(stream, validate_crcs=True)
            try:
                for record in reader.records:
                    if isinstance(record, records.Schema):
                        schemas[record.id] = record
                    elif isinstance(record, records.Channel):
                        schema = schemas.get(record.schema_id)
                        if schema is None or not out.knows_type(schema.name):
                            continue  # unknown types cannot be rewritten with their hashes: skipped
                        qos = parse_qos(record.metadata.get("offered_qos_profiles", "") or [])
                        if record.topic not in out.counts:
                            out.add_topic(record.topic, schema.name, qos)
                        topics[record.id] = record.topic
                    elif isinstance(record, records.Message):
                        topic = topics.get(record.channel_id)
                        if topic is not None:
                            out.write(topic, record.data, record.log_time)
                            if report.last_ns is None or record.log_time > report.last_ns:
                                report.last_ns = record.log_time
                    elif isinstance(record, records.Footer):
                        break
                    good_end = stream.tell()
                report.stopped_by = "end of file"
            except Exception as exc:  # noqa: BLE001 - a torn tail: keep what was complete
                report.stopped_by = f"torn record at the end ({_describe(exc)})"
        if report.stopped_by != "end of file":
            report.dropped_bytes = max(0, size - good_end)
            if report.dropped_bytes == 0:
                report.stopped_by = "the file ends without its summary (the recorder did not close it)"
        report.counts = dict(out.counts)
        out.close()
        os.replace(out.file, source.with_name(out.file.name))
        os.replace(out.path / "metadata.yaml", path / "metadata.yaml")
    except OSError as exc:
        raise BagError(f"reindexing {source} failed: {_describe(exc)}") from None
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
    return report
