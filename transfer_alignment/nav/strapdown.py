"""Strapdown inertial navigation in the local-level ENU frame, RFU body (MODEL.md Eqs. 2, 3, 7).

``nav_rates`` is the continuous-time nonlinear navigation model (the reference the error model
is differentiated against); ``Strapdown`` is its discrete, per-sample mechanization in plain
Python floats.
"""
from __future__ import annotations

import copy
import math
from typing import NamedTuple

import numpy as np

from transfer_alignment.nav import earth
from transfer_alignment.nav.attitude import dcm_from_quat, euler_from_dcm, quat_from_dcm, skew
from transfer_alignment.nav.earth import OMEGA_IE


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


class Trajectory(NamedTuple):
    """Navigation states after each IMU sample: ``t`` (N,) s, ``q_xyzw`` (N, 4) body RFU -> ENU,
    ``v_enu`` (N, 3) m/s, ``lat``, ``lon`` (N,) rad, ``h`` (N,) m."""

    t: np.ndarray
    q_xyzw: np.ndarray
    v_enu: np.ndarray
    lat: np.ndarray
    lon: np.ndarray
    h: np.ndarray


def _quat_mul(a, b):
    """Hamilton product a * b of scalar-last quaternions given as 4-tuples."""
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return (aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz)


def _quat_from_rotvec(x: float, y: float, z: float):
    """Scalar-last quaternion of the rotation vector (x, y, z) rad."""
    a = math.sqrt(x * x + y * y + z * z)
    if a < 1e-8:
        s, c = 0.5, 1.0
    else:
        s, c = math.sin(0.5 * a) / a, math.cos(0.5 * a)
    return (s * x, s * y, s * z, c)


def _normalised(q):
    """Unit quaternion of a 4-tuple."""
    x, y, z, w = q
    k = 1.0 / math.sqrt(x * x + y * y + z * z + w * w)
    return (x * k, y * k, z * k, w * k)


