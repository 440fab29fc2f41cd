"""Strapdown inertial navigation in the local-level ENU frame, RFU body (MODEL.md Eqs. 2, 3, 7).

``nav_rates`` is the continuous-time nonlinear navigation model (the reference the error model
is differentiated against); ``Strapdown`` is its discrete, per-sample mechanization, compiled
with numba: the state lives in one float64 array that the kernels ``_step`` (one sample, about
1 us from Python) and ``_run`` (a whole batch of samples in one call) update in place.

The kernels are compiled at import for their fixed signatures and cached on disk
(``cache=True``): in ``__pycache__/`` beside this file (or, where that is not writable, numba's
user-wide cache directory; ``NUMBA_CACHE_DIR`` overrides both).  numba keys a cached kernel on
its own source file only: after editing ``earth.py`` (whose ``radii`` and ``gravity`` the
kernels compile in), delete the ``*.nbi`` / ``*.nbc`` files of ``nav/__pycache__``.
"""
from __future__ import annotations

import math
from typing import NamedTuple

import numba
import numpy as np
from numba import types as nt

from transfer_alignment.jit import kernel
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


_jit = numba.njit(cache=True)
#: Radii and gravity of earth.py compiled into the kernels (the same source, not a copy).
_radii = _jit(earth.radii)
_gravity = _jit(earth.gravity)


@_jit
def _quat_mul(a, b):
    """Hamilton product a * b of scalar-last quaternions given as 4-tuples."""
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return (aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz)


@_jit
def _quat_from_rotvec(x: float, y: float, z: float):
    """Scalar-last quaternion of the rotation vector (x, y, z) rad."""
    a = math.sqrt(x * x + y * y + z * z)
    if a < 1e-8:
        s, c = 0.5, 1.0
    else:
        s, c = math.sin(0.5 * a) / a, math.cos(0.5 * a)
    return (s * x, s * y, s * z, c)


@_jit
def _normalised(q):
    """Unit quaternion of a 4-tuple."""
    x, y, z, w = q
    k = 1.0 / math.sqrt(x * x + y * y + z * z + w * w)
    return (x * k, y * k, z * k, w * k)



# Layout of the state array: time, attitude quaternion (xyzw, RFU body -> ENU), velocity ENU,
# lat, lon, h, R_M + h, the previous sample (rate, specific force, interval), the previous
# step's nav-frame acceleration, whether there is a previous sample, the vertical mode.
_T, _Q, _V, _LAT, _LON, _H, _RMH = 0, 1, 5, 8, 9, 10, 11
_W_PREV, _F_PREV, _DT_PREV, _A_PREV, _HAS_PREV, _FREE = 12, 15, 18, 19, 22, 23
_N_STATE = 24

_STATE = nt.float64[::1]
_F8 = nt.float64


