"""Conversions between ROS messages and the aligner's types: pure functions, no node.

Messages are read by attribute only, so rclpy messages and rosbags-deserialised messages both
convert; the ``*_to_msg`` / ``*_from_*`` builders return rclpy messages, or with ``types``
(:class:`MessageTypes`) objects of other classes with the same fields (align-bag's, encoded
to CDR at once).

Frames (REP-103): world ENU, body FLU, quaternions scalar-last xyzw rotating body -> world.
Drivers in NED/FRD are converted on intake (``frd=True`` / ``ned=True``):
    v_flu = (x, -y, -z)_frd,  v_enu = (N -> y, E -> x, -D -> z) = (v[1], v[0], -v[2])_ned,
    q_flu_enu = q_ned->enu (x) q_frd_ned (x) q_flu->frd
(both axis swaps are half turns, so the same maps also go back).  nav_msgs/Odometry carries its
twist in the body frame (``child_frame_id``), so ``v_enu = C_flu_enu @ v_body``.

Per-sample code (IMU intake at 200 Hz) uses Python floats; quaternion products and rotations are
written out here for that reason (attitude.py holds the numpy/scipy versions).

Intake validation: ``check_*`` return ``''`` for a usable message, otherwise a reason
``"<category>: <detail>"``; the category (``not finite``, ``bad size``, ``not provided``,
``bad quaternion``, ``bad stamp``, ``no fix``, ``out of range``) is stable for counting, the detail
names the field and value.  They never raise on malformed content.
"""
from __future__ import annotations

import math
import struct
from typing import Any, Callable, NamedTuple, Sequence

import numpy as np
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from geometry_msgs.msg import Vector3Stamped
from nav_msgs.msg import Odometry
from sensor_msgs.msg import Imu, NavSatFix, NavSatStatus
from std_msgs.msg import Float64

from transfer_alignment.align.types import (AlignmentOutput, ImuSample, MasterNavSample,
                                            NavSolution)
from transfer_alignment.nav.earth import local_enu

from .imu_fields import NS_PER_S, ImuFields, imu_fields

_H = math.sqrt(0.5)
#: NED -> ENU world axes as a quaternion (half turn about (1, 1, 0)/sqrt(2)), xyzw.
Q_NED_ENU = (_H, _H, 0.0, 0.0)
#: FLU <-> FRD body axes as a quaternion (half turn about x), xyzw.
Q_FLU_FRD = (1.0, 0.0, 0.0, 0.0)
#: Largest accepted | |q| - 1 | of an input orientation (it is normalised on conversion).
QUAT_NORM_TOLERANCE = 1e-2
# The message constants (properties of the rclpy classes, looked up once).
_STATUS_FIX, _STATUS_NO_FIX = NavSatStatus.STATUS_FIX, NavSatStatus.STATUS_NO_FIX
_COVARIANCE_UNKNOWN = NavSatFix.COVARIANCE_TYPE_UNKNOWN


# ---------------------------------------------------------------------------- time
def stamp_to_s(stamp) -> float:
    """builtin_interfaces/Time -> s (float; ~0.2 us resolution at Unix-epoch stamps)."""
    return stamp.sec + stamp.nanosec * 1e-9


def stamp_to_ns(stamp) -> int:
    """builtin_interfaces/Time -> integer ns, exact."""
    return stamp.sec * NS_PER_S + stamp.nanosec


def stamp_parts(t: float) -> tuple[int, int]:
    """s -> (sec, nanosec) of builtin_interfaces/Time, rounded to the nearest ns of ``t``."""
    sec = math.floor(t)
    nsec = round((t - sec) * 1e9)
    if nsec >= NS_PER_S:
        return sec + 1, nsec - NS_PER_S
    return sec, nsec


def stamp_from_s(t: float) -> Time:
    """s -> builtin_interfaces/Time, rounded to the nearest ns of the float ``t``."""
    sec, nsec = stamp_parts(t)
    return Time(sec=sec, nanosec=nsec)


def _set_stamp(header, t: float) -> None:
    """Write the stamp of ``t`` (s) into ``header.stamp`` in place (no Time built)."""
    st = header.stamp
    st.sec, st.nanosec = stamp_parts(t)


