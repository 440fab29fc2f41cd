"""The 12-state transfer-alignment error model (MODEL.md Eqs. 1-18): F, G, H and discretisation.

Frames and conventions as in ``transfer_alignment.nav.attitude``: ENU nav, RFU body,
``C_b_n`` body -> nav, misalignment ``C_b_n' = (I - [phi x]) C_b_n`` of the slave's computed
attitude relative to the reference.

State (Eq. 10): ``[dlat, dlon, dVE, dVN, phiE, phiN, phiU, bax, bay, egx, egy, egz]`` in rad, rad,
m/s, m/s, rad (x3), m/s^2 (accel bias, body x/y), rad/s (gyro drift, body x/y/z).

System matrix
    ``F`` is the Jacobian of the navigation equations of ``nav.strapdown.nav_rates`` with
    respect to this error state at the true (or best-known) navigation state.  For ``V_U = 0``
    and neglecting the latitude derivative of the radii of curvature it is exactly the table of
    Eqs. 11-14; ``system_matrix`` also keeps the two kinds of term the paper drops, as they cost
    nothing: the vertical-velocity Coriolis terms (O(V_U / R)) and dR_M/dL, dR_N/dL (O(e^2)
    relative to the transport-rate terms they modify).  The vertical channel (dh, dV_U) is not
    in the state; its errors are taken as zero.
"""
from __future__ import annotations

import math

import numpy as np

from transfer_alignment.nav.attitude import euler_from_dcm, misalignment, wrap_angle

from . import kernels

STATE_NAMES = ("dlat", "dlon", "dVE", "dVN", "phiE", "phiN", "phiU", "bax", "bay",
               "egx", "egy", "egz")
N_STATES = 12
#: Measurements with ``attitude="euler"``: slave minus master, m/s and rad (paper's yaw, pitch,
#: roll; yaw counter-clockwise from north, so a heading difference is ``-dyaw``).
MEAS_NAMES = ("dVE", "dVN", "dyaw", "dpitch", "droll")
#: Measurements with ``attitude="dcm"``: the attitude part is the misalignment phi (rad, ENU).
MEAS_NAMES_DCM = ("dVE", "dVN", "phiE", "phiN", "phiU")
N_MEAS = 5
N_NOISE = 6
ATTITUDE_MODES = ("euler", "dcm")


def system_matrix(lat: float, h: float, v_enu, f_enu, C_b_n) -> np.ndarray:
    """Continuous-time system matrix F (12x12) of the error state (Eqs. 11-14).

    ``lat`` (rad), ``h`` (m), ``v_enu`` = [V_E, V_N, V_U] (m/s), ``f_enu`` specific force in
    nav axes (m/s^2, i.e. ``C_b_n @ f_b``), ``C_b_n`` (RFU body -> ENU).  Radii are R_M + h and
    R_N + h; the V_U and dR/dL terms beyond the paper's table are described in the module
    docstring.  Compiled: :func:`.kernels.paper_system_matrix`.
    """
    return kernels.paper_system_matrix(float(lat), float(h), *kernels.floats3(v_enu),
                                       *kernels.floats3(f_enu),
                                       np.ascontiguousarray(C_b_n, dtype=float))


def noise_input_matrix(C_b_n) -> np.ndarray:
    """Noise input matrix G (12x6) for W = [w_a (m/s^2, body RFU), w_g (rad/s, body RFU)].

    The sensed specific force and rate are f_b + w_a and omega_ib + w_g, so dV_E, dV_N get
    ``C[0:2, :] w_a`` and phi gets ``-C w_g`` (same signs as the bias columns of F).
    """
    C = np.asarray(C_b_n, dtype=float)
    G = np.zeros((N_STATES, N_NOISE))
    G[2:4, 0:3] = C[0:2, :]
    G[4:7, 3:6] = -C
    return G


def _check_mode(attitude: str) -> None:
    if attitude not in ATTITUDE_MODES:
        raise ValueError(f"attitude must be one of {ATTITUDE_MODES}, got {attitude!r}")


def attitude_residual(C_slave, C_master, attitude: str = "euler") -> np.ndarray:
    """Measured attitude difference (3,), rad, slave minus master.

    ``attitude="euler"``: ``[dyaw, dpitch, droll]`` of the paper's Euler angles (Eq. 15, with
    yaw in place of heading), each wrapped to (-pi, pi].  Singular at pitch = +-90 deg.
    ``attitude="dcm"``: the misalignment phi (ENU) itself, ``rotvec(C_master C_slave^T)``,
    exact for any size and free of the Euler singularity (so ``C_slave = expm(-[phi x])
    C_master`` gives back phi).  ``C_master`` is the reference attitude of the slave's body
    axes (any mounting rotation already applied).
    """
    _check_mode(attitude)
    if attitude == "dcm":
        return misalignment(C_slave, C_master)
    d = euler_from_dcm(C_slave) - euler_from_dcm(C_master)   # [pitch, roll, yaw]
    return wrap_angle(d[[2, 0, 1]])


