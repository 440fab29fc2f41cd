"""Fast CDR for the bag commands: decoding of the contract's input messages and encoding of
its output messages, at well over the aligner's speed.

Decoding: rosbags' generic deserialiser takes about 20 us per sensor_msgs/Imu and 40 us per
nav_msgs/Odometry (numpy arrays for every covariance); the three input types have fixed layouts
apart from their frame-id strings, so one ``struct.unpack_from`` of all their doubles and a few
slotted objects do it in a few microseconds.  The objects carry the message field names that
the intake (ros/intake.py, ros/convert.py) reads, covariances as tuples; anything else (other
types, big-endian or XCDR2 encapsulation) goes through rosbags (:func:`decoder`).

Encoding: ``rclpy.serialization.serialize_message`` takes 10-150 us per output message (the
status with its key/values the most); :func:`encoder` packs the output types of the contract
from the rclpy messages' fields directly and leaves every other type to rclpy.

CDR (little endian, encapsulation header 00 01 00 00): offsets are aligned relative to the
byte after the 4-byte header; a string is a uint32 length (with its NUL) then the bytes; a
sequence a uint32 count then the elements.
"""
from __future__ import annotations

import struct
from typing import Callable

_U32 = struct.Struct("<I")
_STAMP_LEN = struct.Struct("<iII")      # sec, nanosec, frame_id length
_IMU = struct.Struct("<37d")            # orientation 4, cov 9, rate 3, cov 9, accel 3, cov 9
_ODOM = struct.Struct("<85d")           # position 3, orientation 4, cov 36, twist 6, cov 36
_I8 = struct.Struct("<b")
_U16 = struct.Struct("<H")
_FIX = struct.Struct("<12dB")           # lat, lon, alt, cov 9, covariance type
_CDR_LE = b"\x00\x01"


class Time:
    __slots__ = ("sec", "nanosec")

    def __init__(self, sec: int, nanosec: int):
        self.sec = sec
        self.nanosec = nanosec


class Header:
    __slots__ = ("stamp", "frame_id")

    def __init__(self, stamp: Time, frame_id: str):
        self.stamp = stamp
        self.frame_id = frame_id


class Vector3:
    __slots__ = ("x", "y", "z")

    def __init__(self, x: float, y: float, z: float):
        self.x = x
        self.y = y
        self.z = z


class Quaternion:
    __slots__ = ("x", "y", "z", "w")

    def __init__(self, x: float, y: float, z: float, w: float):
        self.x = x
        self.y = y
        self.z = z
        self.w = w


class Imu:
    """sensor_msgs/Imu."""

    __slots__ = ("header", "orientation", "orientation_covariance", "angular_velocity",
                 "angular_velocity_covariance", "linear_acceleration",
                 "linear_acceleration_covariance")


class Pose:
    __slots__ = ("position", "orientation")


class Twist:
    __slots__ = ("linear", "angular")


class WithCovariance:
    """geometry_msgs/PoseWithCovariance (``pose``) or TwistWithCovariance (``twist``)."""

    __slots__ = ("pose", "twist", "covariance")


class Odometry:
    """nav_msgs/Odometry."""

    __slots__ = ("header", "child_frame_id", "pose", "twist")


class NavSatStatus:
    __slots__ = ("status", "service")

    def __init__(self, status: int, service: int):
        self.status = status
        self.service = service


class NavSatFix:
    """sensor_msgs/NavSatFix."""

    __slots__ = ("header", "status", "latitude", "longitude", "altitude", "position_covariance",
                 "position_covariance_type")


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
    m = Imu()
    m.header, pos = _header(raw)
    pos += -(pos - 4) % 8
    d = _IMU.unpack_from(raw, pos)
    m.orientation = Quaternion(d[0], d[1], d[2], d[3])
    m.orientation_covariance = d[4:13]
    m.angular_velocity = Vector3(d[13], d[14], d[15])
    m.angular_velocity_covariance = d[16:25]
    m.linear_acceleration = Vector3(d[25], d[26], d[27])
    m.linear_acceleration_covariance = d[28:37]
    return m


