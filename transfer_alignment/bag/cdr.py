"""Fast CDR for the bag commands: decoding of the contract's input messages and encoding of
its output messages, at well over the aligner's speed.

Decoding: rosbags' generic deserialiser takes about 20 us per sensor_msgs/Imu and 40 us per
nav_msgs/Odometry (numpy arrays for every covariance); the three input types have fixed layouts
apart from their frame-id strings, so one ``struct.unpack_from`` of all their doubles and a few
slotted objects do it in a few microseconds.  The objects carry the message field names that
the intake (ros/intake.py, ros/convert.py) reads, covariances as tuples; anything else (other
types, big-endian or XCDR2 encapsulation) goes through rosbags (:func:`decoder`).  A batch of
odometry payloads of one layout (an mcap chunk's) decodes together (:data:`BULK`); a batch of
IMU payloads becomes columns (:func:`imu_columns`) that the intake checks and converts without
a message object (ros/imu_fields.imu_fields_many), as the objects cost most.

Encoding: ``rclpy.serialization.serialize_message`` takes 10-150 us per output message (the
status with its key/values the most); :func:`encoder` packs the output types of the contract
from the messages' fields directly and leaves every other type to rclpy.  It reads rclpy
messages or this module's objects of the same fields: align-bag's output builder fills those
(:data:`MESSAGE_CLASSES`, ros/convert.MessageTypes), as building an rclpy message takes 2-30 us.

CDR (little endian, encapsulation header 00 01 00 00): offsets are aligned relative to the
byte after the 4-byte header; a string is a uint32 length (with its NUL) then the bytes; a
sequence a uint32 count then the elements.
"""
from __future__ import annotations

import struct
from typing import Callable, Iterator

import numpy as np

from .messages import (MESSAGE_CLASSES, DiagnosticArray, DiagnosticStatus, Float64,  # noqa: F401
                       Header, Imu, KeyValue, NavSatFix, NavSatStatus, Odometry, Pose,
                       PoseWithCovariance, Quaternion, Time, Twist, TwistWithCovariance,
                       Vector3, Vector3Stamped)


_U32 = struct.Struct("<I")
_STAMP_LEN = struct.Struct("<iII")      # sec, nanosec, frame_id length
_IMU = struct.Struct("<37d")            # orientation 4, cov 9, rate 3, cov 9, accel 3, cov 9
_ODOM = struct.Struct("<85d")           # position 3, orientation 4, cov 36, twist 6, cov 36
_I8 = struct.Struct("<b")
_U16 = struct.Struct("<H")
_FIX = struct.Struct("<12dB")           # lat, lon, alt, cov 9, covariance type
_CDR_LE = b"\x00\x01"


# ---------------------------------------------------------------------------- decoding
def _header(raw: bytes) -> tuple[Header, int]:
    """The header at the start of the payload and the payload offset just after it."""
    sec, nanosec, n = _STAMP_LEN.unpack_from(raw, 4)
    end = 16 + n
    return Header(Time(sec, nanosec), raw[16:end - 1].decode()), end


def _string(raw: bytes, pos: int) -> tuple[str, int]:
    """A CDR string at raw offset ``pos`` (aligned to 4 first) and the offset after it."""
    pos += -(pos - 4) % 4
    (n,) = _U32.unpack_from(raw, pos)
    return raw[pos + 4:pos + 3 + n].decode(), pos + 4 + n


def imu(raw: bytes) -> Imu:
    """sensor_msgs/msg/Imu from little-endian CDR."""
    sec, nanosec, n = _STAMP_LEN.unpack_from(raw, 4)     # _header inline (200 Hz)
    end = 16 + n
    d = _IMU.unpack_from(raw, end + -(end - 4) % 8)
    return Imu(Header(Time(sec, nanosec), raw[16:end - 1].decode()),
               Quaternion(d[0], d[1], d[2], d[3]), d[4:13], Vector3(d[13], d[14], d[15]),
               d[16:25], Vector3(d[25], d[26], d[27]), d[28:37])


def odometry(raw: bytes) -> Odometry:
    """nav_msgs/msg/Odometry from little-endian CDR."""
    header, pos = _header(raw)
    child, pos = _string(raw, pos)
    d = _ODOM.unpack_from(raw, pos + -(pos - 4) % 8)
    pose = Pose(Vector3(d[0], d[1], d[2]), Quaternion(d[3], d[4], d[5], d[6]))
    twist = Twist(Vector3(d[43], d[44], d[45]), Vector3(d[46], d[47], d[48]))
    return Odometry(header, child, PoseWithCovariance(pose, d[7:43]),
                    TwistWithCovariance(twist, d[49:85]))


