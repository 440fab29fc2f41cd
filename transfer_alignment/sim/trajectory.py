"""The true motion: the master aircraft's flight and the slave IMU carried on its airframe.

Nav frame ENU, body frames RFU (MODEL.md); every function is vectorised over time.

Master (the aircraft's reference point):
- constant height ``h0`` (``V_U = 0``): the 12-state model and the aligner hold the vertical
  channel, so pitch swings are attitude (angle-of-attack) oscillations, not climbs;
- velocity along the heading (no sideslip), ``v_enu = V [-sin yaw, cos yaw, 0]``;
- coordinated turns: ``yaw_rate = -g0 tan(roll) / V`` (roll > 0 is right wing down, a right
  turn, so the heading ``-yaw`` grows at ``g0 tan(bank) / V``), ``g0 = g(lat0, h0)``;
- speed and bank change from segment to segment with quintic smoothstep blends (C2), the pitch
  is a trim plus a sum of sinusoids (C-infinity); yaw, latitude and longitude are integrals,
  computed by Gauss-Legendre quadrature between knots 0.02 s apart (the blend boundaries are
  knots) and cubic Hermite interpolation with the exact derivatives in between (errors below
  1e-10 rad).

Slave: the point ``r_s = r_m + C_b^e r`` (lever arm ``r`` fixed in the master body) with the
body attitude ``C_s^e = C_b^e C_rel(t)`` (``C_rel``: slave body to master body, mounting,
flexure and vibration, from environment.py). Its position, velocity and acceleration follow
from the master's exactly in ECEF (``v_s = v_m + C_m (w_eb^b x r)`` and the Euler, centripetal
and transport terms), its attitude in its own local ENU frame is
``C_s^n = C_e^{n_s} C_{n_m}^e C_m C_rel``, its gyros sense ``w_is^s = C_rel^T w_ib^m + w_rel``.

The IMU outputs of both follow the navigation equations of nav/strapdown.nav_rates inverted:
``w_ib^b = w_nb^b + C^T w_in^n``, ``f^b = C^T (dv/dt + (2 w_ie + w_en) x v + [0, 0, g])``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from transfer_alignment.nav import earth

#: Spacing of the integration knots for yaw, latitude and longitude, s.
KNOT_SPACING_S = 0.02
_GL_X, _GL_W = np.polynomial.legendre.leggauss(4)


# --- WGS-84, vectorised forms of nav/earth.py ------------------------------------------------
def radii(lat):
    """R_M, R_N (m) at latitudes ``lat`` (rad), arrays (earth.radii for arrays)."""
    s2 = np.sin(lat) ** 2
    w = 1.0 - earth.E2 * s2
    r_n = earth.A / np.sqrt(w)
    return r_n * (1.0 - earth.E2) / w, r_n


def radii_dlat(lat):
    """dR_M/dlat, dR_N/dlat (m/rad)."""
    s, c = np.sin(lat), np.cos(lat)
    w = 1.0 - earth.E2 * s * s
    return (3.0 * earth.A * (1.0 - earth.E2) * earth.E2 * s * c / w ** 2.5,
            earth.A * earth.E2 * s * c / w ** 1.5)


def gravity(lat, h):
    """Normal gravity (m/s^2) at ``lat`` (rad), ``h`` (m), arrays (earth.gravity for arrays)."""
    s2 = np.sin(lat) ** 2
    g0 = (earth._G_EQUATOR * (1.0 + earth._K_SOMIGLIANA * s2)
          / np.sqrt(1.0 - earth.E2 * s2))
    return g0 - (3.0877e-6 - 4.4e-9 * s2) * h + 7.2e-14 * h * h


def earth_rate_enu(lat):
    """omega_ie^n (N, 3), rad/s."""
    z = np.zeros_like(lat)
    return earth.OMEGA_IE * np.stack([z, np.cos(lat), np.sin(lat)], axis=-1)


def transport_rate_enu(lat, h, v_enu):
    """omega_en^n (N, 3), rad/s (Eq. 3 with R + h)."""
    r_m, r_n = radii(lat)
    ve, vn = v_enu[:, 0], v_enu[:, 1]
    return np.stack([-vn / (r_m + h), ve / (r_n + h), ve * np.tan(lat) / (r_n + h)], axis=-1)


def geodetic_to_ecef(lat, lon, h):
    """ECEF position (N, 3), m."""
    r_n = radii(lat)[1]
    cl = np.cos(lat)
    return np.stack([(r_n + h) * cl * np.cos(lon), (r_n + h) * cl * np.sin(lon),
                     (r_n * (1.0 - earth.E2) + h) * np.sin(lat)], axis=-1)


def ecef_to_geodetic(r, lat_guess, iterations: int = 6):
    """Latitude, longitude (rad), height (m) of ECEF points ``r`` (N, 3), by fixed-point
    iteration from ``lat_guess`` (each iteration shrinks the error by ~e^2; six reach 1e-15 rad
    from 1e-3 rad away)."""
    x, y, z = r[:, 0], r[:, 1], r[:, 2]
    p = np.hypot(x, y)
    lat = np.array(lat_guess, dtype=float)
    for _ in range(iterations):
        r_n = radii(lat)[1]
        lat = np.arctan2(z + earth.E2 * r_n * np.sin(lat), p)
    r_n = radii(lat)[1]
    return lat, np.arctan2(y, x), p / np.cos(lat) - r_n


def enu_from_ecef(lat, lon):
    """C_e^n (N, 3, 3): ECEF to the local ENU axes."""
    sl, cl, so, co = np.sin(lat), np.cos(lat), np.sin(lon), np.cos(lon)
    z = np.zeros_like(lat)
    return np.stack([np.stack([-so, co, z], -1), np.stack([-sl * co, -sl * so, cl], -1),
                     np.stack([cl * co, cl * so, sl], -1)], axis=-2)


def dcm_from_euler(pitch, roll, yaw):
    """C_b^n (N, 3, 3), RFU body, ENU nav, C = Rz(yaw) Rx(pitch) Ry(roll) (attitude.py)."""
    sp, cp, sr, cr, sy, cy = (np.sin(pitch), np.cos(pitch), np.sin(roll), np.cos(roll),
                              np.sin(yaw), np.cos(yaw))
    return np.stack([
        np.stack([cy * cr - sy * sp * sr, -sy * cp, cy * sr + sy * sp * cr], -1),
        np.stack([sy * cr + cy * sp * sr, cy * cp, sy * sr - cy * sp * cr], -1),
        np.stack([-cp * sr, sp, cp * cr], -1)], axis=-2)


def _mv(C, v):
    """Stacked matrix-vector products C (N, 3, 3) @ v (N, 3)."""
    return np.einsum("nij,nj->ni", C, v)


def _mtv(C, v):
    """Stacked C^T v."""
    return np.einsum("nji,nj->ni", C, v)


# --- smooth schedules ------------------------------------------------------------------------
def smoothstep(u):
    """Quintic smoothstep s(u) = 10u^3 - 15u^4 + 6u^5 on [0, 1] (clipped), with s', s'' and
    the integral S(u) = int_0^u s; s' and s'' vanish at both ends (C2 blends)."""
    u = np.clip(u, 0.0, 1.0)
    u2 = u * u
    return (u2 * u * (10.0 + u * (-15.0 + 6.0 * u)), 30.0 * u2 * (1.0 - u) ** 2,
            60.0 * u * (1.0 - u) * (1.0 - 2.0 * u), u2 * u2 * (2.5 + u * (-3.0 + u)))