def odometry(raw: bytes) -> Odometry:
    """nav_msgs/msg/Odometry from little-endian CDR."""
    m = Odometry()
    m.header, pos = _header(raw)
    m.child_frame_id, pos = _string(raw, pos)
    pos += -(pos - 4) % 8
    d = _ODOM.unpack_from(raw, pos)
    pose, twist = Pose(), Twist()
    pose.position = Vector3(d[0], d[1], d[2])
    pose.orientation = Quaternion(d[3], d[4], d[5], d[6])
    twist.linear = Vector3(d[43], d[44], d[45])
    twist.angular = Vector3(d[46], d[47], d[48])
    m.pose, m.twist = WithCovariance(), WithCovariance()
    m.pose.pose, m.pose.covariance = pose, d[7:43]
    m.twist.twist, m.twist.covariance = twist, d[49:85]
    return m


def nav_sat_fix(raw: bytes) -> NavSatFix:
    """sensor_msgs/msg/NavSatFix from little-endian CDR."""
    m = NavSatFix()
    m.header, pos = _header(raw)
    status = _I8.unpack_from(raw, pos)[0]
    pos += 1
    pos += -(pos - 4) % 2
    m.status = NavSatStatus(status, _U16.unpack_from(raw, pos)[0])
    pos += 2
    pos += -(pos - 4) % 8
    d = _FIX.unpack_from(raw, pos)
    m.latitude, m.longitude, m.altitude = d[0], d[1], d[2]
    m.position_covariance = d[3:12]
    m.position_covariance_type = d[12]
    return m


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
_D12 = struct.Struct("<12d")
_ZEROS = bytes(8)
#: A string's NUL and the padding after it, by its length with the NUL modulo 4.
_NUL_PAD = (b"\x00", b"\x00\x00\x00\x00", b"\x00\x00\x00", b"\x00\x00")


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


def _vec(v) -> tuple[float, float, float]:
    return v.x, v.y, v.z


def encode_vector3_stamped(m) -> bytes:
    """geometry_msgs/msg/Vector3Stamped -> CDR."""
    buf = bytearray(_LE_HEADER)
    _put_header(buf, m.header)
    _pad(buf, 8)
    buf += _D3.pack(*_vec(m.vector))
    return bytes(buf)


def encode_float64(m) -> bytes:
    """std_msgs/msg/Float64 -> CDR."""
    return _LE_HEADER + _D1.pack(m.data)


def encode_odometry(m) -> bytes:
    """nav_msgs/msg/Odometry -> CDR."""
    buf = bytearray(_LE_HEADER)
    _put_header(buf, m.header)
    _put_string(buf, m.child_frame_id)
    _pad(buf, 8)
    p, o = m.pose.pose.position, m.pose.pose.orientation
    buf += _D7.pack(p.x, p.y, p.z, o.x, o.y, o.z, o.w)
    buf += _D36.pack(*m.pose.covariance)
    t = m.twist.twist
    buf += _D6.pack(*_vec(t.linear), *_vec(t.angular))
    buf += _D36.pack(*m.twist.covariance)
    return bytes(buf)


def encode_nav_sat_fix(m) -> bytes:
    """sensor_msgs/msg/NavSatFix -> CDR."""
    buf = bytearray(_LE_HEADER)
    _put_header(buf, m.header)
    buf += _I8.pack(m.status.status)
    _pad(buf, 2)
    buf += _U16.pack(m.status.service)
    _pad(buf, 8)
    buf += _D12.pack(m.latitude, m.longitude, m.altitude, *m.position_covariance)
    buf += bytes((m.position_covariance_type,))
    return bytes(buf)


def _put_status(buf: bytearray, m) -> None:
    level = m.level
    buf += level if isinstance(level, bytes) else bytes((level,))
    _put_string(buf, m.name)
    _put_string(buf, m.message)
    _put_string(buf, m.hardware_id)
    values = m.values
    _pad(buf, 4)
    buf += _U32.pack(len(values))
    if not values:
        return
    # key, value, key, ...: each string with its NUL and the padding to the next one's length.
    parts = []
    n = 0
    for kv in values:
        for s in (kv.key, kv.value):
            b = s.encode()
            n = len(b) + 1
            parts += (_U32.pack(n), b, _NUL_PAD[n % 4])
    joined = b"".join(parts)
    buf += joined[:len(joined) - (-n % 4)]     # no padding after the last string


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
