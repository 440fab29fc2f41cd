"""rosbag2 reading and writing through rosbags (sqlite3 and mcap), with one-line errors.

- :func:`open_bag` opens a bag directory (or a bare ``.mcap`` / ``.db3`` file); every failure
  (missing path, not a bag, unreadable metadata, truncated or corrupt storage) is a
  :class:`BagError` whose message says what is wrong in one line.
- :func:`messages` yields ``(topic, log time ns, raw CDR bytes)`` in log-time order and turns a
  failure in the middle of the storage into a BagError naming how far it got;
  :func:`message_batches` yields the same in lists (an mcap chunk at a time) for bulk decoding.
- :class:`BagWriter` writes rclpy messages (``rclpy.serialization.serialize_message``) or raw
  CDR bytes; connection types come from the Jazzy typestore, so the type hashes in the
  metadata are those rclpy computes; into mcap it writes the chunks' message records itself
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

import numpy as np

#: Storage plugins of the writer, by their rosbag2 names.
STORAGES = ("mcap", "sqlite3")


class BagError(Exception):
    """A bag cannot be read or written; the message is one line for the user."""


def typestore():
    """The rosbags typestore of ROS 2 Jazzy (pinned: ``Stores.LATEST`` is a later release)."""
    global _TYPESTORE
    if _TYPESTORE is None:
        from rosbags.typesys import Stores, get_typestore

        _TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
    return _TYPESTORE


_TYPESTORE = None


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


class MessageBatch:
    """The messages of one batch of :func:`message_columns`: ``topics`` and ``log_ns`` (lists,
    one entry per message in log-time order) and each topic's payloads in that order, as
    bytes (:meth:`payloads`) or, when they are of one length, as the rows of a uint8 array
    (:meth:`rows`).  An indexed mcap chunk's payloads stay in the chunk until asked for."""

    __slots__ = ("topics", "log_ns", "_items", "_raw", "_spans")

    def __init__(self, topics: list, log_ns: list, items: list | None = None,
                 raw: bytes | None = None, spans: dict | None = None):
        self.topics, self.log_ns = topics, log_ns
        self._items, self._raw, self._spans = items, raw, spans

    @classmethod
    def of_items(cls, items: list) -> "MessageBatch":
        """The batch of ``(topic, log time ns, payload)`` items (in log-time order)."""
        return cls([t for t, _, _ in items], [n for _, n, _ in items], items)

    def __len__(self) -> int:
        return len(self.topics)

    def items(self) -> list[tuple[str, int, bytes]]:
        """``(topic, log time ns, payload)`` of every message."""
        if self._items is None:
            raw, spans = self._raw, self._spans
            payloads = {t: iter(self.payloads(t)) for t in spans}
            self._items = list(zip(self.topics, self.log_ns,
                                   [next(payloads[t]) for t in self.topics]))
        return self._items

    def payloads(self, topic: str) -> list[bytes]:
        """The payloads of ``topic``'s messages."""
        if self._items is not None:
            return [raw for t, _, raw in self._items if t == topic]
        span = self._spans.get(topic)
        if span is None:
            return []
        starts, ends = span
        return list(map(self._raw.__getitem__, map(slice, starts.tolist(), ends.tolist())))

    def rows(self, topic: str) -> np.ndarray | None:
        """``topic``'s payloads as the rows of an (N, length) uint8 array; None when there are
        none or they differ in length."""
        if self._items is not None:
            raws = self.payloads(topic)
            if not raws or any(len(r) != len(raws[0]) for r in raws):
                return None
            return np.frombuffer(b"".join(raws), dtype=np.uint8).reshape(len(raws), -1)
        span = self._spans.get(topic)
        if span is None or not len(span[0]):
            return None
        starts, ends = span
        size = int(ends[0] - starts[0])
        if not (ends - starts == size).all():
            return None
        windows = np.lib.stride_tricks.sliding_window_view(
            np.frombuffer(self._raw, dtype=np.uint8), size)
        return windows[starts]