class Blend:
    """A piecewise-constant schedule made C2: value ``values[j]`` from ``starts[j]`` on, reached
    from ``values[j-1]`` by a smoothstep of ``durations[j]`` s starting at ``starts[j]``.
    ``starts[0]`` is the beginning (its duration is ignored; the value holds before it)."""

    def __init__(self, starts, durations, values):
        self.starts = np.asarray(starts, dtype=float)
        self.durations = np.asarray(durations, dtype=float).copy()
        self.values = np.asarray(values, dtype=float)
        self.durations[0] = 0.0
        gaps = np.diff(self.starts)
        if np.any(gaps <= 0.0) or np.any(gaps[1:] < self.durations[1:-1] - 1e-12):
            raise ValueError("blend starts must increase and each blend end before the next")
        self._prev = np.concatenate([self.values[:1], self.values[:-1]])

    def boundaries(self) -> np.ndarray:
        """Times where the schedule is not infinitely smooth (blend starts and ends), s."""
        b = np.concatenate([self.starts[1:], self.starts[1:] + self.durations[1:]])
        return np.unique(b)

    def _locate(self, t):
        j = np.clip(np.searchsorted(self.starts, t, side="right") - 1, 0, None)
        T = self.durations[j]
        u = np.where(T > 0.0, (t - self.starts[j]) / np.where(T > 0.0, T, 1.0), 1.0)
        return j, T, u

    def __call__(self, t):
        """Value, first and second time derivatives at ``t``."""
        t = np.asarray(t, dtype=float)
        j, T, u = self._locate(t)
        s, s1, s2, _ = smoothstep(u)
        d = self.values[j] - self._prev[j]
        Ts = np.where(T > 0.0, T, 1.0)
        on = T > 0.0
        return (self._prev[j] + d * s, np.where(on, d * s1 / Ts, 0.0),
                np.where(on, d * s2 / (Ts * Ts), 0.0))


