"""The estimate fields of one loop's output (align/loop.py ``ErrorStateLoop.estimates``) from its
states and what it fed back, in one compiled call: at every epoch of every candidate of the
bank, a dozen rotations and axis relabellings of 3-vectors cost far more in numpy's call
overhead than in arithmetic.

With ``x`` and ``sd`` the states and their standard deviations (SI, n), the layout ``L``
(model/augmented.py) and the fed-back totals (``R_applied``: the attitude corrections
applied, ``gyro_comp`` / ``accel_comp``: the IMU compensations, RFU; the nominal mounting
``C_mount`` and the configured one ``C_mount_configured``, slave FLU -> master FLU; the nominal
lever arm, master FLU m):

- ``phi_enu`` = rotvec(exp([x_phi x]) R_applied), ``phi_std`` = sd_phi;
- the biases fed back plus the states, FLU, with their stds' magnitudes in FLU;
- ``extra``: the mounting error rotvec(C_mount_configured^T C_mount exp([mu x])) (mu the
  mounting states in FLU), the flexure angles and rates, the master latency (``latency_s``:
  the configured latency plus the delay fed back, plus the state), the lever arm (nominal
  plus the states), each with its std.

:func:`estimate_fields_numpy` is the same in numpy (nav/attitude.py): the oracle of
test_model_options.py and the fallback where a rotation is too close to 180 deg for the
compiled log map (``attitude.rotvec_from_dcm`` goes to scipy there).  Compiled at import for
a fixed signature and cached on disk like :mod:`.kernels`.
"""
from __future__ import annotations

import math

import numba
import numpy as np
from numba import types as nt

from transfer_alignment.jit import kernel
from transfer_alignment.nav import attitude as att

_M = nt.float64[:, ::1]
_V = nt.float64[::1]
_jit = numba.njit(cache=True)
#: Rows of the kernel's output: phi, gyro and accel biases (FLU), their stds, then (value, std)
#: of mounting, flexure angle, flexure rate, lever arm.
_ROWS = 14


@_jit
def _exp(x, y, z, C) -> None:
    """``attitude.dcm_from_rotvec`` of (x, y, z) into ``C``."""
    a = math.sqrt(x * x + y * y + z * z)
    if a < 1e-8:
        s, c = 1.0, 0.5
    else:
        s, c = math.sin(a) / a, (1.0 - math.cos(a)) / (a * a)
    xy, xz, yz = c * x * y, c * x * z, c * y * z
    C[0, 0], C[0, 1], C[0, 2] = 1.0 - c * (y * y + z * z), xy - s * z, xz + s * y
    C[1, 0], C[1, 1], C[1, 2] = xy + s * z, 1.0 - c * (x * x + z * z), yz - s * x
    C[2, 0], C[2, 1], C[2, 2] = xz - s * y, yz + s * x, 1.0 - c * (x * x + y * y)


@_jit
def _log(C, out, row) -> bool:
    """``attitude.rotvec_from_dcm`` of ``C`` into ``out[row]``; False where it would go to
    scipy (a rotation near 180 deg)."""
    c = 0.5 * (C[0, 0] + C[1, 1] + C[2, 2] - 1.0)
    if c < -0.99:
        return False
    w0, w1, w2 = 0.5 * (C[2, 1] - C[1, 2]), 0.5 * (C[0, 2] - C[2, 0]), 0.5 * (C[1, 0] - C[0, 1])
    s = math.sqrt(w0 * w0 + w1 * w1 + w2 * w2)
    k = math.atan2(s, max(-1.0, min(1.0, c))) / s if s > 1e-12 else 1.0
    out[row, 0], out[row, 1], out[row, 2] = w0 * k, w1 * k, w2 * k
    return True


@_jit
def _mul(A, B, At):
    """A B, or A^T B when ``At`` (3x3)."""
    C = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            s = 0.0
            for k in range(3):
                s += (A[k, i] if At else A[i, k]) * B[k, j]
            C[i, j] = s
    return C


@_jit
def _flu(v, i, n, out, row, base, absolute) -> None:
    """``out[row]`` = ``base`` + rfu_to_flu(v[i:i+n], zero-padded to 3), or its magnitude."""
    r = np.zeros(3)
    for k in range(n):
        r[k] = v[i + k]
    f0, f1, f2 = r[1], -r[0], r[2]
    if absolute:
        f0, f1, f2 = abs(f0), abs(f1), abs(f2)
    out[row, 0], out[row, 1], out[row, 2] = base[0] + f0, base[1] + f1, base[2] + f2


@kernel(nt.boolean(_V, _V, _M, _V, _V, _M, _M, _V, nt.intp, nt.intp, nt.intp, nt.intp,
                   nt.intp, nt.intp, nt.intp, nt.intp, _M))
