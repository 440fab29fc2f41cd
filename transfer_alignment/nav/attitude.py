"""Attitude conventions: one module for DCM, quaternion, Euler angles and body-frame axes.

Frames
    n: local-level ENU.  Body frames: FLU (ROS, REP-103: x forward, y left, z up) at every
    interface; RFU (the paper's: x right, y forward, z up) inside the navigation core, the
    error model and the filters, so that MODEL.md's equations hold verbatim.

DCM
    ``C_b_n`` maps body vectors to nav: ``v_n = C_b_n @ v_b``; ``T_ij = C_b_n[i-1, j-1]``.

Euler angles (paper / PSINS convention for ENU + RFU), rad
    ``C_b_n = Rz(yaw) @ Rx(pitch) @ Ry(roll)``;  pitch = asin(T32), roll = atan2(-T31, T33),
    yaw = atan2(-T12, T22), yaw positive counter-clockwise from north.  Heading (clockwise from
    north, what a compass reads) is ``-yaw`` wrapped to [0, 2 pi).  The attitude measurement of
    the filter uses yaw, pitch, roll in this order.

Quaternions
    scalar-last ``[x, y, z, w]`` as in ROS messages and scipy, rotating body to nav.

Misalignment
    phi (ENU, rad) of a computed frame n' relative to n: ``C_b_n' = (I - [phi x]) C_b_n``; the
    exact correction is ``C_b_n = expm([phi x]) C_b_n'``.
"""
from __future__ import annotations

import math

import numpy as np

#: v_rfu = P_RFU_FLU @ v_flu  (right = -left, forward = x_flu, up = up).
P_RFU_FLU = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
#: v_flu = P_FLU_RFU @ v_rfu.
P_FLU_RFU = P_RFU_FLU.T.copy()


def flu_to_rfu(v_flu) -> np.ndarray:
    """Body vector(s) (..., 3) from FLU to RFU axes."""
    return np.asarray(v_flu, dtype=float) @ P_FLU_RFU


def rfu_to_flu(v_rfu) -> np.ndarray:
    """Body vector(s) (..., 3) from RFU to FLU axes."""
    return np.asarray(v_rfu, dtype=float) @ P_RFU_FLU


def dcm_rfu_from_flu(C_flu_n) -> np.ndarray:
    """C_rfu^n from C_flu^n (same physical body, other axis labels)."""
    return np.asarray(C_flu_n) @ P_FLU_RFU


def dcm_flu_from_rfu(C_rfu_n) -> np.ndarray:
    """C_flu^n from C_rfu^n."""
    return np.asarray(C_rfu_n) @ P_RFU_FLU


def wrap_angle(a):
    """Wrap angle(s) in rad to (-pi, pi]."""
    w = np.mod(np.asarray(a, dtype=float) + math.pi, 2.0 * math.pi) - math.pi
    w = np.where(w == -math.pi, math.pi, w)
    return float(w) if np.ndim(w) == 0 else w


def skew(v) -> np.ndarray:
    """[v x], the cross-product matrix of a 3-vector."""
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def dcm_from_euler(pitch: float, roll: float, yaw: float) -> np.ndarray:
    """C_b^n (RFU body, ENU nav) from the paper's Euler angles (rad)."""
    sp, cp = math.sin(pitch), math.cos(pitch)
    sr, cr = math.sin(roll), math.cos(roll)
    sy, cy = math.sin(yaw), math.cos(yaw)
    return np.array([
        [cy * cr - sy * sp * sr, -sy * cp, cy * sr + sy * sp * cr],
        [sy * cr + cy * sp * sr, cy * cp, sy * sr - cy * sp * cr],
        [-cp * sr, sp, cp * cr],
    ])


def dcm_from_zyx(yaw: float, pitch: float, roll: float) -> np.ndarray:
    """C of the intrinsic rotations yaw about z, then pitch about the new y, then roll about
    the new x (rad): Rz(yaw) @ Ry(pitch) @ Rx(roll), computed as scipy's
    ``Rotation.from_euler("ZYX", [yaw, pitch, roll]).as_matrix()`` does (the three elementary
    quaternions composed, then the matrix), to the same bits, without loading scipy.spatial."""
    def quat(axis: int, a: float) -> list[float]:
        q = [0.0, 0.0, 0.0, math.cos(a / 2)]
        q[axis] = math.sin(a / 2)
        return q

    def compose(p: list[float], q: list[float]) -> list[float]:
        c0 = p[1] * q[2] - p[2] * q[1]
        c1 = p[2] * q[0] - p[0] * q[2]
        c2 = p[0] * q[1] - p[1] * q[0]
        return [p[3] * q[0] + q[3] * p[0] + c0, p[3] * q[1] + q[3] * p[1] + c1,
                p[3] * q[2] + q[3] * p[2] + c2,
                p[3] * q[3] - p[0] * q[0] - p[1] * q[1] - p[2] * q[2]]

    x, y, z, w = compose(compose(quat(2, yaw), quat(1, pitch)), quat(0, roll))
    x2, y2, z2, w2 = x * x, y * y, z * z, w * w
    xy, zw, xz, yw, yz, xw = x * y, z * w, x * z, y * w, y * z, x * w
    return np.array([[x2 - y2 - z2 + w2, 2 * (xy - zw), 2 * (xz + yw)],
                     [2 * (xy + zw), -x2 + y2 - z2 + w2, 2 * (yz - xw)],
                     [2 * (xz - yw), 2 * (yz + xw), -x2 - y2 + z2 + w2]])


