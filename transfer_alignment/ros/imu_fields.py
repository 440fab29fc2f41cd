"""What the intake reads of a sensor_msgs/Imu, per message or a batch at a time: pure
functions, no node (ros/convert.py converts the fields to the aligner's samples).

align-bag decodes a chunk's IMU messages into columns (bag/cdr.imu_columns) and tests them
together as ``convert.check_imu``'s fast path does; each message that passes goes to the intake
as its :class:`ImuFields` without a message object, the others are decoded and checked whole.
"""
from __future__ import annotations

from typing import NamedTuple, Sequence

import numpy as np

NS_PER_S = 1_000_000_000


class ImuFields(NamedTuple):
    """What the intake reads of a sensor_msgs/Imu (:func:`imu_fields`): ``frame_id``, the
    stamp as integer ``ns`` and as ``t`` (s, as ``convert.stamp_to_s``), rate and specific
    force (the message's axes) as tuples of floats and their covariances (9 values each)."""

    frame_id: str
    ns: int
    t: float
    gyro: tuple
    accel: tuple
    gyro_cov: Sequence[float]
    accel_cov: Sequence[float]


_new_tuple = tuple.__new__


def imu_fields(msg) -> ImuFields:
    """The :class:`ImuFields` of a sensor_msgs/Imu."""
    w, a, h = msg.angular_velocity, msg.linear_acceleration, msg.header
    st = h.stamp
    sec, nsec = st.sec, st.nanosec
    return _new_tuple(ImuFields, (h.frame_id, sec * NS_PER_S + nsec,
                                  sec + nsec * 1e-9,      # stamp_to_s, inline (200 Hz)
                                  (w.x, w.y, w.z), (a.x, a.y, a.z),
                                  msg.angular_velocity_covariance,
                                  msg.linear_acceleration_covariance))


def imu_fields_many(frame_id: str, sec: np.ndarray, nanosec: np.ndarray,
                    d: np.ndarray, covariances: Sequence[list]) -> list[ImuFields | None]:
    """:func:`imu_fields` of a batch of sensor_msgs/Imu of one frame id given as columns
    (bag/cdr.imu_columns): stamps ``sec``, ``nanosec`` (integer arrays), the 37 doubles of
    each message ``d`` (orientation, its covariance, rate, its covariance, specific force, its
    covariance) and the two covariances per message (lists of tuples).  None for a message
    that fails the fast test of ``convert.check_imu`` (to go through the checks whole), so
    that a message given here passes ``convert.check_imu``: the fields equal
    :func:`imu_fields` of the decoded message bit for bit."""
    w0, w1, w2, a0, a1, a2 = (d[:, i] for i in (13, 14, 15, 25, 26, 27))
    with np.errstate(over="ignore", invalid="ignore"):
        ok = (np.isfinite(w0 + w1 + w2 + a0 + a1 + a2) & (sec >= 0) & (nanosec >= 0)
              & (nanosec < NS_PER_S) & (d[:, 16] != -1.0) & (d[:, 28] != -1.0)).tolist()
    sec64 = sec.astype(np.int64)
    ns = (sec64 * NS_PER_S + nanosec).tolist()
    t = (sec64.astype(np.float64) + nanosec.astype(np.float64) * 1e-9).tolist()
    v = d[:, [13, 14, 15, 25, 26, 27]].tolist()
    gc, ac = covariances
    return [_new_tuple(ImuFields, (frame_id, n, s, (r[0], r[1], r[2]), (r[3], r[4], r[5]),
                                   g, a)) if good else None
            for good, n, s, r, g, a in zip(ok, ns, t, v, gc, ac)]