# --- the flight ------------------------------------------------------------------------------
@dataclass
class FlightPlan:
    """What the aircraft does. ``speed`` (m/s) and ``bank`` (rad, roll, > 0 right wing down)
    are blends; pitch (rad) is ``pitch_trim + sum_i pitch_amp[i] sin(pitch_omega[i] t +
    pitch_phase[i])``; ``yaw0`` (rad, counter-clockwise from north) at t = 0; place ``lat0``,
    ``lon0`` (rad), ``h0`` (m)."""

    speed: Blend
    bank: Blend
    yaw0: float
    pitch_trim: float
    pitch_amp: np.ndarray
    pitch_omega: np.ndarray
    pitch_phase: np.ndarray
    lat0: float
    lon0: float
    h0: float

    @property
    def g0(self) -> float:
        """The gravity of the coordinated-turn relation, g(lat0, h0), m/s^2."""
        return earth.gravity(self.lat0, self.h0)

    def pitch(self, t):
        """Pitch and its first two derivatives."""
        arg = np.multiply.outer(t, self.pitch_omega) + self.pitch_phase
        s, c = np.sin(arg), np.cos(arg)
        a, w = self.pitch_amp, self.pitch_omega
        return (self.pitch_trim + s @ a, c @ (a * w), -(s @ (a * w * w)))

    def yaw_rate(self, t):
        """Coordinated-turn yaw rate -g0 tan(bank) / V and its derivative (rad/s, rad/s^2);
        zero where V = 0 (a vehicle at rest must not bank)."""
        V, V1, _ = self.speed(t)
        b, b1, _ = self.bank(t)
        Vs = np.where(V > 0.0, V, 1.0)
        tb = np.tan(b)
        r = np.where(V > 0.0, -self.g0 * tb / Vs, 0.0)
        r1 = np.where(V > 0.0, -self.g0 * (b1 / np.cos(b) ** 2 - tb * V1 / Vs) / Vs, 0.0)
        return r, r1


@dataclass
class Kinematics:
    """True state at times ``t`` (N,): geodetic ``lat``, ``lon`` (rad), ``h`` (m), ``v_enu``
    (N, 3) m/s, ``C_b_n`` (N, 3, 3) RFU body -> ENU, body rate ``w_ib_b`` (N, 3) rad/s and
    specific force ``f_b`` (N, 3) m/s^2 (RFU), the IMU's error-free continuous outputs."""

    t: np.ndarray
    lat: np.ndarray
    lon: np.ndarray
    h: np.ndarray
    v_enu: np.ndarray
    C_b_n: np.ndarray
    w_ib_b: np.ndarray
    f_b: np.ndarray