def stamp_from_ns(ns: int) -> Time:
    """Integer ns -> builtin_interfaces/Time, exact."""
    sec, nsec = divmod(int(ns), NS_PER_S)
    return Time(sec=sec, nanosec=nsec)


# ---------------------------------------------------------------------------- axes
def frd_to_flu(x: float, y: float, z: float) -> tuple[float, float, float]:
    """Body vector FRD -> FLU (its own inverse: FLU -> FRD too)."""
    return x, -y, -z


def ned_to_enu(x: float, y: float, z: float) -> tuple[float, float, float]:
    """World vector NED -> ENU (its own inverse: ENU -> NED too)."""
    return y, x, -z


def quat_multiply(p: Sequence[float], q: Sequence[float]) -> tuple[float, float, float, float]:
    """Hamilton product p (x) q of xyzw quaternions (rotation q first, then p)."""
    px, py, pz, pw = p
    qx, qy, qz, qw = q
    return (pw * qx + px * qw + py * qz - pz * qy,
            pw * qy - px * qz + py * qw + pz * qx,
            pw * qz + px * qy - py * qx + pz * qw,
            pw * qw - px * qx - py * qy - pz * qz)


def quat_rotate(q: Sequence[float], v: Sequence[float]) -> tuple[float, float, float]:
    """C(q) @ v for a unit xyzw quaternion (body -> world when q is body -> world)."""
    x, y, z, w = q
    vx, vy, vz = v
    tx = 2.0 * (y * vz - z * vy)
    ty = 2.0 * (z * vx - x * vz)
    tz = 2.0 * (x * vy - y * vx)
    return (vx + w * tx + y * tz - z * ty,
            vy + w * ty + z * tx - x * tz,
            vz + w * tz + x * ty - y * tx)


def quat_flu_enu_from_frd_ned(q_frd_ned: Sequence[float]) -> tuple[float, float, float, float]:
    """Attitude FRD body -> NED to FLU body -> ENU, xyzw (also maps FLU/ENU back to FRD/NED)."""
    return quat_multiply(quat_multiply(Q_NED_ENU, q_frd_ned), Q_FLU_FRD)


def _unit_quat(o) -> tuple[float, float, float, float]:
    x, y, z, w = float(o.x), float(o.y), float(o.z), float(o.w)
    n = math.sqrt(x * x + y * y + z * z + w * w)
    return x / n, y / n, z / n, w / n


def _conj(q: Sequence[float]) -> tuple[float, float, float, float]:
    return -q[0], -q[1], -q[2], q[3]


def _floats(v) -> tuple[float, ...]:
    """A vector (ndarray or sequence) as a tuple of Python floats."""
    return tuple(v.tolist() if isinstance(v, np.ndarray) else map(float, v))


class MessageTypes(NamedTuple):
    """The message classes the ``*_from_*`` builders (and diagnostics.status) instantiate:
    rclpy's (:data:`ROS_TYPES`), or classes with the same fields, defaults and keyword
    constructors (bag.cdr's plain objects for its encoders, which skip rclpy's 2-30 us per
    message).  ``KeyValue`` is called as ``KeyValue(key, value)`` (a status has about 45)."""

    Vector3Stamped: type
    Float64: type
    Odometry: type
    NavSatFix: type
    DiagnosticStatus: type
    KeyValue: Callable[[str, str], Any]


def _key_value(key: str, value: str) -> KeyValue:
    """diagnostic_msgs/KeyValue from positional arguments (rclpy's takes keywords only)."""
    return KeyValue(key=key, value=value)


ROS_TYPES = MessageTypes(Vector3Stamped, Float64, Odometry, NavSatFix, DiagnosticStatus,
                         _key_value)


# ---------------------------------------------------------------------------- messages -> core
def imu_from_fields(f: ImuFields, frd: bool = False) -> ImuSample:
    """:class:`ImuFields` -> ImuSample (FLU; ``frd=True`` for a driver publishing FRD axes),
    rate and specific force as tuples of the message's floats (the aligner takes any
    3-sequence; no numpy on the per-sample path)."""
    frd = bool(frd)
    gc = _imu_covariance_memo(f.gyro_cov, frd)
    ac = _imu_covariance_memo(f.accel_cov, frd)
    w, a = f.gyro, f.accel
    if frd:
        return ImuSample(f.t, (w[0], -w[1], -w[2]), (a[0], -a[1], -a[2]), gc, ac)
    return ImuSample(f.t, w, a, gc, ac)