def attitude_jacobian(C_b_n, attitude: str = "euler") -> np.ndarray:
    """H1 (3x3): d attitude_residual / d phi at ``C_b_n`` (Eq. 18, for our yaw/pitch/roll).

    With T = C_b_n and dT = -[phi x] T (first order):
    dyaw = (T12 T32 phiE + T22 T32 phiN) / (T12^2 + T22^2) - phiU,
    dpitch = (-T22 phiE + T12 phiN) / sqrt(T12^2 + T22^2),
    droll = ((T21 T33 - T31 T23) phiE + (T31 T13 - T11 T33) phiN) / (T31^2 + T33^2).
    ``attitude="dcm"`` gives the identity.
    """
    _check_mode(attitude)
    if attitude == "dcm":
        return np.eye(3)
    T = np.asarray(C_b_n, dtype=float)
    t11, t12, t13 = float(T[0, 0]), float(T[0, 1]), float(T[0, 2])
    t21, t22, t23 = float(T[1, 0]), float(T[1, 1]), float(T[1, 2])
    t31, t32, t33 = float(T[2, 0]), float(T[2, 1]), float(T[2, 2])
    cy2 = t12 * t12 + t22 * t22
    cr2 = t31 * t31 + t33 * t33
    cy = math.sqrt(cy2)
    return np.array([
        [t12 * t32 / cy2, t22 * t32 / cy2, -1.0],
        [-t22 / cy, t12 / cy, 0.0],
        [(t21 * t33 - t31 * t23) / cr2, (t31 * t13 - t11 * t33) / cr2, 0.0],
    ])


def measurement_matrix(C_b_n, attitude: str = "euler") -> np.ndarray:
    """H (5x12) of Eq. 17: rows dVE, dVN map the velocity errors, the attitude rows map phi
    through ``attitude_jacobian(C_b_n, attitude)``."""
    H = np.zeros((N_MEAS, N_STATES))
    H[0, 2] = 1.0
    H[1, 3] = 1.0
    H[2:5, 4:7] = attitude_jacobian(C_b_n, attitude)
    return H


def velocity_residual(v_slave_enu, v_master_enu) -> np.ndarray:
    """[dVE, dVN] (m/s), slave minus master."""
    return (np.asarray(v_slave_enu, dtype=float) - np.asarray(v_master_enu, dtype=float))[:2]


def measurement(C_slave, v_slave_enu, C_master, v_master_enu, attitude: str = "euler"):
    """Measurement vector z (5,) and its matrix H (5x12), with H1 evaluated at the master
    (reference) attitude, so that z ~= H x for the slave's errors x."""
    z = np.empty(N_MEAS)
    z[0:2] = velocity_residual(v_slave_enu, v_master_enu)
    z[2:5] = attitude_residual(C_slave, C_master, attitude)
    return z, measurement_matrix(C_master, attitude)


def discretise(F, G, Qc, T: float, method: str = "taylor"):
    """Discrete transition Phi and process-noise covariance Qd over a step T (s).

    ``Qc`` (6x6) is the continuous white-noise power spectral density of W (units^2 / Hz).
    ``method="taylor"``: Phi = I + F T + (F T)^2 / 2 and the trapezoid rule
    Qd = (Phi G Qc G^T Phi^T + G Qc G^T) T / 2, both with O(T^3) error, and Qd stays positive
    semidefinite (compiled: :func:`.kernels.taylor`).  ``method="vanloan"``: exact for constant
    F, G over the step (Van Loan 1978).
    """
    F = np.asarray(F, dtype=float)
    G = np.asarray(G, dtype=float)
    if method == "taylor":
        return kernels.taylor(np.ascontiguousarray(F), np.ascontiguousarray(G),
                              np.ascontiguousarray(Qc, dtype=float), float(T))
    if method == "vanloan":
        n = F.shape[0]
        GQG = G @ np.asarray(Qc, dtype=float) @ G.T
        M = np.zeros((2 * n, 2 * n))
        M[:n, :n] = -F
        M[:n, n:] = GQG
        M[n:, n:] = F.T
        from scipy.linalg import expm   # here: the default method needs no scipy.linalg

        E = expm(M * T)
        Phi = E[n:, n:].T
        Qd = Phi @ E[:n, n:]
    else:
        raise ValueError(f"method must be 'taylor' or 'vanloan', got {method!r}")
    return Phi, 0.5 * (Qd + Qd.T)


def compose(steps):
    """Combine consecutive discrete steps [(Phi_1, Qd_1), (Phi_2, Qd_2), ...] (in time order)
    into one: Phi = Phi_k ... Phi_1, Qd = Phi_k Qd_{k-1:1} Phi_k^T + Qd_k recursively."""
    it = iter(steps)
    Phi, Qd = next(it)
    Phi, Qd = np.array(Phi, dtype=float), np.array(Qd, dtype=float)
    for Phi_k, Qd_k in it:
        Phi = Phi_k @ Phi
        Qd = Phi_k @ Qd @ Phi_k.T + Qd_k
    return Phi, Qd