@kernel((_STATE, _F8, _F8, _F8, _F8, _F8, _F8, _F8))
def _step(s, t, wx, wy, wz, fx, fy, fz):
    """One sample of ``Strapdown.step`` on the state array ``s`` (layout above), in place;
    False (and ``s`` untouched) when ``t`` does not follow the state time."""
    T = t - s[_T]
    if not T > 0.0:
        return False
    T2 = T * T
    # Body rotation vector and specific-force increment with coning/sculling.
    px, py, pz = wx * T, wy * T, wz * T
    cx, cy, cz = wy * fz - wz * fy, wz * fx - wx * fz, wx * fy - wy * fx
    hT2, sT3 = 0.5 * T2, T2 * T / 6.0
    ux = fx * T + hT2 * cx + sT3 * (wy * cz - wz * cy)
    uy = fy * T + hT2 * cy + sT3 * (wz * cx - wx * cz)
    uz = fz * T + hT2 * cz + sT3 * (wx * cy - wy * cx)
    if s[_HAS_PREV] != 0.0:
        ax, ay, az = s[_W_PREV], s[_W_PREV + 1], s[_W_PREV + 2]
        bx, by, bz = s[_F_PREV], s[_F_PREV + 1], s[_F_PREV + 2]
        c = T2 * T / (6.0 * (T + s[_DT_PREV]))
        px += c * (ay * wz - az * wy)
        py += c * (az * wx - ax * wz)
        pz += c * (ax * wy - ay * wx)
        ux += c * (ay * fz - az * fy + by * wz - bz * wy)
        uy += c * (az * fx - ax * fz + bz * wx - bx * wz)
        uz += c * (ax * fy - ay * fx + bx * wy - by * wx)
    s[_W_PREV], s[_W_PREV + 1], s[_W_PREV + 2] = wx, wy, wz
    s[_F_PREV], s[_F_PREV + 1], s[_F_PREV + 2] = fx, fy, fz
    s[_DT_PREV] = T
    s[_HAS_PREV] = 1.0

    # Mid-interval state, extrapolated with the previous acceleration.
    ve, vn, vu = s[_V], s[_V + 1], s[_V + 2]
    lat, h = s[_LAT], s[_H]
    free = s[_FREE] != 0.0
    hT = 0.5 * T
    ae, an, au = s[_A_PREV], s[_A_PREV + 1], s[_A_PREV + 2]
    vem, vnm = ve + ae * hT, vn + an * hT
    latm = lat + vnm * hT / s[_RMH]
    if free:
        vum = vu + au * hT
        hm = h + vum * hT
    else:
        vum, hm = vu, h
    r_m, r_n = _radii(latm)
    rmh, rnh = r_m + hm, r_n + hm
    sl, cl = math.sin(latm), math.cos(latm)
    g = _gravity(latm, hm)
    wie_n, wie_u = OMEGA_IE * cl, OMEGA_IE * sl
    wen_e, wen_n, wen_u = -vnm / rmh, vem / rnh, vem * sl / (cl * rnh)
    # omega_in^n T (nav-frame rotation) and 2 omega_ie + omega_en (Coriolis).
    ze, zn, zu = wen_e * T, (wie_n + wen_n) * T, (wie_u + wen_u) * T
    ce, cn, cu = wen_e, 2.0 * wie_n + wen_n, 2.0 * wie_u + wen_u

    # Specific-force increment to nav: C_{k-1} u, then (I - 0.5 [zeta x]).
    qx, qy, qz, qw = s[_Q], s[_Q + 1], s[_Q + 2], s[_Q + 3]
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
    s[_LAT] = lat + hT * (vn + vn1) / rmh
    s[_LON] += hT * (ve + ve1) / (rnh * cl)
    if free:
        vu1 = vu + du
        s[_H] = h + hT * (vu + vu1)
        s[_A_PREV], s[_A_PREV + 1], s[_A_PREV + 2] = de / T, dn / T, du / T
    else:
        vu1 = vu
        s[_A_PREV], s[_A_PREV + 1], s[_A_PREV + 2] = de / T, dn / T, 0.0
    s[_V], s[_V + 1], s[_V + 2] = ve1, vn1, vu1
    s[_RMH] = rmh

    # Attitude: q <- q(-zeta) * q * q(phi).
    q = _quat_mul((qx, qy, qz, qw), _quat_from_rotvec(px, py, pz))
    n2 = ze * ze + zn * zn + zu * zu
    c2 = -0.5 + n2 / 48.0
    q = _normalised(_quat_mul((c2 * ze, c2 * zn, c2 * zu, 1.0 - n2 / 8.0), q))
    s[_Q], s[_Q + 1], s[_Q + 2], s[_Q + 3] = q
    s[_T] = t
    return True


@kernel((_STATE, nt.float64[::1], nt.float64[:, ::1], nt.float64[:, ::1],
         nt.float64[:, ::1], nt.float64[:, ::1], nt.float64[:, ::1]))
def _run(s, t, w, f, q_out, v_out, p_out):
    """``_step`` through the samples ``t`` (N,), ``w``, ``f`` (N, 3); the state after each in
    ``q_out`` (N, 4), ``v_out`` (N, 3), ``p_out`` (N, 3: lat, lon, h).  Returns the index of
    the first sample that does not follow the state time, -1 if none (the samples before it
    are done)."""
    for k in range(t.shape[0]):
        if not _step(s, t[k], w[k, 0], w[k, 1], w[k, 2], f[k, 0], f[k, 1], f[k, 2]):
            return k
        for i in range(4):      # element by element: a slice copy compiles 10x slower
            q_out[k, i] = s[_Q + i]
        for i in range(3):
            v_out[k, i] = s[_V + i]
            p_out[k, i] = s[_LAT + i]
    return -1


#: Layout of ``feed``'s work array: rate and specific-force compensation (RFU), the running
#: sum of the compensated specific force, the latest compensated rate.
_GC, _AC, _ASUM, _WLAST = 0, 3, 6, 9


@kernel((_STATE, nt.float64[:, ::1], nt.float64[::1], nt.float64[:, ::1],
         nt.float64[:, ::1]))