def imu_from_msg(msg, frd: bool = False) -> ImuSample:
    """sensor_msgs/Imu -> ImuSample (:func:`imu_from_fields` of its :func:`imu_fields`)."""
    return imu_from_fields(imu_fields(msg), frd)


# Covariances of the messages (the one decoder of them: a bulk decoder fills the same fields
# through these functions).  "Given" means: finite, not all zero, not marked -1 (REP-145), no
# negative variance; anything else is "not given" (None) and the aligner falls back to its
# noise parameters.
#: FRD <-> FLU and NED <-> ENU as axis maps (symmetric, their own inverses).
_FRD_FLU = np.diag([1.0, -1.0, -1.0])
_NED_ENU = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])


def given_covariance(values, n: int, first: int) -> np.ndarray | None:
    """The 3x3 block at rows/columns ``first:first + 3`` of a row-major n*n covariance, or
    None when it is not given (module comment above)."""
    try:
        c = np.asarray(values, dtype=float).reshape(n, n)[first:first + 3, first:first + 3]
    except (TypeError, ValueError):
        return None
    d = np.diag(c)
    if c[0, 0] == -1.0 or not np.isfinite(c).all() or not c.any() or (d < 0.0).any():
        return None
    return 0.5 * (c + c.T)


class _Memo:
    """The results of a pure function of a covariance and a flag (bool) by the exact bits of
    the covariance: drivers send the same covariance in every message, so the checks and axis
    maps of :func:`imu_covariance` and :func:`odometry_covariances` run once per distinct
    value.  Tuples are also recognised by identity (the bag decoders share one tuple among the
    messages of a chunk).  Array results are made read-only (they are shared)."""

    __slots__ = ("_fn", "_table", "_ids")
    #: Distinct (covariance, flags) kept; each table is cleared when full.
    MAX = 256

    def __init__(self, fn):
        self._fn = fn
        self._table: dict = {}
        #: id of a tuple -> (the tuple, flags, result): the tuple held, so its id stays its own.
        self._ids: dict = {}

    def __call__(self, values, flag: bool):
        known = self._ids.get(id(values))
        if known is not None and known[0] is values and known[1] is flag:
            return known[2]
        try:
            key = (_bits(values), flag)
        except (TypeError, ValueError, struct.error):
            return self._fn(values, flag)            # not numbers: the function says why
        out = self._table.get(key, _MISSING)
        if out is _MISSING:
            out = self._fn(values, flag)
            if isinstance(out, np.ndarray):
                out.flags.writeable = False
            if len(self._table) >= self.MAX:
                self._table.clear()
            self._table[key] = out
        if isinstance(values, tuple):                 # immutable: safe to know by identity
            if len(self._ids) >= self.MAX:
                self._ids.clear()
            self._ids[id(values)] = values, flag, out
        return out


_MISSING = object()


def _bits(values) -> bytes:
    """The float64 bits of a sequence of numbers (a cache key that tells -0.0 from 0.0)."""
    if isinstance(values, np.ndarray) and values.dtype == np.float64:
        return values.tobytes()
    return struct.pack(f"<{len(values)}d", *values)


def _imu_covariance(values, frd: bool) -> tuple | None:
    if not any(values):  # the common "unknown" (all zero)
        return None
    c = given_covariance(values, 3, 0)
    if c is None:
        return None
    if frd:
        c = _FRD_FLU @ c @ _FRD_FLU
    return tuple(c.ravel().tolist())


_imu_covariance_memo = _Memo(_imu_covariance)


def imu_covariance(values, frd: bool = False) -> tuple | None:
    """A sensor_msgs/Imu 3x3 covariance (per-sample variance) in FLU as 9 floats, row-major,
    or None when not given; ``frd``: the message's axes are FRD."""
    return _imu_covariance_memo(values, bool(frd))


