"""The full navigation error core of ``model`` full15 / full21: attitude, 3-axis velocity, gyro
drift and 3-axis accelerometer bias, no position states; F, G, H (MODEL.md Eqs. 1, 6, 17 with
the vertical channel kept).

Frames and conventions as in ``error_model``: ENU nav, RFU body, ``C_b_n`` body -> nav, the
slave's computed attitude ``C_b_n' = (I - [phi x]) C_b_n``, velocity ``v' = v + dV``, sensed
specific force ``f_b + nabla`` and rate ``omega_ib^b + eps``.

State: ``[phiE, phiN, phiU, dVE, dVN, dVU, egx, egy, egz, bax, bay, baz]`` in rad (x3), m/s (x3),
rad/s (gyro drift, body x/y/z), m/s^2 (accelerometer bias, body x/y/z).

No position states: velocity plus attitude matching does not observe the position error (its
only effects, through the transport rate, Earth rate and gravity, are O(dL / R) against the
velocity error's O(dV / R)). While aligning the slave's position follows the master's slave
point (lever arm included) at every update, so its error stays at the master's and the terms
that would couple it in are zero; during free-inertial navigation the horizontal position
integrates the corrected velocity and the height is held (``nav.strapdown``'s ``"hold"``).

System matrix (the Jacobian of ``nav.strapdown.nav_rates`` at the true state, latitude and
height exact):

    phi_dot = -omega_in^n x phi + A dV - C eps
    dV_dot  = f^n x phi - (2 omega_ie^n + omega_en^n) x dV + V x (A dV) + C nabla

with ``A = d omega_en^n / dV`` (rows ``[0, -1/(R_M+h), 0]``, ``[1/(R_N+h), 0, 0]``,
``[tan L/(R_N+h), 0, 0]``). Measurement: ``[V_s - V_ref (3, ENU), attitude residual (3)]``.
"""
from __future__ import annotations

import numpy as np

from . import error_model as em
from . import kernels

STATE_NAMES = ("phiE", "phiN", "phiU", "dVE", "dVN", "dVU", "egx", "egy", "egz",
               "bax", "bay", "baz")
UNITS = ("arcmin",) * 3 + ("m/s",) * 3 + ("deg/h",) * 3 + ("mg",) * 3
N_STATES = 12
N_MEAS = 6
#: Measurement names with ``attitude="euler"`` and ``"dcm"`` (slave minus master).
MEAS_NAMES = ("dVE", "dVN", "dVU", "dyaw", "dpitch", "droll")
MEAS_NAMES_DCM = ("dVE", "dVN", "dVU", "phiE", "phiN", "phiU")
ATTITUDE, VELOCITY, GYRO, ACCEL = slice(0, 3), slice(3, 6), slice(6, 9), slice(9, 12)


def system_matrix(lat: float, h: float, v_enu, f_enu, C_b_n) -> np.ndarray:
    """F (12x12) at ``lat`` (rad), ``h`` (m), ``v_enu`` (m/s), specific force ``f_enu`` (m/s^2,
    nav axes) and attitude ``C_b_n`` (RFU body -> ENU); the equations of the module docstring
    (compiled: :func:`.kernels.full_system_matrix`)."""
    return kernels.full_system_matrix(float(lat), float(h), *kernels.floats3(v_enu),
                                      *kernels.floats3(f_enu),
                                      np.ascontiguousarray(C_b_n, dtype=float))


def noise_input_matrix(C_b_n) -> np.ndarray:
    """G (12x6) for W = [w_a (m/s^2, body RFU), w_g (rad/s, body RFU)]: ``C w_a`` into dV,
    ``-C w_g`` into phi (the signs of the bias columns of F)."""
    C = np.asarray(C_b_n, dtype=float)
    G = np.zeros((N_STATES, em.N_NOISE))
    G[VELOCITY, 0:3] = C
    G[ATTITUDE, 3:6] = -C
    return G


def measurement(C_slave, v_slave_enu, C_ref, v_ref_enu, attitude: str = "euler"):
    """z (6,) = [V_s - V_ref (m/s, ENU), ``error_model.attitude_residual`` (rad)] and H (6x12)
    with the attitude Jacobian at the reference ``C_ref`` (RFU -> ENU), so that z ~= H x."""
    z = np.empty(N_MEAS)
    z[0:3] = np.asarray(v_slave_enu, dtype=float) - np.asarray(v_ref_enu, dtype=float)
    z[3:6] = em.attitude_residual(C_slave, C_ref, attitude)
    return z, measurement_matrix(C_ref, attitude)


def measurement_matrix(C_ref, attitude: str = "euler") -> np.ndarray:
    """H (6x12) of :func:`measurement`: the velocity rows map dV, the attitude rows map phi
    through ``error_model.attitude_jacobian(C_ref, attitude)``."""
    H = np.zeros((N_MEAS, N_STATES))
    H[0:3, VELOCITY] = np.eye(3)
    H[3:6, ATTITUDE] = em.attitude_jacobian(C_ref, attitude)
    return H