def nav_sat_fix(raw: bytes) -> NavSatFix:
    """sensor_msgs/msg/NavSatFix from little-endian CDR."""
    header, pos = _header(raw)
    status = _I8.unpack_from(raw, pos)[0]
    pos += 1
    pos += -(pos - 4) % 2
    status = NavSatStatus(status, _U16.unpack_from(raw, pos)[0])
    pos += 2
    pos += -(pos - 4) % 8
    d = _FIX.unpack_from(raw, pos)
    return NavSatFix(header, status, d[0], d[1], d[2], d[3:12], d[12])


def _stacked(raws) -> np.ndarray | None:
    """Payloads as the rows of an (N, length) uint8 array: ``raws`` itself when it is one, the
    list of bytes ``raws`` joined when they are of one length; None otherwise."""
    if isinstance(raws, np.ndarray):
        return raws
    if any(len(r) != len(raws[0]) for r in raws):
        return None
    return np.frombuffer(b"".join(raws), dtype=np.uint8).reshape(len(raws), len(raws[0]))


def _rows(a: np.ndarray, start: int, size: int):
    """The payload rows ``a`` when their bytes before ``start`` agree apart from the stamp
    (encapsulation, frame ids) and each is ``start + size`` long; None otherwise."""
    if a.shape[1] != start + size:
        return None
    head = a[:, :start]
    if not ((head[:, :4] == head[0, :4]).all() and (head[:, 12:] == head[0, 12:]).all()):
        return None
    return a


def _first(a: np.ndarray) -> bytes | None:
    """The first payload of the rows ``a`` if it is little-endian CDR."""
    first = a[0].tobytes()
    return first if first[:2] == _CDR_LE else None


def _block(d: np.ndarray, lo: int, hi: int) -> list:
    """Columns lo:hi of the doubles ``d`` as one tuple per row, the same tuple object for all
    rows when their bits agree (a driver's constant covariance)."""
    bits = d.view("<i8")[:, lo:hi]
    if (bits == bits[0]).all():
        return [tuple(d[0, lo:hi].tolist())] * len(d)
    return [tuple(r) for r in d[:, lo:hi].tolist()]