def _attitude_covariance(values, ned: bool) -> np.ndarray | None:
    att = given_covariance(values, 6, 3)
    if att is not None and ned:
        att = _NED_ENU @ att @ _NED_ENU.T
    return att


def _body_velocity_covariance(values, ned: bool) -> np.ndarray | None:
    vel = given_covariance(values, 6, 0)
    if vel is not None and ned:
        vel = _FRD_FLU @ vel @ _FRD_FLU
    return vel


_attitude_covariance_memo = _Memo(_attitude_covariance)
_body_velocity_covariance_memo = _Memo(_body_velocity_covariance)
#: The body axes, as the columns of C = quat_rotate(q, e_i).
_AXES = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))


def odometry_covariances(odom, q_flu_enu, ned: bool = False):
    """(attitude, velocity) covariances of a master nav_msgs/Odometry in ENU (3x3 each, or
    None when not given): the pose's orientation block (rotations about the world x, y, z
    axes, rad^2; NED world axes mapped to ENU with ``ned``; read-only) and the twist's linear
    block (body axes, (m/s)^2; FRD mapped to FLU with ``ned``) rotated by the attitude
    ``q_flu_enu`` (FLU -> ENU): C P C^T."""
    ned = bool(ned)
    att = _attitude_covariance_memo(odom.pose.covariance, ned)
    vel = _body_velocity_covariance_memo(odom.twist.covariance, ned)
    if vel is not None:
        C = np.array([quat_rotate(q_flu_enu, e) for e in _AXES]).T
        vel = C @ vel @ C.T
    return att, vel


def master_nav_from_msgs(odom, fix, ned: bool = False) -> MasterNavSample:
    """nav_msgs/Odometry (attitude, body-frame twist) + sensor_msgs/NavSatFix (WGS-84 position)
    -> MasterNavSample at the odometry's stamp, quaternion and velocity as tuples of floats,
    the covariances of :func:`odometry_covariances`.  ``ned=True``: the odometry is NED world
    / FRD body.  The orientation is normalised; check it first with :func:`check_odometry`."""
    q = _unit_quat(odom.pose.pose.orientation)
    tl = odom.twist.twist.linear
    v_body = (float(tl.x), float(tl.y), float(tl.z))
    if ned:
        q = quat_flu_enu_from_frd_ned(q)
        v_body = frd_to_flu(*v_body)
    att_cov, vel_cov = odometry_covariances(odom, q, ned)
    # t, q_flu_enu, v_enu, lat, lon, h, covariances
    return MasterNavSample(stamp_to_s(odom.header.stamp), q, quat_rotate(q, v_body),
                           math.radians(fix.latitude), math.radians(fix.longitude),
                           float(fix.altitude), att_cov, vel_cov)


def position_enu_from_odometry(odom, ned: bool = False) -> np.ndarray:
    """The odometry's local position (m) in ENU axes of ``header.frame_id`` (not used for the
    geodetic position, which comes from NavSatFix)."""
    p = odom.pose.pose.position
    v = (float(p.x), float(p.y), float(p.z))
    return np.array(ned_to_enu(*v) if ned else v)


# ---------------------------------------------------------------------------- core -> messages
def covariance_from_std(std: Sequence[float]) -> np.ndarray:
    """Diagonal covariance (n, n) from n standard deviations."""
    s = np.asarray(std, dtype=float)
    return np.diag(s * s)


def _covariance(values, n: int, name: str) -> np.ndarray:
    """Row-major n*n covariance from an (n, n) or (n*n,) array (ValueError otherwise)."""
    c = np.asarray(values, dtype=float).reshape(-1)
    if c.size != n * n:
        raise ValueError(f"{name}: expected {n}x{n} = {n * n} numbers, got {c.size}")
    return c