class Strapdown:
    """Strapdown mechanization: attitude quaternion (xyzw, RFU body -> ENU), ``v_enu`` (m/s),
    ``lat``, ``lon`` (rad), ``h`` (m) at time ``t`` (s), WGS-84.

    ``step`` takes one IMU rate sample (the average over ``(t_prev, t]``) and integrates the
    ``nav_rates`` equations over the actual interval:

    - attitude ``C <- expm(-[zeta x]) C expm([phi x])`` with the body rotation vector
      ``phi = dtheta_k + c (dtheta_{k-1} x dtheta_k)`` and ``zeta = omega_in^n T``;
    - specific-force increment ``dv_k + 0.5 dtheta_k x dv_k + 1/6 dtheta_k x (dtheta_k x dv_k)
      + c (dtheta_{k-1} x dv_k + dv_{k-1} x dtheta_k)`` rotated to nav with ``C_{k-1}`` and
      ``(I - 0.5 [zeta x])``. The 1/6 term is the second order of the rotation compensation
      (exact for constant rates); without it a constant turn or a tilt wobble rectifies
      ``T^2/6 w x (w x f)`` into the velocity (4e-6 m/s^2 vertically for a 2 deg, 1.5 Hz
      wobble at 200 Hz). Its nav-frame counterpart (|zeta| ~ 1e-6) is negligible;
    - ``omega_in^n``, gravity and Coriolis at the mid-interval state, extrapolated with the
      previous step's acceleration; position with the trapezoidal velocity.

    The coning/sculling coefficient ``c`` is the one-previous-sample coefficient generalised to
    unequal intervals: with rates linear in time across the two samples, the exact corrections
    are ``T^3 / (6 (T + T_prev))`` times the cross products of the two *rate* samples, which is
    ``1/12`` on the increments when ``T == T_prev``. The first sample after construction or
    ``reset`` has no predecessor and gets none.

    ``vertical="hold"``: h and V_U are not integrated and keep the values last set (constructor,
    ``reset``, ``set_velocity``, ``set_position``, ``set_vertical``); ``"free"`` integrates them
    (the unstable vertical channel).
    """

    __slots__ = ("_t", "_q", "_v", "_lat", "_lon", "_h", "_free", "_w_prev", "_f_prev",
                 "_dt_prev", "_a_prev", "_rm_h")

    def __init__(self, t: float, C_b_n, v_enu, lat: float, lon: float, h: float,
                 vertical: str = "hold"):
        if vertical not in ("hold", "free"):
            raise ValueError(f"vertical must be 'hold' or 'free', not {vertical!r}")
        self._free = vertical == "free"
        self.reset(t, C_b_n, v_enu, lat, lon, h)

    def reset(self, t: float, C_b_n, v_enu, lat: float, lon: float, h: float) -> None:
        """Re-initialise the state (time s, C_b_n RFU -> ENU, v_enu m/s, lat/lon rad, h m) and
        forget the previous IMU sample."""
        self._t = float(t)
        self._q = tuple(float(c) for c in quat_from_dcm(C_b_n))
        self._v = tuple(float(c) for c in v_enu)
        self._lat, self._lon, self._h = float(lat), float(lon), float(h)
        self._w_prev = self._f_prev = None
        self._dt_prev = 0.0
        self._a_prev = (0.0, 0.0, 0.0)
        self._rm_h = earth.radii(self._lat)[0] + self._h

    def copy(self) -> "Strapdown":
        """Independent snapshot (state and previous-sample memory)."""
        return copy.copy(self)

    # --- state --------------------------------------------------------------------------------
    @property
    def t(self) -> float:
        """Time of the state, s."""
        return self._t

    @property
    def q(self) -> np.ndarray:
        """Attitude quaternion [x, y, z, w], RFU body -> ENU."""
        return np.array(self._q)

    @property
    def C_b_n(self) -> np.ndarray:
        """Attitude DCM, RFU body -> ENU."""
        return dcm_from_quat(self._q)

    @property
    def euler(self) -> np.ndarray:
        """[pitch, roll, yaw] rad (attitude.py convention)."""
        return euler_from_dcm(self.C_b_n)

    @property
    def v_enu(self) -> np.ndarray:
        """Velocity [V_E, V_N, V_U], m/s."""
        return np.array(self._v)

    @property
    def lat(self) -> float:
        """Geodetic latitude, rad."""
        return self._lat

    @property
    def lon(self) -> float:
        """Longitude, rad."""
        return self._lon

    @property
    def h(self) -> float:
        """Height above the ellipsoid, m."""
        return self._h

    # --- corrections --------------------------------------------------------------------------
    def correct_attitude(self, phi_enu) -> None:
        """Remove a misalignment phi (ENU, rad): C_b_n <- expm([phi x]) C_b_n."""
        self._q = _normalised(_quat_mul(_quat_from_rotvec(*(float(c) for c in phi_enu)),
                                        self._q))

    def set_velocity(self, v_enu) -> None:
        """Set [V_E, V_N, V_U], m/s."""
        self._v = tuple(float(c) for c in v_enu)

    def set_position(self, lat: float, lon: float, h: float) -> None:
        """Set latitude, longitude (rad) and height (m)."""
        self._lat, self._lon, self._h = float(lat), float(lon), float(h)
        self._rm_h = earth.radii(self._lat)[0] + self._h

    @property
    def vertical(self) -> str:
        """The vertical channel: ``"hold"`` or ``"free"`` (class docstring); settable."""
        return "free" if self._free else "hold"

    @vertical.setter
    def vertical(self, mode: str) -> None:
        if mode not in ("hold", "free"):
            raise ValueError(f"vertical must be 'hold' or 'free', not {mode!r}")
        self._free = mode == "free"

    def set_vertical(self, h: float, v_up: float) -> None:
        """Set height (m) and vertical velocity (m/s), the held values in ``"hold"`` mode."""
        self._h = float(h)
        self._v = (self._v[0], self._v[1], float(v_up))
        self._rm_h = earth.radii(self._lat)[0] + self._h

    # --- integration --------------------------------------------------------------------------
    def step(self, t: float, gyro_rad_s, accel_m_s2) -> None:
        """Advance to ``t`` (s) with the RFU rate sample ``gyro_rad_s`` (rad/s) and specific force
        ``accel_m_s2`` (m/s^2), both averages over (t_prev, t]. Raises ValueError if t <= t_prev."""
        T = t - self._t
        if not T > 0.0:
            raise ValueError(f"IMU sample at t={t!r} does not follow the state time {self._t!r}")
        wx, wy, wz = gyro_rad_s
        fx, fy, fz = accel_m_s2
        T2 = T * T
        # Body rotation vector and specific-force increment with coning/sculling.
        px, py, pz = wx * T, wy * T, wz * T
        cx, cy, cz = wy * fz - wz * fy, wz * fx - wx * fz, wx * fy - wy * fx
        hT2, sT3 = 0.5 * T2, T2 * T / 6.0
        ux = fx * T + hT2 * cx + sT3 * (wy * cz - wz * cy)
        uy = fy * T + hT2 * cy + sT3 * (wz * cx - wx * cz)
        uz = fz * T + hT2 * cz + sT3 * (wx * cy - wy * cx)
        if self._w_prev is not None:
            ax, ay, az = self._w_prev
            bx, by, bz = self._f_prev
            c = T2 * T / (6.0 * (T + self._dt_prev))
            px += c * (ay * wz - az * wy)
            py += c * (az * wx - ax * wz)
            pz += c * (ax * wy - ay * wx)
            ux += c * (ay * fz - az * fy + by * wz - bz * wy)
            uy += c * (az * fx - ax * fz + bz * wx - bx * wz)
            uz += c * (ax * fy - ay * fx + bx * wy - by * wx)
        self._w_prev = (wx, wy, wz)
        self._f_prev = (fx, fy, fz)
        self._dt_prev = T

        # Mid-interval state, extrapolated with the previous acceleration.
        ve, vn, vu = self._v
        lat, h = self._lat, self._h
        free = self._free
        hT = 0.5 * T
        ae, an, au = self._a_prev
        vem, vnm = ve + ae * hT, vn + an * hT
        latm = lat + vnm * hT / self._rm_h
        if free:
            vum = vu + au * hT
            hm = h + vum * hT
        else:
            vum, hm = vu, h
        r_m, r_n = earth.radii(latm)
        rmh, rnh = r_m + hm, r_n + hm
        sl, cl = math.sin(latm), math.cos(latm)
        g = earth.gravity(latm, hm)
        wie_n, wie_u = OMEGA_IE * cl, OMEGA_IE * sl
        wen_e, wen_n, wen_u = -vnm / rmh, vem / rnh, vem * sl / (cl * rnh)
        # omega_in^n T (nav-frame rotation) and 2 omega_ie + omega_en (Coriolis).
        ze, zn, zu = wen_e * T, (wie_n + wen_n) * T, (wie_u + wen_u) * T
        ce, cn, cu = wen_e, 2.0 * wie_n + wen_n, 2.0 * wie_u + wen_u

        # Specific-force increment to nav: C_{k-1} u, then (I - 0.5 [zeta x]).
        qx, qy, qz, qw = self._q
        tx = 2.0 * (qy * uz - qz * uy)
        ty = 2.0 * (qz * ux - qx * uz)
        tz = 2.0 * (qx * uy - qy * ux)
        de = ux + qw * tx + qy * tz - qz * ty
        dn = uy + qw * ty + qz * tx - qx * tz
        du = uz + qw * tz + qx * ty - qy * tx
        de, dn, du = (de - 0.5 * (zn * du - zu * dn), dn - 0.5 * (zu * de - ze * du),
                      du - 0.5 * (ze * dn - zn * de))
        # Add gravity and Coriolis at mid-interval.
        de += -(cn * vum - cu * vnm) * T
        dn += -(cu * vem - ce * vum) * T
        du += (-(ce * vnm - cn * vem) - g) * T
        ve1, vn1 = ve + de, vn + dn
        lat1 = lat + hT * (vn + vn1) / rmh
        self._lon += hT * (ve + ve1) / (rnh * cl)
        if free:
            vu1 = vu + du
            self._h = h + hT * (vu + vu1)
            self._a_prev = (de / T, dn / T, du / T)
        else:
            vu1 = vu
            self._a_prev = (de / T, dn / T, 0.0)
        self._v = (ve1, vn1, vu1)
        self._lat = lat1
        self._rm_h = rmh

        # Attitude: q <- q(-zeta) * q * q(phi).
        q = _quat_mul(self._q, _quat_from_rotvec(px, py, pz))
        n2 = ze * ze + zn * zn + zu * zu
        s = -0.5 + n2 / 48.0
        q = _quat_mul((s * ze, s * zn, s * zu, 1.0 - n2 / 8.0), q)
        self._q = _normalised(q)
        self._t = t

    def run(self, t, gyro_rad_s, accel_m_s2) -> Trajectory:
        """Step through samples ``t`` (N,) s, ``gyro_rad_s`` (N, 3), ``accel_m_s2`` (N, 3), RFU;
        returns the state after each sample."""
        ts = np.asarray(t, dtype=float).tolist()
        ws = np.asarray(gyro_rad_s, dtype=float).tolist()
        fs = np.asarray(accel_m_s2, dtype=float).tolist()
        out_q, out_v, out_p = [], [], []
        step = self.step
        for tk, wk, fk in zip(ts, ws, fs):
            step(tk, wk, fk)
            out_q.append(self._q)
            out_v.append(self._v)
            out_p.append((self._lat, self._lon, self._h))
        p = np.array(out_p).reshape(-1, 3)
        return Trajectory(np.array(ts), np.array(out_q).reshape(-1, 4),
                          np.array(out_v).reshape(-1, 3), p[:, 0], p[:, 1], p[:, 2])
