"""The core measurement residual z (slave minus reference) of many master samples in one
compiled call, without the H that :func:`.augmented.core_measurement` builds beside it: what
``master_averaging`` (align/averaging.py) needs at every master sample of an epoch, where
only the epoch's own update needs H.

For each master sample k: the master attitude ``q_m`` (FLU -> ENU, xyzw) and velocity ``v_m``
(ENU, m/s), its body rate ``w_m`` (FLU, rad/s), and the slave navigation at its time ``q_s``
(RFU -> ENU) and ``v_s``; with the nominal mounting ``C_mount`` (slave FLU -> master FLU) and
the lever arm ``r`` (master FLU, m):

- reference attitude ``C_ref = C_m C_mount`` relabelled RFU (``attitude.dcm_rfu_from_flu``),
- reference velocity ``v_ref = v_m + C_m (w_m x r)`` (``align/reference.py slave_point``),
- ``z = [v_s - v_ref (E, N; and U for the full core), attitude residual]``, the attitude
  residual of ``error_model.attitude_residual`` ("euler": yaw, pitch, roll differences each
  wrapped to (-pi, pi]; "dcm": the rotation vector of C_ref C_s^T).

:func:`mean_residual` returns their mean; it agrees with the numpy functions named above to
rounding (test/test_master_averaging.py compares them).  :func:`master_reference` gives the
reference attitude and the slave point of one master sample (the epoch's update) in one call.
Compiled at import for fixed signatures and cached on disk (``cache=True``) like
:mod:`.kernels` (``earth.radii`` compiled in: after editing nav/earth.py, delete the cache
files of ``model/__pycache__``).
"""
from __future__ import annotations

import math

import numba
import numpy as np
from numba import types as nt

from transfer_alignment.jit import kernel
from transfer_alignment.nav import attitude, earth

_M = nt.float64[:, ::1]
_V = nt.float64[::1]
_F8 = nt.float64
_jit = numba.njit(cache=True)
_TWO_PI = 2.0 * math.pi


@_jit
def _dcm(q, k, C) -> bool:
    """``attitude.dcm_from_quat`` of the quaternion row ``q[k]`` into ``C``; False when it has
    no direction."""
    x, y, z, w = q[k, 0], q[k, 1], q[k, 2], q[k, 3]
    n = x * x + y * y + z * z + w * w
    if not n > 0.0:
        return False
    s = 2.0 / n
    xx, yy, zz = s * x * x, s * y * y, s * z * z
    xy, xz, yz = s * x * y, s * x * z, s * y * z
    wx, wy, wz = s * w * x, s * w * y, s * w * z
    C[0, 0], C[0, 1], C[0, 2] = 1.0 - yy - zz, xy - wz, xz + wy
    C[1, 0], C[1, 1], C[1, 2] = xy + wz, 1.0 - xx - zz, yz - wx
    C[2, 0], C[2, 1], C[2, 2] = xz - wy, yz + wx, 1.0 - xx - yy
    return True


@_jit
def _wrap(a: float) -> float:
    """``attitude.wrap_angle``: (-pi, pi], numpy's float modulo."""
    w = np.mod(a + math.pi, _TWO_PI) - math.pi
    return math.pi if w == -math.pi else w


@_jit
def _euler(C):
    """(pitch, roll, yaw) of ``attitude.euler_from_dcm``."""
    return (math.asin(max(-1.0, min(1.0, C[2, 1]))), math.atan2(-C[2, 0], C[2, 2]),
            math.atan2(-C[0, 1], C[1, 1]))


@kernel(nt.intp(_M, _M, _M, _M, _M, _M, _V, nt.intp, nt.boolean, _V))
def mean_residual(q_s, v_s, q_m, v_m, w_m, C_mount, r, nv, euler, z):
    """The mean over the N rows of the residuals of the module docstring into ``z`` (nv + 3:
    ``nv`` velocity rows, then the attitude rows; "euler" attitude when ``euler``, else
    "dcm").  Returns -1, or the first row k whose residual it cannot form (a quaternion
    without direction; with "dcm" a rotation beyond about 172 deg, where
    ``attitude.rotvec_from_dcm`` goes to scipy): z is then undefined."""
    n = q_s.shape[0]
    Cm, Cs, Cr = np.empty((3, 3)), np.empty((3, 3)), np.empty((3, 3))
    lever = r[0] != 0.0 or r[1] != 0.0 or r[2] != 0.0
    for i in range(nv + 3):
        z[i] = 0.0
    for k in range(n):
        if not (_dcm(q_m, k, Cm) and _dcm(q_s, k, Cs)):
            return k
        for i in range(3):                      # C_ref = (C_m C_mount) relabelled RFU
            a0 = Cm[i, 0] * C_mount[0, 0] + Cm[i, 1] * C_mount[1, 0] + Cm[i, 2] * C_mount[2, 0]
            a1 = Cm[i, 0] * C_mount[0, 1] + Cm[i, 1] * C_mount[1, 1] + Cm[i, 2] * C_mount[2, 1]
            a2 = Cm[i, 0] * C_mount[0, 2] + Cm[i, 1] * C_mount[1, 2] + Cm[i, 2] * C_mount[2, 2]
            Cr[i, 0], Cr[i, 1], Cr[i, 2] = -a1, a0, a2
        for i in range(nv):
            v = v_m[k, i]
            if lever:
                wx, wy, wz = w_m[k, 0], w_m[k, 1], w_m[k, 2]
                c0 = wy * r[2] - wz * r[1]
                c1 = wz * r[0] - wx * r[2]
                c2 = wx * r[1] - wy * r[0]
                v = v + (Cm[i, 0] * c0 + Cm[i, 1] * c1 + Cm[i, 2] * c2)
            z[i] += v_s[k, i] - v
        if euler:
            ps, rs, ys = _euler(Cs)
            pr, rr, yr = _euler(Cr)
            z[nv] += _wrap(ys - yr)
            z[nv + 1] += _wrap(ps - pr)
            z[nv + 2] += _wrap(rs - rr)
        else:                                   # rotvec(C_ref C_s^T)
            for i in range(3):
                for j in range(3):
                    Cm[i, j] = (Cr[i, 0] * Cs[j, 0] + Cr[i, 1] * Cs[j, 1]
                                + Cr[i, 2] * Cs[j, 2])
            c = 0.5 * (Cm[0, 0] + Cm[1, 1] + Cm[2, 2] - 1.0)
            if c < -0.99:
                return k
            w0 = 0.5 * (Cm[2, 1] - Cm[1, 2])
            w1 = 0.5 * (Cm[0, 2] - Cm[2, 0])
            w2 = 0.5 * (Cm[1, 0] - Cm[0, 1])
            s = math.sqrt(w0 * w0 + w1 * w1 + w2 * w2)
            f = math.atan2(s, max(-1.0, min(1.0, c))) / s if s > 1e-12 else 1.0
            z[nv] += w0 * f
            z[nv + 1] += w1 * f
            z[nv + 2] += w2 * f
    for i in range(nv + 3):
        z[i] /= n
    return -1