def fields(x, sd, R_applied, gyro_comp, accel_comp, C_mount, C_mount_configured, lever_arm,
           att_i, gyro_i, accel_i, n_accel, mount_i, flex_i, rate_i, lever_i, out):
    """The rows of ``_ROWS`` into ``out`` (module docstring; the first state of each block,
    -1 for an absent one; ``n_accel`` accelerometer bias states); False where a rotation is
    too close to 180 deg (``out`` then incomplete)."""
    zero = np.zeros(3)
    C = np.empty((3, 3))
    _exp(x[att_i], x[att_i + 1], x[att_i + 2], C)
    if not _log(_mul(C, R_applied, False), out, 0):
        return False
    g = np.empty(3)                 # comp (RFU) + state in FLU: the sum taken in RFU first
    a = np.empty(3)
    for k in range(3):
        g[k] = gyro_comp[k] + x[gyro_i + k]
        a[k] = accel_comp[k] + (x[accel_i + k] if k < n_accel else 0.0)
    _flu(g, 0, 3, out, 1, zero, False)
    _flu(a, 0, 3, out, 2, zero, False)
    for k in range(3):
        out[3, k] = sd[att_i + k]
    _flu(sd, gyro_i, 3, out, 4, zero, True)
    _flu(sd, accel_i, n_accel, out, 5, zero, True)
    if mount_i >= 0:
        _flu(x, mount_i, 3, out, 7, zero, False)           # mu (FLU), a scratch row
        _exp(out[7, 0], out[7, 1], out[7, 2], C)
        if not _log(_mul(C_mount_configured, _mul(C_mount, C, False), True), out, 6):
            return False
        _flu(sd, mount_i, 3, out, 7, zero, True)
    if flex_i >= 0:
        _flu(x, flex_i, 3, out, 8, zero, False)
        _flu(sd, flex_i, 3, out, 9, zero, True)
        _flu(x, rate_i, 3, out, 10, zero, False)
        _flu(sd, rate_i, 3, out, 11, zero, True)
    if lever_i >= 0:
        _flu(x, lever_i, 3, out, 12, lever_arm, False)
        _flu(sd, lever_i, 3, out, 13, zero, True)
    return True


def _start(s: slice | None) -> int:
    return -1 if s is None else s.start


def estimate_fields(L, x, sd, R_applied, gyro_comp, accel_comp, C_mount, C_mount_configured,
                    lever_arm, latency_s: float) -> dict:
    """The estimate fields (module docstring) in one compiled call (:func:`fields`), or
    :func:`estimate_fields_numpy` where that cannot form them."""
    c = np.ascontiguousarray
    out = np.empty((_ROWS, 3))
    ok = fields(c(x, dtype=float), c(sd, dtype=float), c(R_applied, dtype=float),
                np.array(gyro_comp, dtype=float), np.array(accel_comp, dtype=float),
                c(C_mount, dtype=float), c(C_mount_configured, dtype=float),
                c(lever_arm, dtype=float), L.attitude.start, L.gyro_drift.start,
                L.accel_bias.start, L.accel_bias.stop - L.accel_bias.start,
                _start(L.mounting), _start(L.flexure_angle), _start(L.flexure_rate),
                _start(L.lever_arm), out)
    if not ok:
        return estimate_fields_numpy(L, x, sd, R_applied, gyro_comp, accel_comp, C_mount,
                                     C_mount_configured, lever_arm, latency_s)
    extra = {}
    if L.mounting is not None:
        extra["mounting_rad_flu"] = (out[6], out[7])
    if L.flexure_angle is not None:
        extra["flexure_rad_flu"] = (out[8], out[9])
        extra["flexure_rate_rad_s_flu"] = (out[10], out[11])
    if L.delay is not None:
        i = L.delay.start
        extra["master_latency_s"] = (latency_s + float(x[i]), float(sd[i]))
    if L.lever_arm is not None:
        extra["lever_arm_m"] = (out[12], out[13])
    return dict(phi_enu=out[0], gyro_bias_flu=out[1], accel_bias_flu=out[2], phi_std=out[3],
                gyro_bias_std_flu=out[4], accel_bias_std_flu=out[5], extra=extra)


def estimate_fields_numpy(L, x, sd, R_applied, gyro_comp, accel_comp, C_mount,
                          C_mount_configured, lever_arm, latency_s: float) -> dict:
    """:func:`estimate_fields` in numpy (nav/attitude.py)."""
    phi = att.rotvec_from_dcm(att.dcm_from_rotvec(x[L.attitude]) @ R_applied)
    gyro_rfu = np.asarray(gyro_comp) + x[L.gyro_drift]
    accel_rfu = np.asarray(accel_comp) + L.vec3(x, "accel_bias")

    def flu(block):
        return att.rfu_to_flu(x[block]), np.abs(att.rfu_to_flu(sd[block]))

    extra = {}
    if L.mounting is not None:
        mu, mu_sd = flu(L.mounting)
        C = C_mount @ att.dcm_from_rotvec(mu)
        extra["mounting_rad_flu"] = (att.rotvec_from_dcm(C_mount_configured.T @ C), mu_sd)
    if L.flexure_angle is not None:
        extra["flexure_rad_flu"] = flu(L.flexure_angle)
        extra["flexure_rate_rad_s_flu"] = flu(L.flexure_rate)
    if L.delay is not None:
        i = L.delay.start
        extra["master_latency_s"] = (latency_s + float(x[i]), float(sd[i]))
    if L.lever_arm is not None:
        dr, dr_sd = flu(L.lever_arm)
        extra["lever_arm_m"] = (lever_arm + dr, dr_sd)
    return dict(
        phi_enu=phi, gyro_bias_flu=att.rfu_to_flu(gyro_rfu),
        accel_bias_flu=att.rfu_to_flu(accel_rfu), phi_std=sd[L.attitude],
        gyro_bias_std_flu=np.abs(att.rfu_to_flu(sd[L.gyro_drift])),
        accel_bias_std_flu=np.abs(att.rfu_to_flu(L.vec3(sd, "accel_bias"))), extra=extra)
