"""rosbag2 reading and writing through rosbags (sqlite3 and mcap), with one-line errors.

- :func:`open_bag` opens a bag directory (or a bare ``.mcap`` / ``.db3`` file); every failure
  (missing path, not a bag, unreadable metadata, truncated or corrupt storage) is a
  :class:`BagError` whose message says what is wrong in one line.
- :func:`messages` yields ``(topic, log time ns, raw CDR bytes)`` in log-time order and turns a
  failure in the middle of the storage into a BagError naming how far it got;
  :func:`message_batches` yields the same in lists (an mcap chunk at a time) for bulk decoding,
  :func:`message_columns` as bag/mcap.py's MessageBatch (an indexed chunk's payloads left in
  the chunk until asked for).
- :class:`BagWriter` writes rclpy messages (``rclpy.serialization.serialize_message``) or raw
  CDR bytes; connection types come from the Jazzy typestore (the output types' from
  bag/schemas.py, generated from it), so the type hashes in the metadata are those rclpy
  computes; into mcap it writes the chunks' message records itself
  (the bytes rosbags writes, in a third of its time).  mcap chunks are zstd-compressed
  (transparent to every rosbag2 reader); sqlite3 is stored plain.  :meth:`BagWriter.close`
  always writes the index and ``metadata.yaml``, so whatever was written before an error or a
  signal stays readable.

Topic names: rosbag2 stores absolute names; :func:`resolve` makes a relative name (the
contract's ``slave/imu``) absolute under a namespace, :func:`parse_remaps` reads ``FROM:=TO``.
"""
from __future__ import annotations

import shutil
import struct
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator, Sequence

from . import mcap
from .schemas import SCHEMAS, typestore

#: Storage plugins of the writer, by their rosbag2 names.
STORAGES = ("mcap", "sqlite3")


class BagError(Exception):
    """A bag cannot be read or written; the message is one line for the user."""


class LazyTypestore:
    """:func:`typestore`'s ``deserialize_cdr``, the typestore loaded at the first call (for a
    fallback decoder that most runs never call: loading it is 0.1-0.2 s)."""

    def deserialize_cdr(self, raw: bytes, msgtype: str):
        return typestore().deserialize_cdr(raw, msgtype)


# ---------------------------------------------------------------------------- names
def resolve(name: str, namespace: str = "/") -> str:
    """Absolute topic name: ``name`` if it starts with '/', else ``namespace/name``."""
    if name.startswith("/"):
        return name
    ns = "/" + namespace.strip("/")
    return (ns.rstrip("/") + "/" + name).replace("//", "/")


def parse_remaps(items: Sequence[str], namespace: str = "/") -> dict[str, str]:
    """``FROM:=TO`` pairs -> {absolute FROM: absolute TO} (relative names under ``namespace``);
    BagError for a malformed pair."""
    out: dict[str, str] = {}
    for item in items:
        if ":=" not in item:
            raise BagError(f"--remap expects FROM:=TO, got {item!r}")
        src, dst = (s.strip() for s in item.split(":=", 1))
        if not src or not dst:
            raise BagError(f"--remap expects FROM:=TO with two topic names, got {item!r}")
        out[resolve(src, namespace)] = resolve(dst, namespace)
    return out


# ---------------------------------------------------------------------------- reading
def describe(err: BaseException) -> str:
    """An exception as one line without a trailing period."""
    text = " ".join(str(err).split()) or type(err).__name__
    return text.rstrip(".")


@contextmanager
def open_bag(path: str | Path) -> Iterator:
    """``with open_bag(path) as reader``: an open rosbags ``Reader`` of the bag at ``path``,
    closed afterwards; BagError for a path that is no readable rosbag2."""
    from rosbags.rosbag2 import Reader

    p = Path(path)
    if not p.exists():
        raise BagError(f"{p}: no such file or directory")
    if p.is_dir() and not (p / "metadata.yaml").exists():
        raise BagError(f"{p}: not a rosbag2 (no metadata.yaml in the directory)")
    if p.is_file() and p.suffix not in (".mcap", ".db3"):
        raise BagError(f"{p}: not a rosbag2 (expected a bag directory, a .mcap or a .db3 file)")
    try:
        reader = Reader(p)
        reader.open()
    except Exception as err:  # noqa: BLE001 - every storage failure becomes one line
        raise BagError(f"{p}: cannot open the bag ({describe(err)}); it is corrupt or "
                       "truncated (a recording that was not closed?)") from None
    try:
        yield reader
    finally:
        reader.close()


def topic_types(reader) -> dict[str, str]:
    """{topic: message type} of an open reader, e.g. ``sensor_msgs/msg/Imu``."""
    return {c.topic: c.msgtype for c in reader.connections}


def topic_listing(reader) -> str:
    """The bag's topics with type and count, one per line (for error messages)."""
    counts: dict[str, int] = {}
    for c in reader.connections:
        counts[c.topic] = counts.get(c.topic, 0) + c.msgcount
    types = topic_types(reader)
    return "\n".join(f"  {t}  [{types[t]}]  {counts[t]} messages" for t in sorted(types)) \
        or "  (none)"


