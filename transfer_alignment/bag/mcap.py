"""Reading and writing mcap chunks directly, beside rosbags (0.11) and equal to it: what
bag/io.py uses for a single-file mcap bag.

- :func:`chunk_batches`: the messages of a bag's chunks, a :class:`MessageBatch` per chunk,
  found from the chunk's message index (numpy, no Python code per message) or by walking its
  records, in rosbags' order (log time, ties in file order).
- :func:`direct_writer`: messages written into rosbags' pending chunk with rosbags' bytes and
  bookkeeping, an epoch's messages in one call.
"""
from __future__ import annotations

import struct

import numpy as np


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


_MCAP_RECORD = struct.Struct("<BQ")     # opcode, length
_MCAP_MESSAGE = struct.Struct("<HIQQ")  # channel id, sequence, log time, publish time
_MCAP_CRC = struct.Struct("<I")


def chunk_batches(reader, topics: set[str], start_ns: int | None, stop_ns: int | None):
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
        raise ValueError(f"chunk at offset {chunk.chunk_start_offset} is truncated")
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


_MCAP_MESSAGE_HEAD = struct.Struct("<BQHIQQ")  # opcode, length, channel, sequence, log, publish
#: Uncompressed size (bytes) at which rosbags' McapWriter closes a chunk.
_MCAP_CHUNK_BYTES = 2 ** 20


def direct_writer(writer):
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