class _Track:
    """A function of time known at knots by value and exact derivative; cubic Hermite between."""

    def __init__(self, knots, values, derivs):
        self.knots, self.values, self.derivs = knots, values, derivs

    def __call__(self, t):
        k = self.knots
        i = np.clip(np.searchsorted(k, t, side="right") - 1, 0, len(k) - 2)
        h = k[i + 1] - k[i]
        u = (t - k[i]) / h
        u2, u3 = u * u, u * u * u
        return ((2 * u3 - 3 * u2 + 1) * self.values[i] + (u3 - 2 * u2 + u) * h * self.derivs[i]
                + (3 * u2 - 2 * u3) * self.values[i + 1] + (u3 - u2) * h * self.derivs[i + 1])


#: C_rel(t) provider: times (N,) -> (C_rel (N, 3, 3) slave body -> master body, w_rel (N, 3)
#: the rate of C_rel in slave axes, rad/s), RFU.
RelativeAttitude = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]


class TrueMotion:
    """The true motion of master and slave on ``[t_begin, t_end]`` (s): the flight ``plan``, the
    lever arm ``lever_arm_rfu`` (m, master body RFU) and the relative attitude provider
    ``relative`` (None: the slave body is aligned with the master body)."""

    def __init__(self, plan: FlightPlan, t_begin: float, t_end: float, lever_arm_rfu=(0, 0, 0),
                 relative: RelativeAttitude | None = None):
        if not t_begin <= 0.0 <= t_end:
            raise ValueError("the time span must contain t = 0")
        self.plan = plan
        self.t_begin, self.t_end = float(t_begin), float(t_end)
        self.lever_arm_rfu = np.asarray(lever_arm_rfu, dtype=float)
        self.relative = relative
        ks = KNOT_SPACING_S
        grid = np.arange(math.floor(t_begin / ks), math.ceil(t_end / ks) + 1) * ks
        bounds = np.concatenate([plan.speed.boundaries(), plan.bank.boundaries()])
        bounds = bounds[(bounds > grid[0]) & (bounds < grid[-1])]
        knots = np.unique(np.concatenate([grid, bounds, [0.0]]))
        knots = knots[np.concatenate([[True], np.diff(knots) > 1e-9])]
        self._i0 = int(np.argmin(np.abs(knots)))
        knots[self._i0] = 0.0
        half = 0.5 * np.diff(knots)
        nodes = (0.5 * (knots[:-1] + knots[1:]))[:, None] + half[:, None] * _GL_X
        self._build_yaw(knots, half, nodes)
        self._build_position(knots, half, nodes)

    # --- integrals at the knots ------------------------------------------------------------
    def _cumulative(self, half, f_nodes, value0):
        """Values at the knots of value0 + int_0^t f, from f at the Gauss nodes."""
        incr = half * (f_nodes @ _GL_W)
        c = np.concatenate([[0.0], np.cumsum(incr)])
        return value0 + c - c[self._i0]

    def _build_yaw(self, knots, half, nodes):
        p = self.plan
        r_nodes = p.yaw_rate(nodes.ravel())[0].reshape(nodes.shape)
        yaw = self._cumulative(half, r_nodes, p.yaw0)
        self._yaw = _Track(knots, yaw, p.yaw_rate(knots)[0])

    def _horizontal_velocity(self, t):
        V = self.plan.speed(t)[0]
        yaw = self._yaw(t)
        return -V * np.sin(yaw), V * np.cos(yaw)

    def _build_position(self, knots, half, nodes):
        p = self.plan
        ve, vn = (x.reshape(nodes.shape) for x in self._horizontal_velocity(nodes.ravel()))
        ve_k, vn_k = self._horizontal_velocity(knots)
        self._lat = _Track(knots, np.full_like(knots, p.lat0), np.zeros_like(knots))
        for _ in range(3):      # latitude enters only through R_M, R_N, cos: fast fixed point
            lat_nodes = self._lat(nodes)
            r_m, r_n = radii(lat_nodes)
            lat = self._cumulative(half, vn / (r_m + p.h0), p.lat0)
            lon = self._cumulative(half, ve / ((r_n + p.h0) * np.cos(lat_nodes)), p.lon0)
            r_mk, r_nk = radii(lat)
            self._lat = _Track(knots, lat, vn_k / (r_mk + p.h0))
        self._lon = _Track(knots, lon, ve_k / ((r_nk + p.h0) * np.cos(lat)))

    # --- the master ------------------------------------------------------------------------
    def _check(self, t):
        t = np.asarray(t, dtype=float)
        if t.size and (t.min() < self.t_begin - 1e-9 or t.max() > self.t_end + 1e-9):
            raise ValueError(f"times outside the simulated span [{self.t_begin}, {self.t_end}]")
        return t

    def _master_full(self, t):
        """Master state and the derivatives the lever arm needs."""
        p = self.plan
        V, V1, _ = p.speed(t)
        rl, rl1, rl2 = p.bank(t)
        th, th1, th2 = p.pitch(t)
        ps1, ps2 = p.yaw_rate(t)
        ps = self._yaw(t)
        lat, lon = self._lat(t), self._lon(t)
        h = np.full_like(t, p.h0)
        C = dcm_from_euler(th, rl, ps)
        sp, cp = np.sin(ps), np.cos(ps)
        z = np.zeros_like(t)
        v = np.stack([-V * sp, V * cp, z], -1)
        a = np.stack([-V1 * sp - V * ps1 * cp, V1 * cp - V * ps1 * sp, z], -1)
        sr, cr, st, ct = np.sin(rl), np.cos(rl), np.sin(th), np.cos(th)
        # omega_nb^b of C = Rz(yaw) Rx(pitch) Ry(roll) and its time derivative.
        w_nb = np.stack([th1 * cr - ps1 * sr * ct, rl1 + ps1 * st, th1 * sr + ps1 * cr * ct], -1)
        w_nb1 = np.stack([
            th2 * cr - th1 * rl1 * sr - ps2 * sr * ct - ps1 * rl1 * cr * ct + ps1 * th1 * sr * st,
            rl2 + ps2 * st + ps1 * th1 * ct,
            th2 * sr + th1 * rl1 * cr + ps2 * cr * ct - ps1 * rl1 * sr * ct - ps1 * th1 * cr * st],
            -1)
        return lat, lon, h, v, a, C, w_nb, w_nb1

    def master(self, t) -> Kinematics:
        """The master's true state and error-free IMU outputs at ``t`` (N,): the navigation
        equations inverted, w_ib^b = w_nb^b + C^T w_in^n,
        f^b = C^T (dv/dt + (2 w_ie^n + w_en^n) x v + [0, 0, g])."""
        t = self._check(t)
        lat, lon, h, v, a, C, w_nb, _ = self._master_full(t)
        w_ie = earth_rate_enu(lat)
        w_en = transport_rate_enu(lat, h, v)
        g_up = np.zeros_like(v)
        g_up[:, 2] = gravity(lat, h)
        return Kinematics(t, lat, lon, h, v, C, w_nb + _mtv(C, w_ie + w_en),
                          _mtv(C, a + np.cross(2.0 * w_ie + w_en, v) + g_up))

    # --- the slave -------------------------------------------------------------------------
    def slave(self, t) -> Kinematics:
        """The slave's true state and error-free IMU outputs at ``t`` (N,)."""
        t = self._check(t)
        lat, lon, h, v, a, C, w_nb, w_nb1 = self._master_full(t)
        r = np.broadcast_to(self.lever_arm_rfu, v.shape)
        # omega_eb^b = omega_nb^b + C^T omega_en^n and its body-frame time derivative.
        r_m, r_n = radii(lat)
        dr_m, dr_n = radii_dlat(lat)
        rmh, rnh = r_m + h, r_n + h
        ve, vn, ae, an = v[:, 0], v[:, 1], a[:, 0], a[:, 1]
        lat1 = vn / rmh
        tl, cl = np.tan(lat), np.cos(lat)
        w_en = np.stack([-vn / rmh, ve / rnh, ve * tl / rnh], -1)
        w_en1 = np.stack([(-an + vn * dr_m * lat1 / rmh) / rmh,
                          (ae - ve * dr_n * lat1 / rnh) / rnh,
                          (ae * tl + ve * lat1 / cl ** 2 - ve * tl * dr_n * lat1 / rnh) / rnh],
                         -1)
        w_en_b = _mtv(C, w_en)
        w_eb = w_nb + w_en_b
        w_ib = w_eb + _mtv(C, earth_rate_enu(lat))
        w_eb1 = w_nb1 - np.cross(w_nb, w_en_b) + _mtv(C, w_en1)
        # The slave point in ECEF: position, velocity, acceleration.
        C_e_n = enu_from_ecef(lat, lon)
        C_b_e = np.swapaxes(C_e_n, 1, 2) @ C
        wxr = np.cross(w_eb, r)
        pos = geodetic_to_ecef(lat, lon, h) + _mv(C_b_e, r)
        vel = _mtv(C_e_n, v + _mv(C, wxr))
        acc = _mtv(C_e_n, a + np.cross(w_en, v)
                   + _mv(C, np.cross(w_eb1, r) + np.cross(w_eb, wxr)))
        lat_s, lon_s, h_s = ecef_to_geodetic(pos, lat)
        C_e_ns = enu_from_ecef(lat_s, lon_s)
        w_ie_e = np.array([0.0, 0.0, earth.OMEGA_IE])
        up_e = C_e_ns[:, 2, :]
        f_e = acc + np.cross(w_ie_e, vel) * 2.0 + gravity(lat_s, h_s)[:, None] * up_e
        if self.relative is None:
            C_rel, w_rel = np.broadcast_to(np.eye(3), C.shape), np.zeros_like(v)
        else:
            C_rel, w_rel = self.relative(t)
        C_s_e = C_b_e @ C_rel
        return Kinematics(t, lat_s, lon_s, h_s, _mv(C_e_ns, vel), C_e_ns @ C_s_e,
                          _mtv(C_rel, w_ib) + w_rel, _mtv(C_s_e, f_e))