def _stamps(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """sec, nanosec of every row's header (integer arrays)."""
    st = np.ascontiguousarray(a[:, 4:12])
    return st[:, :4].view("<i4")[:, 0], st[:, 4:].view("<u4")[:, 0]


def imu_columns(raws) -> tuple | None:
    """Little-endian CDR sensor_msgs/msg/Imu payloads of one layout (the same frame id; a
    list of bytes or the rows of a uint8 array) as columns, for
    ros/imu_fields.imu_fields_many: (frame id, sec, nanosec (integer arrays), the 37 doubles
    of each message (N, 37), (the rate covariances, the specific-force covariances): a tuple
    per message, the same tuple for the whole batch when its bits do not change); None for
    payloads that differ in layout (decode those one by one)."""
    a = _stacked(raws)
    first = None if a is None else _first(a)
    if first is None:
        return None
    end = 16 + _STAMP_LEN.unpack_from(first, 4)[2]
    start = end + -(end - 4) % 8
    a = _rows(a, start, _IMU.size)
    if a is None:
        return None
    d = np.ascontiguousarray(a[:, start:]).view("<f8")
    return (first[16:end - 1].decode(), *_stamps(a), d, (_block(d, 16, 25), _block(d, 28, 37)))


def odometry_many(raws: list[bytes]) -> Iterator[Odometry] | None:
    """:func:`odometry` of little-endian CDR payloads of one layout decoded together: one
    numpy view instead of an unpack per message, the covariances of the whole batch shared
    when they do not change, the objects built as they are consumed (alive all at once they
    cost more in allocation and garbage collection than the unpacking saves); ``raws``: a
    list of bytes or the rows of a uint8 array; None for payloads that differ in layout
    (decode those one by one)."""
    a = _stacked(raws)
    first = None if a is None else _first(a)
    if first is None:
        return None
    header, pos = _header(first)
    child, pos = _string(first, pos)
    start = pos + -(pos - 4) % 8
    a = _rows(a, start, _ODOM.size)
    if a is None:
        return None
    d = np.ascontiguousarray(a[:, start:]).view("<f8")
    secs, nsecs = (x.tolist() for x in _stamps(a))
    v = d[:, [0, 1, 2, 3, 4, 5, 6, 43, 44, 45, 46, 47, 48]].tolist()
    frame = header.frame_id
    return (Odometry(Header(Time(s, ns), frame), child,
                     PoseWithCovariance(Pose(Vector3(r[0], r[1], r[2]),
                                             Quaternion(r[3], r[4], r[5], r[6])), pc),
                     TwistWithCovariance(Twist(Vector3(r[7], r[8], r[9]),
                                               Vector3(r[10], r[11], r[12])), tc))
            for s, ns, r, pc, tc in zip(secs, nsecs, v, _block(d, 7, 43), _block(d, 49, 85)))


def nav_sat_fix_many(raws: list[bytes]) -> Iterator[NavSatFix] | None:
    """:func:`nav_sat_fix` of little-endian CDR payloads of one layout decoded together, as
    :func:`odometry_many`; None for payloads that differ in layout."""
    a = _stacked(raws)
    first = None if a is None else _first(a)
    if first is None:
        return None
    header, pos = _header(first)
    service = pos + 1 + -(pos + 1 - 4) % 2
    doubles = service + 2 + -(service + 2 - 4) % 8
    a = _rows(a, pos, doubles - pos + _FIX.size)
    if a is None:
        return None
    rest = a[:, pos:]
    status = rest[:, 0].view(np.int8).tolist()
    k = service - pos
    services = np.ascontiguousarray(rest[:, k:k + 2]).view("<u2")[:, 0].tolist()
    k = doubles - pos
    d = np.ascontiguousarray(rest[:, k:k + 96]).view("<f8")
    kinds = rest[:, k + 96].tolist()
    secs, nsecs = (x.tolist() for x in _stamps(a))
    v = d[:, :3].tolist()
    frame = header.frame_id
    return (NavSatFix(Header(Time(s, ns), frame), NavSatStatus(st, sv), r[0], r[1], r[2], c, kind)
            for s, ns, st, sv, r, c, kind in zip(secs, nsecs, status, services, v,
                                                   _block(d, 3, 12), kinds))


#: Bulk decoders of the input types whose payloads repeat one layout.
BULK: dict[str, Callable[[list], Iterator | None]] = {
    "nav_msgs/msg/Odometry": odometry_many,
    "sensor_msgs/msg/NavSatFix": nav_sat_fix_many,
}


FAST: dict[str, Callable[[bytes], object]] = {
    "sensor_msgs/msg/Imu": imu,
    "nav_msgs/msg/Odometry": odometry,
    "sensor_msgs/msg/NavSatFix": nav_sat_fix,
}


def decoder(msgtype: str, typestore) -> Callable[[bytes], object]:
    """A function raw CDR -> message object of ``msgtype``: the fast one for little-endian
    CDR of the input types, rosbags' ``typestore.deserialize_cdr`` otherwise."""
    fast = FAST.get(msgtype)
    deserialize = typestore.deserialize_cdr

    def slow(raw: bytes) -> object:
        return deserialize(raw, msgtype)

    if fast is None:
        return slow

    def decode(raw: bytes) -> object:
        if raw[:2] == _CDR_LE:
            return fast(raw)
        return slow(raw)

    return decode


# ---------------------------------------------------------------------------- encoding
_LE_HEADER = b"\x00\x01\x00\x00"
_STAMP = struct.Struct("<iI")
_D3 = struct.Struct("<3d")
_D1 = struct.Struct("<d")
_D7 = struct.Struct("<7d")
_D6 = struct.Struct("<6d")
_D36 = struct.Struct("<36d")
_D9 = struct.Struct("<9d")
_ZEROS = bytes(8)
#: A string's NUL and the padding after it, by its length with the NUL modulo 4.
_NUL_PAD = (b"\x00", b"\x00\x00\x00\x00", b"\x00\x00\x00", b"\x00\x00")
#: Encoded strings of the status key/values (most recur every epoch) and the frame ids after
#: a header's stamp, by their text; each cleared when it reaches _CACHE_MAX entries.
_PIECES: dict[str, bytes] = {}
_FRAMES: dict[tuple[str, ...], bytes] = {}
_CACHE_MAX = 4096


def _pad(buf: bytearray, n: int) -> None:
    k = -(len(buf) - 4) % n
    if k:
        buf += _ZEROS[:k]


def _put_string(buf: bytearray, s: str) -> None:
    b = s.encode()
    _pad(buf, 4)
    buf += _U32.pack(len(b) + 1)
    buf += b
    buf += b"\x00"


def _put_header(buf: bytearray, h) -> None:
    st = h.stamp
    buf += _STAMP.pack(st.sec, st.nanosec)
    _put_string(buf, h.frame_id)


def _string_piece(s: str) -> bytes:
    """A CDR string starting 4-aligned: length, bytes, NUL, padding to the next multiple of 4
    (cached)."""
    piece = _PIECES.get(s)
    if piece is None:
        b = s.encode()
        n = len(b) + 1
        piece = _U32.pack(n) + b + _NUL_PAD[n % 4]
        if len(_PIECES) >= _CACHE_MAX:
            _PIECES.clear()
        _PIECES[s] = piece
    return piece


def _frames(ids: tuple[str, ...]) -> bytes:
    """The strings ``ids`` after a header's stamp (the header at the start of the payload),
    padded to 8 for the doubles that follow (cached)."""
    out = _FRAMES.get(ids)
    if out is None:
        buf = bytearray(_LE_HEADER + bytes(_STAMP.size))
        for s in ids:
            _put_string(buf, s)
        _pad(buf, 8)
        out = bytes(buf[len(_LE_HEADER) + _STAMP.size:])
        if len(_FRAMES) >= _CACHE_MAX:
            _FRAMES.clear()
        _FRAMES[ids] = out
    return out


def _doubles(fmt: struct.Struct, values) -> bytes:
    """``values`` packed by ``fmt`` (an ndarray through tolist: unpacking its elements one by
    one takes about 0.1 us each)."""
    return fmt.pack(*(values.tolist() if isinstance(values, np.ndarray) else values))


def encode_vector3_stamped(m) -> bytes:
    """geometry_msgs/msg/Vector3Stamped -> CDR."""
    h, v = m.header, m.vector
    st = h.stamp
    return b"".join((_LE_HEADER, _STAMP.pack(st.sec, st.nanosec), _frames((h.frame_id,)),
                     _D3.pack(v.x, v.y, v.z)))


def encode_float64(m) -> bytes:
    """std_msgs/msg/Float64 -> CDR."""
    return _LE_HEADER + _D1.pack(m.data)


def encode_float64_multi_array(m) -> bytes:
    """std_msgs/msg/Float64MultiArray -> CDR, padding zeroed (rclpy's leaves it unset, so the
    same message would give other bytes from run to run)."""
    buf = bytearray(_LE_HEADER)
    dims = m.layout.dim
    buf += _U32.pack(len(dims))
    for d in dims:
        _put_string(buf, d.label)
        _pad(buf, 4)
        buf += _U32.pack(d.size)
        buf += _U32.pack(d.stride)
    _pad(buf, 4)
    buf += _U32.pack(m.layout.data_offset)
    data = [float(v) for v in m.data]
    buf += _U32.pack(len(data))
    _pad(buf, 8)
    buf += struct.pack(f"<{len(data)}d", *data)
    return bytes(buf)


def encode_odometry(m) -> bytes:
    """nav_msgs/msg/Odometry -> CDR."""
    h = m.header
    st = h.stamp
    p, o = m.pose.pose.position, m.pose.pose.orientation
    t = m.twist.twist
    lin, ang = t.linear, t.angular
    return b"".join((_LE_HEADER, _STAMP.pack(st.sec, st.nanosec),
                     _frames((h.frame_id, m.child_frame_id)),
                     _D7.pack(p.x, p.y, p.z, o.x, o.y, o.z, o.w),
                     _doubles(_D36, m.pose.covariance),
                     _D6.pack(lin.x, lin.y, lin.z, ang.x, ang.y, ang.z),
                     _doubles(_D36, m.twist.covariance)))


def encode_nav_sat_fix(m) -> bytes:
    """sensor_msgs/msg/NavSatFix -> CDR."""
    buf = bytearray(_LE_HEADER)
    _put_header(buf, m.header)
    buf += _I8.pack(m.status.status)
    _pad(buf, 2)
    buf += _U16.pack(m.status.service)
    _pad(buf, 8)
    buf += _D3.pack(m.latitude, m.longitude, m.altitude)
    buf += _doubles(_D9, m.position_covariance)
    buf += bytes((m.position_covariance_type,))
    return bytes(buf)


def _put_status(buf: bytearray, m) -> None:
    level = m.level
    buf += level if isinstance(level, bytes) else bytes((level,))
    _pad(buf, 4)
    known = _PIECES.get
    buf += b"".join([known(s) or _string_piece(s) for s in (m.name, m.message, m.hardware_id)])
    if type(m) is DiagnosticStatus and m._texts is not None:
        block = _texts_block(m._keys, m._texts)
        if block is not None:
            buf += block
            return
    values = m.values
    buf += _U32.pack(len(values))
    if not values:
        return
    # key, value, key, ...: each string with its NUL and the padding to the next one's length.
    joined = b"".join([known(s) or _string_piece(s) for kv in values for s in (kv.key, kv.value)])
    n = len(values[-1].value.encode()) + 1
    buf += joined[:len(joined) - (-n % 4)]     # no padding after the last string


#: A CDR string's length word (the length with its NUL) and the NUL and padding after it, by
#: the string's length in bytes (below _STRING_TABLE).
_STRING_TABLE = 1024
_LENGTH_WORDS = [_U32.pack(n + 1) for n in range(_STRING_TABLE)]
_STRING_ENDS = [_NUL_PAD[(n + 1) % 4] for n in range(_STRING_TABLE)]
#: The string pieces of a status's keys (:func:`_string_piece`), by its keys; cleared when it
#: reaches _CACHE_MAX entries.
_KEY_PIECES: dict[tuple[str, ...], list[bytes]] = {}


def _texts_block(keys: tuple[str, ...], texts: list[str]) -> bytes | None:
    """The key/values of a status (count, then key, value, key, ...) from its ``keys`` and
    value ``texts``, no padding after the last string, assembled by slices rather than per
    string; None for no values or a text of :data:`_STRING_TABLE` bytes or more (encoded one
    by one instead).  Expects a 4-aligned start."""
    n = len(texts)
    if not n:
        return None
    data = list(map(str.encode, texts))
    lens = list(map(len, data))
    if max(lens) >= _STRING_TABLE:
        return None
    pieces = _KEY_PIECES.get(keys)
    if pieces is None:
        if len(_KEY_PIECES) >= _CACHE_MAX:
            _KEY_PIECES.clear()
        pieces = _KEY_PIECES[keys] = [_string_piece(k) for k in keys]
    parts: list = [None] * (4 * n)
    parts[0::4] = pieces
    parts[1::4] = map(_LENGTH_WORDS.__getitem__, lens)
    parts[2::4] = data
    parts[3::4] = map(_STRING_ENDS.__getitem__, lens)
    parts[-1] = b"\x00"        # no padding after the last string
    return _U32.pack(n) + b"".join(parts)


def encode_diagnostic_status(m) -> bytes:
    """diagnostic_msgs/msg/DiagnosticStatus -> CDR."""
    buf = bytearray(_LE_HEADER)
    _put_status(buf, m)
    return bytes(buf)


def encode_diagnostic_array(m) -> bytes:
    """diagnostic_msgs/msg/DiagnosticArray -> CDR."""
    buf = bytearray(_LE_HEADER)
    _put_header(buf, m.header)
    _pad(buf, 4)
    buf += _U32.pack(len(m.status))
    for st in m.status:
        _put_status(buf, st)
    return bytes(buf)


FAST_ENCODERS: dict[str, Callable[[object], bytes]] = {
    "geometry_msgs/msg/Vector3Stamped": encode_vector3_stamped,
    "std_msgs/msg/Float64": encode_float64,
    "std_msgs/msg/Float64MultiArray": encode_float64_multi_array,
    "nav_msgs/msg/Odometry": encode_odometry,
    "sensor_msgs/msg/NavSatFix": encode_nav_sat_fix,
    "diagnostic_msgs/msg/DiagnosticStatus": encode_diagnostic_status,
    "diagnostic_msgs/msg/DiagnosticArray": encode_diagnostic_array,
}


def encoder(msgtype: str) -> Callable[[object], bytes]:
    """A function rclpy message of ``msgtype`` -> CDR bytes: the fast one for the output types,
    ``rclpy.serialization.serialize_message`` otherwise."""
    fast = FAST_ENCODERS.get(msgtype)
    if fast is not None:
        return fast
    from rclpy.serialization import serialize_message

    return serialize_message
