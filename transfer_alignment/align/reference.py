"""The master as the reference of the slave: the configured mounting as a rotation and the
slave IMU's velocity and position over the lever arm (align/loop.py matches the slave to
these)."""
from __future__ import annotations

import math

import numpy as np

from transfer_alignment.nav import attitude, earth

from .sync import MasterAt
from .units import DEG


def mounting_dcm_flu(mounting_rpy_deg) -> np.ndarray:
    """C from slave body to master body (FLU) of a ``mounting_rpy_deg`` (roll, pitch, yaw, deg,
    applied yaw first about the master's z, then y, then x)."""
    r, pch, y = (np.asarray(mounting_rpy_deg, dtype=float) * DEG).tolist()
    return attitude.dcm_from_zyx(y, pch, r)


def slave_point(m: MasterAt, C_m_flu: np.ndarray, gyro_m_flu: np.ndarray,
                lever_arm_m: np.ndarray):
    """Velocity (ENU) and geodetic position of the slave IMU from the master's, lever arm r
    (master FLU, m) and master body rate w (FLU, rad/s): v_s = v_m + C_m (w x r),
    p_s = p_m + C_m r."""
    r = lever_arm_m
    if not r.any():
        return np.asarray(m.v_enu, float), m.lat, m.lon, m.h
    w = gyro_m_flu
    w_x_r = np.array([w[1] * r[2] - w[2] * r[1], w[2] * r[0] - w[0] * r[2],
                      w[0] * r[1] - w[1] * r[0]])
    v = np.asarray(m.v_enu, float) + C_m_flu @ w_x_r
    d_enu = C_m_flu @ r
    r_m, r_n = earth.radii(m.lat)
    lat = m.lat + d_enu[1] / (r_m + m.h)
    lon = m.lon + d_enu[0] / ((r_n + m.h) * math.cos(m.lat))
    return v, lat, lon, m.h + d_enu[2]