def messages(reader, topics: Sequence[str] | None = None, start_ns: int | None = None,
             stop_ns: int | None = None) -> Iterator[tuple[str, int, bytes]]:
    """``(topic, log time ns, raw CDR)`` of ``topics`` (all if None) in log-time order, from
    ``start_ns`` (inclusive) to ``stop_ns`` (exclusive); BagError if the storage fails on the
    way (the messages before are delivered)."""
    for batch in message_batches(reader, topics, start_ns, stop_ns):
        yield from batch


#: Messages per batch of :func:`message_batches` where the storage has no chunks.
BATCH = 1000


def message_batches(reader, topics: Sequence[str] | None = None, start_ns: int | None = None,
                    stop_ns: int | None = None) -> Iterator[list[tuple[str, int, bytes]]]:
    """The messages of :func:`messages` in lists (an mcap chunk's, or :data:`BATCH` at a time),
    for decoding in bulk; BagError if the storage fails on the way (the batches before are
    delivered)."""
    for batch in message_columns(reader, topics, start_ns, stop_ns):
        yield batch.items()


def message_columns(reader, topics: Sequence[str] | None = None, start_ns: int | None = None,
                    stop_ns: int | None = None) -> Iterator[mcap.MessageBatch]:
    """The batches of :func:`message_batches` as :class:`mcap.MessageBatch` (an indexed mcap
    chunk's payloads cut only when asked for); BagError if the storage fails on the way (the
    batches before are delivered)."""
    conns = [c for c in reader.connections if topics is None or c.topic in topics]
    if not conns:
        return
    it = mcap.chunk_batches(reader, {c.topic for c in conns}, start_ns, stop_ns)
    if it is None:
        it = map(mcap.MessageBatch.of_items, _batched(
            (c.topic, log_ns, raw) for c, log_ns, raw in
            reader.messages(connections=conns, start=start_ns, stop=stop_ns)))
    n = 0
    while True:
        try:
            batch = next(it)
        except StopIteration:
            return
        except Exception as err:  # noqa: BLE001 - a storage failure mid-bag
            raise BagError(f"{reader.path}: the bag is corrupt after {n} messages "
                           f"({describe(err)})") from None
        n += len(batch)
        yield batch


def _batched(items: Iterator) -> Iterator[list]:
    """``items`` in lists of :data:`BATCH`; a failure of ``items`` delivers the list so far
    first, then raises."""
    batch: list = []
    try:
        for item in items:
            batch.append(item)
            if len(batch) == BATCH:
                yield batch
                batch = []
    except Exception:
        if batch:
            yield batch
        raise
    if batch:
        yield batch


def offered_qos(reader, topic: str):
    """The first offered QoS profile recorded for ``topic`` (rosbags ``Qos``), None if none."""
    for c in reader.connections:
        if c.topic == topic:
            profiles = getattr(c.ext, "offered_qos_profiles", None) or []
            if profiles:
                return profiles[0]
    return None