def euler_from_dcm(C_b_n) -> np.ndarray:
    """[pitch, roll, yaw] (rad) of an RFU-body C_b^n; pitch in [-pi/2, pi/2]."""
    C = np.asarray(C_b_n)
    pitch = math.asin(max(-1.0, min(1.0, C[2, 1])))
    roll = math.atan2(-C[2, 0], C[2, 2])
    yaw = math.atan2(-C[0, 1], C[1, 1])
    return np.array([pitch, roll, yaw])


def heading_from_yaw(yaw):
    """Heading clockwise from north in [0, 2 pi) from the paper's yaw (rad)."""
    return np.mod(-np.asarray(yaw, dtype=float), 2.0 * math.pi)


def quat_from_dcm(C_b_n) -> np.ndarray:
    """Scalar-last quaternion [x, y, z, w] (body to nav) of a rotation matrix, with w >= 0
    (Shepperd's method: the largest of the four squared components first)."""
    (a, b, c), (d, e, f), (g, h, i) = np.asarray(C_b_n, dtype=float).tolist()
    tr = a + e + i
    k = max(tr, a, e, i)
    if k == tr:
        w = 0.5 * math.sqrt(max(1.0 + tr, 0.0))
        q = ((h - f) / (4 * w), (c - g) / (4 * w), (d - b) / (4 * w), w)
    elif k == a:
        x = 0.5 * math.sqrt(max(1.0 + a - e - i, 0.0))
        q = (x, (b + d) / (4 * x), (c + g) / (4 * x), (h - f) / (4 * x))
    elif k == e:
        y = 0.5 * math.sqrt(max(1.0 - a + e - i, 0.0))
        q = ((b + d) / (4 * y), y, (f + h) / (4 * y), (c - g) / (4 * y))
    else:
        z = 0.5 * math.sqrt(max(1.0 - a - e + i, 0.0))
        q = ((c + g) / (4 * z), (f + h) / (4 * z), z, (d - b) / (4 * z))
    out = np.array(q)
    out /= math.sqrt(float(out @ out))
    return -out if out[3] < 0 else out


def dcm_from_quat(q_xyzw) -> np.ndarray:
    """DCM body to nav of a scalar-last quaternion (normalised on the way)."""
    x, y, z, w = (float(c) for c in q_xyzw)
    n = x * x + y * y + z * z + w * w
    if not n > 0.0:
        raise ValueError(f"quaternion {q_xyzw!r} has no direction")
    s = 2.0 / n
    xx, yy, zz = s * x * x, s * y * y, s * z * z
    xy, xz, yz = s * x * y, s * x * z, s * y * z
    wx, wy, wz = s * w * x, s * w * y, s * w * z
    return np.array([[1.0 - yy - zz, xy - wz, xz + wy],
                     [xy + wz, 1.0 - xx - zz, yz - wx],
                     [xz - wy, yz + wx, 1.0 - xx - yy]])


def dcm_from_rotvec(rv) -> np.ndarray:
    """Rotation matrix exp([rv x]) of a rotation vector (rad), Rodrigues' formula
    I + (sin a / a) K + ((1 - cos a) / a^2) K^2, K = [rv x], a = |rv| (the series
    I + K + K^2 / 2 below 1e-8 rad); in scalars, numpy costing more per call at 3x3."""
    x, y, z = np.asarray(rv, dtype=float).reshape(3).tolist()
    a = math.sqrt(x * x + y * y + z * z)
    if a < 1e-8:
        s, c = 1.0, 0.5
    else:
        s, c = math.sin(a) / a, (1.0 - math.cos(a)) / (a * a)
    xy, xz, yz = c * x * y, c * x * z, c * y * z
    return np.array([[1.0 - c * (y * y + z * z), xy - s * z, xz + s * y],
                     [xy + s * z, 1.0 - c * (x * x + z * z), yz - s * x],
                     [xz - s * y, yz + s * x, 1.0 - c * (x * x + y * y)]])


def rotvec_from_dcm(C) -> np.ndarray:
    """Rotation vector (rad) of a rotation matrix (log map; scipy near pi)."""
    C = np.asarray(C, dtype=float)
    (c00, c01, c02), (c10, c11, c12), (c20, c21, c22) = C.tolist()
    c = 0.5 * (c00 + c11 + c22 - 1.0)
    if c < -0.99:   # rare: scipy's import is 0.1 s of start-up, so here
        from scipy.spatial.transform import Rotation

        return Rotation.from_matrix(C).as_rotvec()
    w0, w1, w2 = 0.5 * (c21 - c12), 0.5 * (c02 - c20), 0.5 * (c10 - c01)
    s = math.sqrt(w0 * w0 + w1 * w1 + w2 * w2)
    k = math.atan2(s, max(-1.0, min(1.0, c))) / s if s > 1e-12 else 1.0
    return np.array([w0 * k, w1 * k, w2 * k])


def misalignment(C_b_n_computed, C_b_n_true) -> np.ndarray:
    """phi (ENU, rad) such that C_computed = expm(-[phi x]) C_true, i.e. the small-angle
    ``C_b_n' = (I - [phi x]) C_b_n`` of MODEL.md, exact for any size."""
    return rotvec_from_dcm(np.asarray(C_b_n_true) @ np.asarray(C_b_n_computed).T)


def correct_dcm(C_b_n_computed, phi) -> np.ndarray:
    """Remove a misalignment phi (ENU, rad): C_b_n = expm([phi x]) C_b_n'."""
    return dcm_from_rotvec(phi) @ np.asarray(C_b_n_computed)


def orthonormalise(C) -> np.ndarray:
    """Nearest rotation matrix (SVD)."""
    u, _, vt = np.linalg.svd(np.asarray(C))
    R = u @ vt
    if np.linalg.det(R) < 0:
        u[:, -1] *= -1.0
        R = u @ vt
    return R
