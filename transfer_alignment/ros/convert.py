"""Conversions between ROS messages and the aligner's types: pure functions, no node.

Messages are read by attribute only, so rclpy messages and rosbags-deserialised messages both
convert; the ``*_to_msg`` / ``*_from_*`` builders return rclpy messages.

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
from typing import Any, NamedTuple, Sequence

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Vector3Stamped
from nav_msgs.msg import Odometry
from sensor_msgs.msg import Imu, NavSatFix, NavSatStatus
from std_msgs.msg import Float64

from transfer_alignment.align.types import (AlignmentOutput, ImuSample, MasterNavSample,
                                            NavSolution)
from transfer_alignment.nav.earth import local_enu

NS_PER_S = 1_000_000_000

_H = math.sqrt(0.5)
#: NED -> ENU world axes as a quaternion (half turn about (1, 1, 0)/sqrt(2)), xyzw.
Q_NED_ENU = (_H, _H, 0.0, 0.0)
#: FLU <-> FRD body axes as a quaternion (half turn about x), xyzw.
Q_FLU_FRD = (1.0, 0.0, 0.0, 0.0)
#: Largest accepted | |q| - 1 | of an input orientation (it is normalised on conversion).
QUAT_NORM_TOLERANCE = 1e-2


# ---------------------------------------------------------------------------- time
def stamp_to_s(stamp) -> float:
    """builtin_interfaces/Time -> s (float; ~0.2 us resolution at Unix-epoch stamps)."""
    return stamp.sec + stamp.nanosec * 1e-9


def stamp_to_ns(stamp) -> int:
    """builtin_interfaces/Time -> integer ns, exact."""
    return stamp.sec * NS_PER_S + stamp.nanosec


def stamp_from_s(t: float) -> Time:
    """s -> builtin_interfaces/Time, rounded to the nearest ns of the float ``t``."""
    sec = math.floor(t)
    nsec = round((t - sec) * 1e9)
    if nsec >= NS_PER_S:
        sec, nsec = sec + 1, nsec - NS_PER_S
    return Time(sec=int(sec), nanosec=int(nsec))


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


# ---------------------------------------------------------------------------- messages -> core
def imu_from_msg(msg, frd: bool = False) -> ImuSample:
    """sensor_msgs/Imu -> ImuSample (FLU; ``frd=True`` for a driver publishing FRD axes)."""
    w, a = msg.angular_velocity, msg.linear_acceleration
    if frd:
        gyro = (w.x, -w.y, -w.z)
        accel = (a.x, -a.y, -a.z)
    else:
        gyro = (w.x, w.y, w.z)
        accel = (a.x, a.y, a.z)
    return ImuSample(stamp_to_s(msg.header.stamp), np.array(gyro, dtype=float),
                     np.array(accel, dtype=float))


def master_nav_from_msgs(odom, fix, ned: bool = False) -> MasterNavSample:
    """nav_msgs/Odometry (attitude, body-frame twist) + sensor_msgs/NavSatFix (WGS-84 position)
    -> MasterNavSample at the odometry's stamp.  ``ned=True``: the odometry is NED world / FRD
    body.  The orientation is normalised; check it first with :func:`check_odometry`."""
    q = _unit_quat(odom.pose.pose.orientation)
    tl = odom.twist.twist.linear
    v_body = (float(tl.x), float(tl.y), float(tl.z))
    if ned:
        q = quat_flu_enu_from_frd_ned(q)
        v_body = frd_to_flu(*v_body)
    return MasterNavSample(
        t=stamp_to_s(odom.header.stamp), q_flu_enu=np.array(q),
        v_enu=np.array(quat_rotate(q, v_body)), lat=math.radians(fix.latitude),
        lon=math.radians(fix.longitude), h=float(fix.altitude))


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
                      twist_covariance=None, ned: bool = False) -> Odometry:
    """MasterNavSample / NavSolution -> nav_msgs/Odometry.

    Pose: orientation body -> world; position = local ENU of (lat, lon, h) relative to
    ``origin = (lat0 rad, lon0 rad, h0 m)`` (earth.local_enu), zeros if no origin.  Twist in the
    body frame ``child_frame_id``: linear = C^T v_enu, angular = ``nav.gyro_flu`` (NavSolution)
    or zeros.  Covariances (6x6 in the message's own axes) are copied if given, else zeros
    ("unknown").  ``ned=True`` writes NED world / FRD body instead."""
    q = tuple(float(v) for v in nav.q_flu_enu)
    n = math.sqrt(sum(v * v for v in q))
    q = tuple(v / n for v in q)
    v_body = quat_rotate(_conj(q), [float(v) for v in nav.v_enu])
    gyro = getattr(nav, "gyro_flu", None)
    w_body = (0.0, 0.0, 0.0) if gyro is None else tuple(float(v) for v in gyro)
    pos = (0.0, 0.0, 0.0) if origin is None else tuple(local_enu(nav.lat, nav.lon, nav.h,
                                                                 origin).tolist())
    if ned:
        q = quat_flu_enu_from_frd_ned(q)
        v_body, w_body, pos = frd_to_flu(*v_body), frd_to_flu(*w_body), ned_to_enu(*pos)
    msg = Odometry()
    msg.header.stamp = stamp_from_s(nav.t)
    msg.header.frame_id = frame_id
    msg.child_frame_id = child_frame_id
    pp = msg.pose.pose
    pp.position.x, pp.position.y, pp.position.z = pos
    pp.orientation.x, pp.orientation.y, pp.orientation.z, pp.orientation.w = q
    tw = msg.twist.twist
    tw.linear.x, tw.linear.y, tw.linear.z = v_body
    tw.angular.x, tw.angular.y, tw.angular.z = w_body
    if pose_covariance is not None:
        msg.pose.covariance = _covariance(pose_covariance, 6, "pose_covariance")
    if twist_covariance is not None:
        msg.twist.covariance = _covariance(twist_covariance, 6, "twist_covariance")
    return msg


def fix_from_nav(nav: MasterNavSample | NavSolution, frame_id: str,
                 position_covariance=None) -> NavSatFix:
    """Geodetic position -> sensor_msgs/NavSatFix (deg, deg, m above the WGS-84 ellipsoid),
    status FIX.  ``position_covariance``: 3x3 ENU, m^2 (type DIAGONAL_KNOWN when diagonal,
    KNOWN otherwise); none: zeros, type UNKNOWN."""
    msg = NavSatFix()
    msg.header.stamp = stamp_from_s(nav.t)
    msg.header.frame_id = frame_id
    msg.status.status = NavSatStatus.STATUS_FIX
    msg.latitude = math.degrees(nav.lat)
    msg.longitude = math.degrees(nav.lon)
    msg.altitude = float(nav.h)
    if position_covariance is None:
        msg.position_covariance_type = NavSatFix.COVARIANCE_TYPE_UNKNOWN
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


def _vector3_stamped(t: float, frame_id: str, v) -> Vector3Stamped:
    msg = Vector3Stamped()
    msg.header.stamp = stamp_from_s(t)
    msg.header.frame_id = frame_id
    msg.vector.x, msg.vector.y, msg.vector.z = (float(c) for c in v)
    return msg


def alignment_msgs(out: AlignmentOutput, body_frame_id: str,
                   nav_frame_id: str = "enu") -> AlignmentMessages:
    """AlignmentOutput -> misalignment phi (rad, ENU, ``nav_frame_id``), gyro drift (rad/s) and
    accelerometer bias (m/s^2) in the slave body frame ``body_frame_id`` (FLU), xi."""
    return AlignmentMessages(
        misalignment=_vector3_stamped(out.t, nav_frame_id, out.phi_enu),
        gyro_bias=_vector3_stamped(out.t, body_frame_id, out.gyro_bias_flu),
        accel_bias=_vector3_stamped(out.t, body_frame_id, out.accel_bias_flu),
        xi=Float64(data=float(out.xi)))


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
    reason = check_stamp(msg.header.stamp)
    if reason:
        return reason
    if msg.status.status == NavSatStatus.STATUS_NO_FIX:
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