def imu_to_msg(s: ImuSample, frame_id: str, frd: bool = False, gyro_covariance=None,
               accel_covariance=None) -> Imu:
    """ImuSample -> sensor_msgs/Imu without orientation (zero quaternion and
    ``orientation_covariance[0] = -1``, REP-145); rate and specific-force covariances (3x3,
    rad^2/s^2 and m^2/s^4) if given, else zeros ("unknown")."""
    msg = Imu()
    msg.header.stamp = stamp_from_s(s.t)
    msg.header.frame_id = frame_id
    g = [float(v) for v in s.gyro_flu]
    a = [float(v) for v in s.accel_flu]
    if frd:
        g, a = frd_to_flu(*g), frd_to_flu(*a)
    msg.angular_velocity.x, msg.angular_velocity.y, msg.angular_velocity.z = g
    msg.linear_acceleration.x, msg.linear_acceleration.y, msg.linear_acceleration.z = a
    msg.orientation.w = 0.0
    msg.orientation_covariance[0] = -1.0
    if gyro_covariance is not None:
        msg.angular_velocity_covariance = _covariance(gyro_covariance, 3, "gyro_covariance")
    if accel_covariance is not None:
        msg.linear_acceleration_covariance = _covariance(accel_covariance, 3,
                                                         "accel_covariance")
    return msg


def odometry_from_nav(nav: MasterNavSample | NavSolution, frame_id: str, child_frame_id: str,
                      origin: Sequence[float] | None = None, pose_covariance=None,
                      twist_covariance=None, ned: bool = False,
                      types: MessageTypes = ROS_TYPES) -> Odometry:
    """MasterNavSample / NavSolution -> nav_msgs/Odometry (``types.Odometry``).

    Pose: orientation body -> world; position = local ENU of (lat, lon, h) relative to
    ``origin = (lat0 rad, lon0 rad, h0 m)`` (earth.local_enu), zeros if no origin.  Twist in the
    body frame ``child_frame_id``: linear = C^T v_enu, angular = ``nav.gyro_flu`` (NavSolution)
    or zeros.  Covariances (6x6 in the message's own axes) are copied if given, else zeros
    ("unknown").  ``ned=True`` writes NED world / FRD body instead."""
    x, y, z, w = _floats(nav.q_flu_enu)
    n = math.sqrt(x * x + y * y + z * z + w * w)
    q = (x / n, y / n, z / n, w / n)
    v_body = quat_rotate(_conj(q), _floats(nav.v_enu))
    gyro = getattr(nav, "gyro_flu", None)
    w_body = (0.0, 0.0, 0.0) if gyro is None else _floats(gyro)
    pos = (0.0, 0.0, 0.0) if origin is None else tuple(local_enu(nav.lat, nav.lon, nav.h,
                                                                 origin).tolist())
    if ned:
        q = quat_flu_enu_from_frd_ned(q)
        v_body, w_body, pos = frd_to_flu(*v_body), frd_to_flu(*w_body), ned_to_enu(*pos)
    msg = types.Odometry()
    _set_stamp(msg.header, nav.t)
    msg.header.frame_id = frame_id
    msg.child_frame_id = child_frame_id
    pp = msg.pose.pose
    p, o = pp.position, pp.orientation
    p.x, p.y, p.z = pos
    o.x, o.y, o.z, o.w = q
    tw = msg.twist.twist
    lin, ang = tw.linear, tw.angular
    lin.x, lin.y, lin.z = v_body
    ang.x, ang.y, ang.z = w_body
    if pose_covariance is not None:
        msg.pose.covariance = _covariance(pose_covariance, 6, "pose_covariance")
    if twist_covariance is not None:
        msg.twist.covariance = _covariance(twist_covariance, 6, "twist_covariance")
    return msg


def fix_from_nav(nav: MasterNavSample | NavSolution, frame_id: str,
                 position_covariance=None, types: MessageTypes = ROS_TYPES) -> NavSatFix:
    """Geodetic position -> sensor_msgs/NavSatFix (``types.NavSatFix``; deg, deg, m above the
    WGS-84 ellipsoid), status FIX.  ``position_covariance``: 3x3 ENU, m^2 (type
    DIAGONAL_KNOWN when diagonal, KNOWN otherwise); none: zeros, type UNKNOWN."""
    msg = types.NavSatFix()
    _set_stamp(msg.header, nav.t)
    msg.header.frame_id = frame_id
    msg.status.status = _STATUS_FIX
    msg.latitude = math.degrees(nav.lat)
    msg.longitude = math.degrees(nav.lon)
    msg.altitude = float(nav.h)
    if position_covariance is None:
        msg.position_covariance_type = _COVARIANCE_UNKNOWN
    else:
        c = _covariance(position_covariance, 3, "position_covariance")
        msg.position_covariance = c
        diagonal = not np.any(c.reshape(3, 3)[~np.eye(3, dtype=bool)])
        msg.position_covariance_type = (NavSatFix.COVARIANCE_TYPE_DIAGONAL_KNOWN if diagonal
                                        else NavSatFix.COVARIANCE_TYPE_KNOWN)
    return msg