def _feed(s, rows, work, q_out, v_out):
    """``_step`` through ``rows`` (N, 7: t, rate FLU, specific force FLU), each sample taken to
    RFU, (x, y, z)_rfu = (-y, x, z)_flu, minus the compensation in ``work`` (layout above),
    whose sum and latest rate it updates; the attitude and velocity after each sample in
    ``q_out`` (N, 4) and ``v_out`` (N, 3) unless they have no rows.  Returns the index of the
    first sample that does not follow the state time, -1 if none (the samples before it are
    done)."""
    g0, g1, g2 = work[_GC], work[_GC + 1], work[_GC + 2]
    a0, a1, a2 = work[_AC], work[_AC + 1], work[_AC + 2]
    keep = q_out.shape[0] > 0
    for k in range(rows.shape[0]):
        wx, wy, wz = -rows[k, 2] - g0, rows[k, 1] - g1, rows[k, 3] - g2
        fx, fy, fz = -rows[k, 5] - a0, rows[k, 4] - a1, rows[k, 6] - a2
        if not _step(s, rows[k, 0], wx, wy, wz, fx, fy, fz):
            return k
        work[_ASUM] += fx
        work[_ASUM + 1] += fy
        work[_ASUM + 2] += fz
        work[_WLAST], work[_WLAST + 1], work[_WLAST + 2] = wx, wy, wz
        if keep:
            for i in range(4):
                q_out[k, i] = s[_Q + i]
            for i in range(3):
                v_out[k, i] = s[_V + i]
    return -1


#: ``_feed``'s outputs when not wanted.
_NO_NAV = (np.empty((0, 4)), np.empty((0, 3)))