_radii = _jit(earth.radii)


@kernel(nt.Tuple((nt.boolean, _M, _M, _V, _F8, _F8, _F8))(_M, _V, _F8, _F8, _F8, _V, _M,
                                                           _V))
def reference(q_m, v_m, lat, lon, h, w_m, C_mount, r):
    """The master sample's reference of the slave (``align/loop.py ErrorStateLoop._reference``):
    (ok, C_m FLU -> ENU, C_ref = C_m C_mount relabelled RFU, and the slave point of
    ``align/reference.py slave_point``: velocity ENU m/s, latitude, longitude rad, height m)
    for the master attitude ``q_m`` (1 x 4 xyzw), velocity ``v_m``, position, body rate
    ``w_m`` (FLU rad/s), mounting and lever arm ``r`` (master FLU, m); ok False when ``q_m``
    has no direction (the rest placeholders)."""
    Cm, Cr, v = np.empty((3, 3)), np.empty((3, 3)), v_m.copy()
    if not _dcm(q_m, 0, Cm):
        return False, Cm, Cr, v, lat, lon, h
    for i in range(3):
        a0 = Cm[i, 0] * C_mount[0, 0] + Cm[i, 1] * C_mount[1, 0] + Cm[i, 2] * C_mount[2, 0]
        a1 = Cm[i, 0] * C_mount[0, 1] + Cm[i, 1] * C_mount[1, 1] + Cm[i, 2] * C_mount[2, 1]
        a2 = Cm[i, 0] * C_mount[0, 2] + Cm[i, 1] * C_mount[1, 2] + Cm[i, 2] * C_mount[2, 2]
        Cr[i, 0], Cr[i, 1], Cr[i, 2] = -a1, a0, a2
    if r[0] == 0.0 and r[1] == 0.0 and r[2] == 0.0:
        return True, Cm, Cr, v, lat, lon, h
    wx, wy, wz = w_m[0], w_m[1], w_m[2]
    c0, c1, c2 = wy * r[2] - wz * r[1], wz * r[0] - wx * r[2], wx * r[1] - wy * r[0]
    d = np.empty(3)
    for i in range(3):
        v[i] += Cm[i, 0] * c0 + Cm[i, 1] * c1 + Cm[i, 2] * c2
        d[i] = Cm[i, 0] * r[0] + Cm[i, 1] * r[1] + Cm[i, 2] * r[2]
    r_m, r_n = _radii(lat)
    return (True, Cm, Cr, v, lat + d[1] / (r_m + h), lon + d[0] / ((r_n + h) * math.cos(lat)),
            h + d[2])


def master_reference(m, gyro_m_flu, C_mount_flu, lever_arm_m):
    """(C_m FLU -> ENU, reference C RFU -> ENU through the mounting ``C_mount_flu``, the slave
    point's v ENU, lat, lon, h over the lever arm ``lever_arm_m``, master FLU m) of the master
    sample ``m`` (``align/sync.py MasterAt``) with its rate ``gyro_m_flu`` (FLU rad/s):
    :func:`reference`; ValueError for a quaternion without direction."""
    c = np.ascontiguousarray
    ok, *ref = reference(c(m.q_flu_enu, dtype=float).reshape(1, 4), c(m.v_enu, dtype=float),
                         float(m.lat), float(m.lon), float(m.h), c(gyro_m_flu, dtype=float),
                         c(C_mount_flu, dtype=float), c(lever_arm_m, dtype=float))
    if not ok:
        attitude.dcm_from_quat(m.q_flu_enu)          # raises, naming the quaternion
    return ref