# --- flight plans ----------------------------------------------------------------------------
def plan_from_segments(segments, yaw0, pitch, lat0, lon0, h0) -> FlightPlan:
    """A plan from segments ``[{duration_s, speed_m_s, bank_deg, transition_s}]`` (each begins
    with a blend of ``transition_s`` from the previous segment's speed and bank; the first holds
    from the start) and ``pitch = (trim, amp (K,), omega (K,), phase (K,))`` in rad, rad/s."""
    starts = np.concatenate([[0.0], np.cumsum([s["duration_s"] for s in segments])[:-1]])
    trans = [s["transition_s"] for s in segments]
    speed = Blend(starts, trans, [s["speed_m_s"] for s in segments])
    bank = Blend(starts, trans, [math.radians(s["bank_deg"]) for s in segments])
    trim, amp, omega, phase = pitch
    return FlightPlan(speed, bank, float(yaw0), float(trim), np.asarray(amp, float),
                      np.asarray(omega, float), np.asarray(phase, float), lat0, lon0, h0)


def _uniform(rng, lo_hi):
    lo, hi = lo_hi
    return float(rng.uniform(lo, hi)) if hi > lo else float(lo)


def random_pitch(rng, cfg) -> tuple:
    """Pitch trim and swings (rad, rad/s) drawn from ``cfg`` = {trim_deg, swing_deg,
    swing_period_s: [lo, hi] ranges, components}: the swing amplitudes add up to a total peak
    drawn from ``swing_deg``."""
    k = int(cfg["components"])
    trim = math.radians(_uniform(rng, cfg["trim_deg"]))
    weights = rng.uniform(0.3, 1.0, k)
    amp = np.radians(_uniform(rng, cfg["swing_deg"])) * weights / weights.sum()
    periods = np.array([_uniform(rng, cfg["swing_period_s"]) for _ in range(k)])
    return trim, amp, 2.0 * np.pi / periods, rng.uniform(0.0, 2.0 * np.pi, k)