def message_columns(reader, topics: Sequence[str] | None = None, start_ns: int | None = None,
                    stop_ns: int | None = None) -> Iterator[MessageBatch]:
    """The batches of :func:`message_batches` as :class:`MessageBatch` (an indexed mcap
    chunk's payloads cut only when asked for); BagError if the storage fails on the way (the
    batches before are delivered)."""
    conns = [c for c in reader.connections if topics is None or c.topic in topics]
    if not conns:
        return
    it = _mcap_messages(reader, {c.topic for c in conns}, start_ns, stop_ns)
    if it is None:
        it = map(MessageBatch.of_items, _batched(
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


_MCAP_RECORD = struct.Struct("<BQ")     # opcode, length
_MCAP_MESSAGE = struct.Struct("<HIQQ")  # channel id, sequence, log time, publish time
_MCAP_CRC = struct.Struct("<I")


def _mcap_messages(reader, topics: set[str], start_ns: int | None, stop_ns: int | None):
    """The messages of a single-file, chunk-indexed mcap bag straight from its chunks, a list
    per chunk (about 1 us per message instead of rosbags' 5), in the same order as rosbags'
    reader: by log time, ties in file order.  None (use rosbags) for any other layout, or
    chunks that overlap in time.  Relies on the chunk index rosbags' McapReader keeps
    (rosbags 0.11)."""
    from rosbags.rosbag2.storage_mcap import McapReader, decompress

    storage = getattr(reader, "storage", None)
    files = [storage] if isinstance(storage, McapReader) else getattr(storage, "storages", [])
    if (len(files) != 1 or not isinstance(files[0], McapReader)
            or getattr(storage.metadata, "compression_mode", None)):
        return None
    mcap = files[0]
    chunks = sorted(mcap.chunks, key=lambda c: (c.message_start_time, c.chunk_start_offset))
    if not chunks or any(b.message_start_time < a.message_end_time or (
            b.message_start_time == a.message_end_time
            and b.chunk_start_offset < a.chunk_start_offset) for a, b in zip(chunks, chunks[1:])):
        return None
    channels = {c.id: c.topic for c in mcap.connections if c.topic in topics}
    lo = -1 if start_ns is None else start_ns
    hi = 2 ** 64 if stop_ns is None else stop_ns
    chunks = [c for c in chunks if c.message_end_time >= lo and c.message_start_time < hi
              and any(c.channel_count.get(i, 0) for i in channels)]
    # The message indexes are used when they list every message of the bag's metadata.
    listed = {t: 0 for t in topics}
    for c in mcap.chunks:
        for cid, count in c.channel_count.items():
            if cid in channels:
                listed[channels[cid]] += count
    recorded = {t: 0 for t in topics}
    for c in reader.connections:
        if c.topic in recorded:
            recorded[c.topic] += c.msgcount
    indexed = listed == recorded

    def generate():
        bio = mcap.bio
        for chunk in chunks:
            bio.seek(chunk.chunk_start_offset + 9 + 24)
            (crc,) = _MCAP_CRC.unpack(bio.read(4))
            bio.seek(chunk.chunk_start_offset + 9 + 40 + len(chunk.compression))
            raw = decompress(bio.read(chunk.compressed_size), chunk.compression,
                             chunk.uncompressed_size, crc)
            found = (_indexed_messages(bio, chunk, raw, channels, lo, hi) if indexed
                     else None)
            if found is None:
                found = MessageBatch.of_items(_walked_messages(chunk, raw, channels, lo, hi))
            if len(found):
                yield found

    return generate()


def _walked_messages(chunk, raw: bytes, channels: dict, lo: int, hi: int) -> list:
    """The messages of ``channels`` ({channel id: topic}) with ``lo <= log time < hi`` in the
    decompressed ``chunk`` ``raw``, record by record, in log-time order (ties in file order)."""
    found = []
    pos, end = 0, len(raw)
    while pos < end:
        op, size = _MCAP_RECORD.unpack_from(raw, pos)
        body = pos + 9
        pos = body + size
        if op == 0x05:
            cid, _, log_ns, _ = _MCAP_MESSAGE.unpack_from(raw, body)
            if cid in channels and lo <= log_ns < hi:
                found.append((channels[cid], log_ns, raw[body + 22:pos]))
    if pos != end:
        raise BagError(f"chunk at offset {chunk.chunk_start_offset} is truncated")
    found.sort(key=_log_time)       # stable: ties keep their order in the file
    return found


_MCAP_INDEX_HEAD = struct.Struct("<BQHI")    # opcode, length, channel id, array bytes


def _indexed_messages(bio, chunk, raw: bytes, channels: dict, lo: int, hi: int
                      ) -> MessageBatch | None:
    """The messages of :func:`_walked_messages` from the chunk's message index records
    (numpy, no Python code per message; the payloads left in ``raw``); None (walk the
    records) when an index is missing or does not match the records it points to (opcode,
    channel, log time, length within the chunk)."""
    cids, logs, offsets = [], [], []
    for cid in channels:
        where = chunk.message_index_offsets.get(cid)
        if where is None:
            if chunk.channel_count.get(cid, 0):
                return None
            continue
        bio.seek(where)
        head = bio.read(_MCAP_INDEX_HEAD.size)
        if len(head) < _MCAP_INDEX_HEAD.size:
            return None
        op, _, channel, size = _MCAP_INDEX_HEAD.unpack(head)
        if op != 0x07 or channel != cid or size % 16:
            return None
        pairs = np.frombuffer(bio.read(size), dtype="<u8")
        if len(pairs) != size // 8:
            return None
        pairs = pairs.reshape(-1, 2)
        logs.append(pairs[:, 0])
        offsets.append(pairs[:, 1].astype(np.int64))
        cids.append(np.full(len(pairs), cid, dtype=np.int64))
    if not logs:
        return MessageBatch([], [])
    log, off, cid = (np.concatenate(x) for x in (logs, offsets, cids))
    end = len(raw)
    if len(off) and (int(off.max()) > end - 31 or int(off.min()) < 0):
        return None
    buf = np.frombuffer(raw, dtype=np.uint8)
    head = buf[off[:, None] + np.arange(31)]    # opcode, length, channel, sequence, log, publish
    length = np.ascontiguousarray(head[:, 1:9]).view("<u8")[:, 0]
    if not ((head[:, 0] == 0x05).all()
            and (np.ascontiguousarray(head[:, 9:11]).view("<u2")[:, 0] == cid).all()
            and (np.ascontiguousarray(head[:, 15:23]).view("<u8")[:, 0] == log).all()
            and (length >= 22).all() and (length <= end - 9 - off).all()):
        return None
    order = np.lexsort((off, log))
    if lo > 0 or hi < 2 ** 64:
        sorted_log = log[order]
        order = order[(sorted_log >= max(lo, 0)) & (sorted_log < min(hi, 2 ** 64))]
    cid, start = cid[order], off[order] + 31
    stop = off[order] + 9 + length[order].astype(np.int64)
    ids: dict[str, list[int]] = {}
    for c, topic in channels.items():
        ids.setdefault(topic, []).append(c)
    spans = {}
    for topic, of_topic in ids.items():
        mine = np.isin(cid, of_topic)
        if mine.any():
            spans[topic] = (start[mine], stop[mine])
    return MessageBatch(list(map(channels.__getitem__, cid.tolist())), log[order].tolist(),
                        raw=raw, spans=spans)


def _log_time(item: tuple) -> int:
    return item[1]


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
        direct = _mcap_writer(self._writer)
        self._write = direct[0] if direct else self._writer.write
        self._write_many = direct[1] if direct else self._write_one_by_one
        from rclpy.serialization import serialize_message

        self._serialize = serialize_message

    def add_topic(self, topic: str, msgtype: str, qos=None):
        """Register ``topic`` of ``msgtype`` (e.g. ``sensor_msgs/msg/Imu``) offered with the
        rclpy QoSProfile ``qos`` (recorded for replay); its connection."""
        if topic in self._connections:
            return self._connections[topic]
        ts = typestore()
        if msgtype not in ts.fielddefs:
            raise BagError(f"message type {msgtype!r} of {topic} is not a ROS 2 Jazzy type "
                           "known to rosbags")
        profiles = [qos_to_bag(qos)] if qos is not None else []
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


_MCAP_MESSAGE_HEAD = struct.Struct("<BQHIQQ")  # opcode, length, channel, sequence, log, publish
#: Uncompressed size (bytes) at which rosbags' McapWriter closes a chunk.
_MCAP_CHUNK_BYTES = 2 ** 20


def _mcap_writer(writer):
    """``write(connection, log time ns, data)`` and ``write_many(log time ns, [(connection,
    data), ...])`` straight into the pending chunk of an open rosbags mcap ``writer``
    (compressed per chunk or not at all): the bytes and the bookkeeping of rosbags'
    ``Writer.write`` and ``McapWriter.write`` (rosbags 0.11), chunks closed where rosbags
    closes them, in one pack and two writes per message instead of about ten (3 us instead
    of 9), the bookkeeping of the log time once per ``write_many``; None for any other
    storage or compression, written by rosbags.  The connections must be the writer's."""
    from rosbags.rosbag2 import CompressionMode
    from rosbags.rosbag2.storage_mcap import McapWriter

    storage = writer.storage
    if type(storage) is not McapWriter or writer.compression_mode == CompressionMode.MESSAGE:
        return None
    counts, stats, head = writer.counts, storage.channel_stats, _MCAP_MESSAGE_HEAD.pack

    def stamp(timestamp: int) -> None:
        if timestamp < writer.min_timestamp:
            writer.min_timestamp = timestamp
        if timestamp > writer.max_timestamp:
            writer.max_timestamp = timestamp
        if timestamp < storage.message_start_time:
            storage.message_start_time = timestamp
        if timestamp > storage.message_end_time:
            storage.message_end_time = timestamp
        chunk = storage.chunk
        if timestamp < chunk.message_start_time:
            chunk.message_start_time = timestamp
        if timestamp > chunk.message_end_time:
            chunk.message_end_time = timestamp

    def write(connection, timestamp: int, data: bytes) -> None:
        write_many(timestamp, ((connection, data),))

    def write_many(timestamp: int, items) -> None:
        stamp(timestamp)
        chunk = storage.chunk
        bio, msgs = chunk.bio, chunk.msgs
        pos = bio.tell()
        parts: list = []
        for connection, data in items:
            if chunk is None:          # the chunk was closed before this message
                chunk = storage.chunk
                chunk.message_start_time = chunk.message_end_time = timestamp
                bio, msgs = chunk.bio, chunk.msgs
                pos = bio.tell()
            cid = connection.id
            counts[cid] += 1
            stats[cid] += 1
            msgs[cid].append((timestamp, pos))
            parts.append(head(0x05, 22 + len(data), cid, 0, timestamp, timestamp))
            parts.append(data)
            pos += 31 + len(data)
            if pos > _MCAP_CHUNK_BYTES:
                bio.write(b"".join(parts))
                parts = []
                storage.close_chunk()
                chunk = None
        if parts:
            bio.write(b"".join(parts))

    return write, write_many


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