@kernel((_STATE, _F8, _F8, _F8))
def _correct_attitude(s, x, y, z):
    """q <- q(phi) * q for the ENU rotation vector phi = (x, y, z) rad, in place."""
    q = _normalised(_quat_mul(_quat_from_rotvec(x, y, z),
                              (s[_Q], s[_Q + 1], s[_Q + 2], s[_Q + 3])))
    s[_Q], s[_Q + 1], s[_Q + 2], s[_Q + 3] = q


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

    ``run`` integrates a whole batch of samples in one compiled call (about 0.3 us a sample
    against about 1 us for ``step`` from Python): use it wherever the samples are known ahead.
    """

    __slots__ = ("_s",)

    def __init__(self, t: float, C_b_n, v_enu, lat: float, lon: float, h: float,
                 vertical: str = "hold"):
        if vertical not in ("hold", "free"):
            raise ValueError(f"vertical must be 'hold' or 'free', not {vertical!r}")
        self._s = np.zeros(_N_STATE)
        self._s[_FREE] = 1.0 if vertical == "free" else 0.0
        self.reset(t, C_b_n, v_enu, lat, lon, h)

    def reset(self, t: float, C_b_n, v_enu, lat: float, lon: float, h: float) -> None:
        """Re-initialise the state (time s, C_b_n RFU -> ENU, v_enu m/s, lat/lon rad, h m) and
        forget the previous IMU sample."""
        s = self._s
        s[:_FREE] = 0.0
        s[_T] = float(t)
        s[_Q:_Q + 4] = quat_from_dcm(C_b_n)
        s[_V:_V + 3] = [float(c) for c in v_enu]
        s[_LAT], s[_LON], s[_H] = float(lat), float(lon), float(h)
        s[_RMH] = earth.radii(s[_LAT])[0] + s[_H]

    def copy(self) -> "Strapdown":
        """Independent snapshot (state and previous-sample memory)."""
        other = Strapdown.__new__(Strapdown)
        other._s = self._s.copy()
        return other

    # --- state --------------------------------------------------------------------------------
    @property
    def t(self) -> float:
        """Time of the state, s."""
        return float(self._s[_T])

    @property
    def q(self) -> np.ndarray:
        """Attitude quaternion [x, y, z, w], RFU body -> ENU."""
        return self._s[_Q:_Q + 4].copy()

    @property
    def C_b_n(self) -> np.ndarray:
        """Attitude DCM, RFU body -> ENU."""
        return dcm_from_quat(self._s[_Q:_Q + 4].tolist())

    @property
    def euler(self) -> np.ndarray:
        """[pitch, roll, yaw] rad (attitude.py convention)."""
        return euler_from_dcm(self.C_b_n)

    @property
    def v_enu(self) -> np.ndarray:
        """Velocity [V_E, V_N, V_U], m/s."""
        return self._s[_V:_V + 3].copy()

    @property
    def lat(self) -> float:
        """Geodetic latitude, rad."""
        return float(self._s[_LAT])

    @property
    def lon(self) -> float:
        """Longitude, rad."""
        return float(self._s[_LON])

    @property
    def h(self) -> float:
        """Height above the ellipsoid, m."""
        return float(self._s[_H])

    # --- corrections --------------------------------------------------------------------------
    def correct_attitude(self, phi_enu) -> None:
        """Remove a misalignment phi (ENU, rad): C_b_n <- expm([phi x]) C_b_n."""
        x, y, z = (float(c) for c in phi_enu)
        _correct_attitude(self._s, x, y, z)

    def set_velocity(self, v_enu) -> None:
        """Set [V_E, V_N, V_U], m/s."""
        self._s[_V:_V + 3] = [float(c) for c in v_enu]

    def set_position(self, lat: float, lon: float, h: float) -> None:
        """Set latitude, longitude (rad) and height (m)."""
        s = self._s
        s[_LAT], s[_LON], s[_H] = float(lat), float(lon), float(h)
        s[_RMH] = earth.radii(s[_LAT])[0] + s[_H]

    @property
    def vertical(self) -> str:
        """The vertical channel: ``"hold"`` or ``"free"`` (class docstring); settable."""
        return "free" if self._s[_FREE] else "hold"

    @vertical.setter
    def vertical(self, mode: str) -> None:
        if mode not in ("hold", "free"):
            raise ValueError(f"vertical must be 'hold' or 'free', not {mode!r}")
        self._s[_FREE] = 1.0 if mode == "free" else 0.0

    def set_vertical(self, h: float, v_up: float) -> None:
        """Set height (m) and vertical velocity (m/s), the held values in ``"hold"`` mode."""
        s = self._s
        s[_H] = float(h)
        s[_V + 2] = float(v_up)
        s[_RMH] = earth.radii(s[_LAT])[0] + s[_H]

    # --- integration --------------------------------------------------------------------------
    def step(self, t: float, gyro_rad_s, accel_m_s2) -> None:
        """Advance to ``t`` (s) with the RFU rate sample ``gyro_rad_s`` (rad/s) and specific force
        ``accel_m_s2`` (m/s^2), both averages over (t_prev, t]. Raises ValueError if t <= t_prev."""
        wx, wy, wz = gyro_rad_s
        fx, fy, fz = accel_m_s2
        if not _step(self._s, t, wx, wy, wz, fx, fy, fz):
            raise ValueError(f"IMU sample at t={t!r} does not follow the state time "
                             f"{self.t!r}")

    def feed(self, rows, gyro_comp_rfu, accel_comp_rfu, accel_sum_rfu, nav_out=None):
        """Step through ``rows`` (N >= 1, 7: t s, rate FLU rad/s, specific force FLU m/s^2, each
        the average over the interval ending at t) in one compiled call, each sample taken to RFU
        and compensated: ``(-y, x, z)_flu - comp_rfu`` (the aligner's "-CP").  Returns the
        running sum of the compensated specific forces started at ``accel_sum_rfu`` and the
        last compensated rate (RFU), as tuples; the same numbers as ``step`` sample by sample.
        ``nav_out``: None or the arrays (N, 4), (N, 3) (C-contiguous) that get the quaternion
        and velocity after each sample.  Raises ValueError at the first sample that does not
        follow the previous one."""
        rows = np.ascontiguousarray(rows, dtype=float).reshape(-1, 7)
        work = np.array([*gyro_comp_rfu, *accel_comp_rfu, *accel_sum_rfu, 0.0, 0.0, 0.0],
                        dtype=float)
        q_out, v_out = _NO_NAV if nav_out is None else nav_out
        if nav_out is not None and (q_out.shape != (len(rows), 4)
                                    or v_out.shape != (len(rows), 3)):
            raise ValueError(f"nav_out must have shapes ({len(rows)}, 4) and ({len(rows)}, 3), "
                             f"got {q_out.shape} and {v_out.shape}")
        k = _feed(self._s, rows, work, q_out, v_out)
        if k >= 0:
            raise ValueError(f"IMU sample {k} at t={rows[k, 0]!r} does not follow the state "
                             f"time {self.t!r}")
        out = work.tolist()
        return tuple(out[_ASUM:_ASUM + 3]), tuple(out[_WLAST:_WLAST + 3])

    def run(self, t, gyro_rad_s, accel_m_s2) -> Trajectory:
        """Step through samples ``t`` (N,) s, ``gyro_rad_s`` (N, 3), ``accel_m_s2`` (N, 3), RFU,
        in one compiled call; returns the state after each sample.  Raises ValueError at the
        first sample that does not follow the previous one (the state is then at the sample
        before it)."""
        ts = np.ascontiguousarray(t, dtype=float).reshape(-1)
        ws = np.ascontiguousarray(gyro_rad_s, dtype=float).reshape(-1, 3)
        fs = np.ascontiguousarray(accel_m_s2, dtype=float).reshape(-1, 3)
        if not len(ts) == len(ws) == len(fs):
            raise ValueError(f"run needs as many stamps as samples, got {len(ts)} stamps, "
                             f"{len(ws)} rate and {len(fs)} specific-force samples")
        q, v, p = np.empty((len(ts), 4)), np.empty((len(ts), 3)), np.empty((len(ts), 3))
        k = _run(self._s, ts, ws, fs, q, v, p)
        if k >= 0:
            raise ValueError(f"IMU sample {k} at t={ts[k]!r} does not follow the state time "
                             f"{self.t!r}")
        return Trajectory(ts.copy(), q, v, p[:, 0], p[:, 1], p[:, 2])