def random_plan(rng, duration_s: float, cfg: dict, pitch_cfg: dict, yaw0, lat0, lon0,
                h0) -> FlightPlan:
    """A seeded random flight like the paper's: straight legs alternating with turns or S-turns
    (alternating banks) and independent, acceleration-limited speed changes.

    ``cfg``: speed_m_s, bank_deg, straight_s, turn_deg, s_turn_leg_deg, transition_s,
    speed_hold_s ([lo, hi] ranges), s_turn_legs ([lo, hi] ints), s_turn_probability,
    speed_accel_m_s2 (peak longitudinal acceleration of a speed change). ``yaw0`` None: drawn.
    """
    g0 = earth.gravity(lat0, h0)
    t_stop = duration_s + 10.0
    # Speed schedule: holds, then smoothstep changes whose peak acceleration is 1.875 dV / T.
    v = _uniform(rng, cfg["speed_m_s"])
    sp_starts, sp_trans, sp_vals = [0.0], [0.0], [v]
    t = _uniform(rng, cfg["speed_hold_s"])
    while t < t_stop:
        v_new = _uniform(rng, cfg["speed_m_s"])
        T = max(1.875 * abs(v_new - v) / cfg["speed_accel_m_s2"], 1.0)
        sp_starts.append(t)
        sp_trans.append(T)
        sp_vals.append(v_new)
        v = v_new
        t += T + _uniform(rng, cfg["speed_hold_s"])
    speed = Blend(sp_starts, sp_trans, sp_vals)
    # Bank schedule: straight, then a turn or an S-turn, and so on. Leg durations aim at a
    # heading change at the slowest speed of the leg (approximately: speed varies meanwhile).
    v_min = float(np.min(sp_vals))
    bk_starts, bk_trans, bk_vals = [0.0], [0.0], [0.0]
    t = _uniform(rng, cfg["straight_s"])

    def leg(bank_rad, heading_deg):
        rate = g0 * math.tan(abs(bank_rad)) / v_min
        T = _uniform(rng, cfg["transition_s"])
        bk_starts.append(t)
        bk_trans.append(T)
        bk_vals.append(bank_rad)
        return max(T + 1.0, math.radians(heading_deg) / rate)

    while t < t_stop:
        sign = 1.0 if rng.uniform() < 0.5 else -1.0
        if rng.uniform() < cfg["s_turn_probability"]:
            lo, hi = cfg["s_turn_legs"]
            for _ in range(int(rng.integers(lo, hi + 1))):
                t += leg(sign * math.radians(_uniform(rng, cfg["bank_deg"])),
                         _uniform(rng, cfg["s_turn_leg_deg"]))
                sign = -sign
        else:
            t += leg(sign * math.radians(_uniform(rng, cfg["bank_deg"])),
                     _uniform(rng, cfg["turn_deg"]))
        T = _uniform(rng, cfg["transition_s"])
        bk_starts.append(t)
        bk_trans.append(T)
        bk_vals.append(0.0)
        t += max(T + 1.0, _uniform(rng, cfg["straight_s"]))
    bank = Blend(bk_starts, bk_trans, bk_vals)
    if yaw0 is None:
        yaw0 = rng.uniform(-math.pi, math.pi)
    trim, amp, omega, phase = random_pitch(rng, pitch_cfg)
    return FlightPlan(speed, bank, float(yaw0), trim, amp, omega, phase, lat0, lon0, h0)