# ---------------------------------------------------------------------------- QoS
def qos_to_bag(profile):
    """rclpy QoSProfile -> rosbags ``Qos`` for a connection's offered_qos_profiles."""
    from rosbags.interfaces import (Qos, QosDurability, QosHistory, QosLiveliness,
                                    QosReliability, QosTime)

    def t(d):
        ns = d.nanoseconds
        return QosTime(ns // 1_000_000_000, ns % 1_000_000_000)

    return Qos(history=QosHistory(int(profile.history)), depth=int(profile.depth),
               reliability=QosReliability(int(profile.reliability)),
               durability=QosDurability(int(profile.durability)),
               deadline=t(profile.deadline), lifespan=t(profile.lifespan),
               liveliness=QosLiveliness(int(profile.liveliness)),
               liveliness_lease_duration=t(profile.liveliness_lease_duration),
               avoid_ros_namespace_conventions=bool(profile.avoid_ros_namespace_conventions))


_SET_HISTORY = ("KEEP_LAST", "KEEP_ALL")
_SET_POLICY = ("RELIABLE", "BEST_EFFORT", "VOLATILE", "TRANSIENT_LOCAL")


def qos_from_bag(qos, default):
    """rosbags ``Qos`` -> rclpy QoSProfile (history, depth, reliability, durability; the
    others default); each policy that is unknown or system default is taken from ``default``,
    all of it when ``qos`` is None."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    if qos is None:
        return default
    history = HistoryPolicy(qos.history.value) if qos.history.name in _SET_HISTORY \
        else default.history
    depth = qos.depth if history == HistoryPolicy.KEEP_ALL or qos.depth > 0 else default.depth
    reliability = (ReliabilityPolicy(qos.reliability.value)
                   if qos.reliability.name in _SET_POLICY else default.reliability)
    durability = (DurabilityPolicy(qos.durability.value)
                  if qos.durability.name in _SET_POLICY else default.durability)
    return QoSProfile(history=history, depth=depth, reliability=reliability,
                      durability=durability)


# ---------------------------------------------------------------------------- writing
def prepare_output(path: str | Path, overwrite: bool = False) -> Path:
    """Check that a bag can be created at ``path``; with ``overwrite`` remove an existing bag
    there first (only a directory holding a metadata.yaml, never anything else)."""
    p = Path(path)
    if p.exists():
        if not overwrite:
            raise BagError(f"{p} exists already (choose another output or pass --overwrite)")
        if not (p.is_dir() and (p / "metadata.yaml").exists()):
            raise BagError(f"{p} exists and is not a rosbag2; not removing it")
        shutil.rmtree(p)
    if not p.parent.exists():
        raise BagError(f"{p.parent}: no such directory for the output bag")
    return p


class BagWriter:
    """A new rosbag2 at ``path`` (which must not exist) with ``storage`` 'mcap' or 'sqlite3'.

    Use as a context manager (or call :meth:`close`); :meth:`add_topic` registers a topic and
    returns its connection, :meth:`write` writes an rclpy message, :meth:`write_raw` CDR bytes,
    :meth:`write_many` the CDR bytes of several topics at one log time (an epoch's outputs).
    """

    def __init__(self, path: str | Path, storage: str = "mcap"):
        from rosbags.rosbag2 import StoragePlugin, Writer

        if storage not in STORAGES:
            raise BagError(f"unknown storage {storage!r} (one of {', '.join(STORAGES)})")
        self.path = Path(path)
        self._writer = Writer(self.path, version=9,
                              storage_plugin=StoragePlugin[storage.upper()])
        if storage == "mcap":
            from rosbags.rosbag2 import CompressionFormat, CompressionMode

            self._writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
        try:
            self._writer.open()
        except Exception as err:  # noqa: BLE001
            raise BagError(f"{self.path}: cannot create the bag ({describe(err)})") from None
        self._connections: dict[str, object] = {}
        self.count = 0
        direct = mcap.direct_writer(self._writer)
        self._write = direct[0] if direct else self._writer.write
        self._write_many = direct[1] if direct else self._write_one_by_one
        from rclpy.serialization import serialize_message

        self._serialize = serialize_message

    def add_topic(self, topic: str, msgtype: str, qos=None):
        """Register ``topic`` of ``msgtype`` (e.g. ``sensor_msgs/msg/Imu``) offered with the
        rclpy QoSProfile ``qos`` (recorded for replay); its connection."""
        if topic in self._connections:
            return self._connections[topic]
        profiles = [qos_to_bag(qos)] if qos is not None else []
        if msgtype in SCHEMAS:      # the typestore's definition and hash, without loading it
            msgdef, rihs01 = SCHEMAS[msgtype]
            conn = self._writer.add_connection(topic, msgtype, msgdef=msgdef, rihs01=rihs01,
                                               offered_qos_profiles=profiles)
        else:
            ts = typestore()
            if msgtype not in ts.fielddefs:
                raise BagError(f"message type {msgtype!r} of {topic} is not a ROS 2 Jazzy "
                               "type known to rosbags")
            conn = self._writer.add_connection(topic, msgtype, typestore=ts,
                                               offered_qos_profiles=profiles)
        self._connections[topic] = conn
        return conn

    def write(self, conn, log_ns: int, msg) -> None:
        """Write an rclpy message at log time ``log_ns``."""
        self._write(conn, int(log_ns), self._serialize(msg))
        self.count += 1

    def write_raw(self, conn, log_ns: int, data: bytes) -> None:
        """Write serialised CDR bytes at log time ``log_ns``."""
        self._write(conn, int(log_ns), data)
        self.count += 1

    def write_many(self, log_ns: int, items: list) -> None:
        """Write ``(connection, CDR bytes)`` pairs, all at log time ``log_ns``, in order."""
        self._write_many(int(log_ns), items)
        self.count += len(items)

    def _write_one_by_one(self, log_ns: int, items: list) -> None:
        write = self._write
        for conn, data in items:
            write(conn, log_ns, data)

    def set_custom_data(self, key: str, value: str) -> None:
        """A key/value of the metadata's ``custom_data``."""
        self._writer.set_custom_data(key, value)

    def close(self) -> None:
        """Write the index and metadata.yaml (idempotent)."""
        if self._writer is not None:
            writer, self._writer = self._writer, None
            writer.close()

    def __enter__(self) -> "BagWriter":
        return self

    def __exit__(self, *exc) -> bool:
        self.close()
        return False


def message_class(msgtype: str):
    """The rclpy message class of a type string ``pkg/msg/Name`` (or ``pkg/Name``); BagError if
    its package is not installed."""
    import importlib

    parts = msgtype.split("/")
    if len(parts) == 2:
        parts = [parts[0], "msg", parts[1]]
    if len(parts) != 3:
        raise BagError(f"malformed message type {msgtype!r}")
    pkg, kind, name = parts
    try:
        return getattr(importlib.import_module(f"{pkg}.{kind}"), name)
    except (ImportError, AttributeError):
        raise BagError(f"message type {msgtype!r} is not installed (no Python module "
                       f"{pkg}.{kind} with {name})") from None


def type_string(msg_class) -> str:
    """``pkg/msg/Name`` of an rclpy message class."""
    module = msg_class.__module__.split(".")
    return f"{module[0]}/{module[1]}/{msg_class.__name__}"