class AlignmentMessages(NamedTuple):
    """The estimate topics of one AlignmentOutput."""

    misalignment: Vector3Stamped
    gyro_bias: Vector3Stamped
    accel_bias: Vector3Stamped
    xi: Float64


def vector3_stamped(cls: type, stamp: tuple[int, int], frame_id: str, v) -> Vector3Stamped:
    """A ``cls`` (Vector3Stamped) of the 3-vector ``v`` stamped ``stamp`` (sec, nanosec)."""
    msg = cls()
    h = msg.header
    h.stamp.sec, h.stamp.nanosec = stamp
    h.frame_id = frame_id
    vec = msg.vector
    vec.x, vec.y, vec.z = _floats(v)
    return msg


def alignment_msgs(out: AlignmentOutput, body_frame_id: str, nav_frame_id: str = "enu",
                   types: MessageTypes = ROS_TYPES) -> AlignmentMessages:
    """AlignmentOutput -> misalignment phi (rad, ENU, ``nav_frame_id``), gyro drift (rad/s) and
    accelerometer bias (m/s^2) in the slave body frame ``body_frame_id`` (FLU), xi."""
    v3, stamp = types.Vector3Stamped, stamp_parts(out.t)
    return AlignmentMessages(
        misalignment=vector3_stamped(v3, stamp, nav_frame_id, out.phi_enu),
        gyro_bias=vector3_stamped(v3, stamp, body_frame_id, out.gyro_bias_flu),
        accel_bias=vector3_stamped(v3, stamp, body_frame_id, out.accel_bias_flu),
        xi=types.Float64(data=float(out.xi)))


# ---------------------------------------------------------------------------- validation
def check_stamp(stamp) -> str:
    """'' or why a builtin_interfaces/Time is unusable (negative, nanosec out of range)."""
    if stamp.sec < 0:
        return f"bad stamp: negative ({stamp.sec} s)"
    if not 0 <= stamp.nanosec < NS_PER_S:
        return f"bad stamp: nanosec {stamp.nanosec} not in [0, 1e9)"
    return ""


def check_finite(name: str, values: Sequence[Any]) -> str:
    """'' or "not finite: <name> = (...)" when a value is NaN, infinite or not a number."""
    try:
        if all(math.isfinite(v) for v in values):
            return ""
    except TypeError:
        pass
    return f"not finite: {name} = ({', '.join(str(v) for v in values)})"


def check_size(name: str, values: Sequence[Any], n: int) -> str:
    """'' or "bad size: ..." when ``values`` does not hold exactly ``n`` elements."""
    try:
        size = len(values)
    except TypeError:
        return f"bad size: {name} is not an array"
    return "" if size == n else f"bad size: {name} has {size} elements, expected {n}"


def check_provided(name: str, covariance: Sequence[float]) -> str:
    """'' or "not provided: ..." when a REP-145 covariance marks its field absent ([0] = -1)."""
    reason = check_size(f"{name}_covariance", covariance, 9)
    if reason:
        return reason
    return f"not provided: {name} ({name}_covariance[0] = -1)" if covariance[0] == -1.0 else ""


def _vec(v) -> tuple:
    return v.x, v.y, v.z


