"""Strapdown inertial navigation in the local-level ENU frame, RFU body (MODEL.md Eqs. 2, 3, 7).

``nav_rates`` is the continuous-time nonlinear navigation model (the reference the error model
is differentiated against).
"""
from __future__ import annotations

import math

import numpy as np

from transfer_alignment.nav import earth
from transfer_alignment.nav.attitude import skew


def nav_rates(C_b_n, v_enu, lat: float, h: float, gyro_rad_s, accel_m_s2):
    """Time derivatives of the navigation state.

    ``C_b_n`` (3x3, RFU body -> ENU), ``v_enu`` (m/s), ``lat`` (rad), ``h`` (m), body angular
    rate ``gyro_rad_s`` (omega_ib^b, rad/s, RFU) and specific force ``accel_m_s2`` (m/s^2, RFU).
    Returns ``(C_dot, v_dot_enu, lat_dot, lon_dot, h_dot)`` with

        C_dot = C [omega_ib^b x] - [omega_in^n x] C
        v_dot = C f^b - (2 omega_ie^n + omega_en^n) x v + [0, 0, -g(lat, h)]
        lat_dot = V_N / (R_M + h),  lon_dot = V_E / ((R_N + h) cos lat),  h_dot = V_U.
    """
    C = np.asarray(C_b_n, dtype=float)
    v = np.asarray(v_enu, dtype=float)
    w_ie = earth.earth_rate_enu(lat)
    w_en = earth.transport_rate_enu(lat, h, v)
    C_dot = C @ skew(np.asarray(gyro_rad_s, dtype=float)) - skew(w_ie + w_en) @ C
    v_dot = (C @ np.asarray(accel_m_s2, dtype=float) - np.cross(2.0 * w_ie + w_en, v)
             + np.array([0.0, 0.0, -earth.gravity(lat, h)]))
    r_m, r_n = earth.radii(lat)
    return (C_dot, v_dot, float(v[1] / (r_m + h)), float(v[0] / ((r_n + h) * math.cos(lat))),
            float(v[2]))