def check_imu(msg) -> str:
    """'' or why a sensor_msgs/Imu cannot be used as rate samples (stamp, finite rates and
    specific force, neither marked absent by REP-145; orientation is ignored)."""
    try:  # fast path for the usual good message; any doubt goes through the full checks
        w, a, st = msg.angular_velocity, msg.linear_acceleration, msg.header.stamp
        if (math.isfinite(w.x + w.y + w.z + a.x + a.y + a.z) and st.sec >= 0
                and 0 <= st.nanosec < NS_PER_S and len(msg.angular_velocity_covariance) == 9
                and len(msg.linear_acceleration_covariance) == 9
                and msg.angular_velocity_covariance[0] != -1.0
                and msg.linear_acceleration_covariance[0] != -1.0):
            return ""
    except (TypeError, AttributeError):
        pass
    return (check_stamp(msg.header.stamp)
            or check_finite("angular_velocity", _vec(msg.angular_velocity))
            or check_finite("linear_acceleration", _vec(msg.linear_acceleration))
            or check_provided("angular_velocity", msg.angular_velocity_covariance)
            or check_provided("linear_acceleration", msg.linear_acceleration_covariance))


def check_odometry(msg) -> str:
    """'' or why a master nav_msgs/Odometry is unusable (stamp, finite unit orientation, finite
    twist.linear, covariance sizes)."""
    try:  # fast path for the usual good message; any doubt goes through the full checks
        o, v, st = msg.pose.pose.orientation, msg.twist.twist.linear, msg.header.stamp
        if (math.isfinite(o.x + o.y + o.z + o.w + v.x + v.y + v.z) and st.sec >= 0
                and 0 <= st.nanosec < NS_PER_S and len(msg.pose.covariance) == 36
                and len(msg.twist.covariance) == 36
                and abs(math.sqrt(o.x * o.x + o.y * o.y + o.z * o.z + o.w * o.w) - 1.0)
                <= QUAT_NORM_TOLERANCE):
            return ""
    except (TypeError, AttributeError):
        pass
    o = msg.pose.pose.orientation
    q = (o.x, o.y, o.z, o.w)
    reason = (check_stamp(msg.header.stamp)
              or check_finite("pose.pose.orientation", q)
              or check_finite("twist.twist.linear", _vec(msg.twist.twist.linear))
              or check_size("pose.covariance", msg.pose.covariance, 36)
              or check_size("twist.covariance", msg.twist.covariance, 36))
    if reason:
        return reason
    norm = math.sqrt(sum(c * c for c in q))
    if norm == 0.0:
        return "bad quaternion: pose.pose.orientation is zero (not set)"
    if abs(norm - 1.0) > QUAT_NORM_TOLERANCE:
        return f"bad quaternion: pose.pose.orientation has norm {norm:.6g}, expected 1"
    return ""


def check_nav_sat_fix(msg) -> str:
    """'' or why a sensor_msgs/NavSatFix is unusable (stamp, status NO_FIX, lat/lon/alt finite
    and in range; NaN altitude means "no altitude" in the message definition)."""
    try:  # fast path for the usual good message; any doubt goes through the full checks
        st, lat, lon = msg.header.stamp, msg.latitude, msg.longitude
        if (st.sec >= 0 and 0 <= st.nanosec < NS_PER_S
                and msg.status.status != _STATUS_NO_FIX
                and math.isfinite(lat + lon + msg.altitude) and -90.0 <= lat <= 90.0
                and -180.0 <= lon <= 180.0):
            return ""
    except (TypeError, AttributeError):
        pass
    reason = check_stamp(msg.header.stamp)
    if reason:
        return reason
    if msg.status.status == _STATUS_NO_FIX:
        return "no fix: status.status = STATUS_NO_FIX"
    if math.isnan(msg.altitude):
        return "not provided: altitude is NaN"
    reason = check_finite("latitude, longitude, altitude",
                          (msg.latitude, msg.longitude, msg.altitude))
    if reason:
        return reason
    if not -90.0 <= msg.latitude <= 90.0:
        return f"out of range: latitude {msg.latitude} deg"
    if not -180.0 <= msg.longitude <= 180.0:
        return f"out of range: longitude {msg.longitude} deg"
    return ""


def check_same_stamp(odom, fix) -> str:
    """'' or why an Odometry and a NavSatFix cannot pair into one master sample (stamps differ)."""
    a, b = stamp_to_ns(odom.header.stamp), stamp_to_ns(fix.header.stamp)
    return "" if a == b else f"bad stamp: odometry {a} ns and fix {b} ns differ"
