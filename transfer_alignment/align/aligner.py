"""The transfer aligner: slave strapdown + 12-state error filter with velocity plus attitude
matching against an interpolated master (MODEL.md), the same object offline and live.

Data flow per slave IMU sample (FLU rates, the average over the interval ending at the stamp):
bias compensation ("-CP", Eqs. 20, 22) -> strapdown step (RFU inside) -> every
``1 / update_rate_hz`` seconds a filter epoch: discretise F over the elapsed interval, predict,
and, while aligning and the master covers the epoch, form the measurement
``[V_s - V_m, yaw_s - yaw_m, pitch_s - pitch_m, roll_s - roll_m]`` (slave minus master, lever
arm and latency compensated) and update the chosen filter.

Time order: slave samples wait in a queue until the master buffer covers their stamp (or the
master is older than ``master_timeout_s``, then the filter coasts), so the estimates depend only
on the stamps and the per-topic order of the messages, never on how the two streams interleave
on arrival: the live node and the offline bag command give the same numbers.

Corrections ("-CP", the paper's three methods):
- ``feedback``: after every update the attitude, velocity and position estimates correct the
  strapdown, the bias estimates add to the compensation of the raw IMU data, and those states
  are zeroed;
- ``open_loop``: the strapdown runs uncorrected (biases compensated only by their initial
  values, zero), the published solution is corrected on the fly, and at the end of alignment
  the estimates are applied once.
After ``align_duration_s`` (if > 0) the filter stops and the slave navigates free-inertially;
the vertical channel is held at the last master height with zero vertical velocity.

Installation states beyond the paper (``model`` mount15 / flex21, ``estimate_delay``,
``estimate_lever_arm``; layout, F, G, H in model/augmented.py). With ``feedback`` the mounting,
delay and lever-arm estimates update the nominal values the measurement uses (the mounting
``C_mount``, the time at which the master is read, the lever arm) and are zeroed, like the
paper's states; the flexure, a zero-mean process, always stays in the state. With ``open_loop``
all stay in the state until the end of alignment. ``AlignmentOutput.extra`` reports, as
(value, std), SI units, FLU axes:
``mounting_rad_flu`` (rotation vector mu from the configured ``mounting_rpy_deg`` to the
estimated mounting, slave body axes: ``C_mount = C_configured exp([mu x])``),
``flexure_rad_flu`` and ``flexure_rate_rad_s_flu`` (slave body axes), ``master_latency_s``
(configured plus estimated) and ``lever_arm_m`` (estimated, master body axes).
"""
from __future__ import annotations

import math
from collections import deque
from typing import Iterable

import numpy as np
from scipy.spatial.transform import Rotation

from transfer_alignment.filters import make_filter
from transfer_alignment.model import augmented as aug
from transfer_alignment.model import error_model as em
from transfer_alignment.nav import attitude as att
from transfer_alignment.nav import earth
from transfer_alignment.nav.strapdown import Strapdown, nav_rates

from . import params as P
from .sync import MasterAt, MasterBuffer
from .types import AlignmentOutput, AlignmentState, ImuSample, MasterNavSample, NavSolution
from .verdict import Verdict, VerdictMonitor

DEG = math.pi / 180.0
ARCMIN = DEG / 60.0
MG = 9.80665e-3
DEG_H = DEG / 3600.0

#: Slave samples held while waiting for the first master sample, s of data.
_WAIT_QUEUE_S = 2.0


def _finite(*arrays) -> bool:
    return all(np.all(np.isfinite(a)) for a in arrays)


def _floats(v, n: int) -> tuple[float, ...]:
    """An n-vector as a tuple of Python floats (the per-sample path avoids numpy calls);
    ValueError if it has another length."""
    out = tuple(float(c) for c in (v.tolist() if isinstance(v, np.ndarray) else v))
    if len(out) != n:
        raise ValueError(f"expected {n} components, got {len(out)}")
    return out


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


class Aligner:
    """Transfer aligner of one slave IMU against one master INS.

    ``params``: overrides of align/params.py (validated; ParameterError names a bad one).
    Feed it with :meth:`add_slave_imu`, :meth:`add_master_nav` and optionally
    :meth:`add_master_imu`; each returns the outputs of the epochs it completed.
    """

    def __init__(self, params: dict | None = None):
        self.params = p = P.validate(params or {})
        self._layout = aug.layout(p["model"], p["estimate_delay"], p["estimate_lever_arm"])
        r, pch, y = (np.asarray(p["mounting_rpy_deg"]) * DEG).tolist()
        self._C_mount_configured_flu = Rotation.from_euler("ZYX", [y, pch, r]).as_matrix()
        self._lever_arm_configured_m = np.asarray(p["lever_arm_m"], dtype=float)
        self.counters: dict[str, int] = {}
        self.last_rejection = ""
        self._master = MasterBuffer(self.params["master_latency_s"],
                                    max_gap_s=self.params["master_timeout_s"])
        self._pending: deque[ImuSample] = deque()
        self._last_queued_t: float | None = None
        self._master_gyro_flu: np.ndarray | None = None
        self._restart("waiting for inputs", AlignmentState.WAITING)

    # ------------------------------------------------------------------ intake
    def add_slave_imu(self, s: ImuSample) -> list[AlignmentOutput]:
        """Queue one slave IMU sample (FLU); process what the master now covers."""
        try:
            g, a = _floats(s.gyro_flu, 3), _floats(s.accel_flu, 3)
        except (TypeError, ValueError):
            return self._reject("slave_imu", "wrong array size or type")
        # A sum of finite floats is finite unless it overflows: one cheap test for NaN and Inf.
        if not math.isfinite(s.t + g[0] + g[1] + g[2] + a[0] + a[1] + a[2]):
            return self._reject("slave_imu", "non-finite value")
        s = ImuSample(s.t, g, a)
        if self._last_queued_t is not None and s.t <= self._last_queued_t:
            return self._reject("slave_imu", "duplicate stamp" if s.t == self._last_queued_t
                                else "out of order")
        self._last_queued_t = s.t
        self._count("slave_imu_received")
        self._pending.append(s)
        return self._drain()

    def add_master_nav(self, m: MasterNavSample) -> list[AlignmentOutput]:
        """Add one master navigation sample; process the slave samples it releases."""
        try:
            qx, qy, qz, qw = _floats(m.q_flu_enu, 4)
            ve, vn, vu = _floats(m.v_enu, 3)
        except (TypeError, ValueError):
            return self._reject("master_nav", "wrong array size or type")
        if not math.isfinite(m.t + qx + qy + qz + qw + ve + vn + vu + m.lat + m.lon + m.h):
            return self._reject("master_nav", "non-finite value")
        if abs(qx * qx + qy * qy + qz * qz + qw * qw - 1.0) > 2e-3:
            return self._reject("master_nav", "quaternion not normalised")
        reason = self._master.add(m)
        if reason:
            return self._reject("master_nav", reason)
        self._count("master_nav_received")
        return self._drain()

    def add_master_imu(self, s: ImuSample) -> None:
        """Master body rate (FLU), used for the lever-arm velocity term when available."""
        try:
            g = _floats(s.gyro_flu, 3)
        except (TypeError, ValueError):
            g = (math.nan,)
        if math.isfinite(s.t + sum(g)):
            self._master_gyro_flu = np.array(g)
            self._count("master_imu_received")
        else:
            self._reject("master_imu", "non-finite value")

    def flush(self) -> list[AlignmentOutput]:
        """Process every queued slave sample (end of a recording: no more master will come)."""
        outs: list[AlignmentOutput] = []
        while self._pending:
            outs += self._process(self._pending.popleft())
        return outs

    def run(self, events: Iterable[tuple[str, object]]) -> list[AlignmentOutput]:
        """Feed ('slave_imu'|'master_nav'|'master_imu', sample) pairs, then flush."""
        outs: list[AlignmentOutput] = []
        for kind, sample in events:
            if kind == "slave_imu":
                outs += self.add_slave_imu(sample)
            elif kind == "master_nav":
                outs += self.add_master_nav(sample)
            elif kind == "master_imu":
                self.add_master_imu(sample)
            else:
                raise ValueError(f"unknown event kind {kind!r}")
        return outs + self.flush()

    # ------------------------------------------------------------------ control
    def set_params(self, changes: dict) -> None:
        """Apply live-changeable parameters (ParameterError for others or bad values)."""
        for name in changes:
            if not P.param(name).live:
                raise P.ParameterError(name, "cannot change while running; restart the node")
        self.params = P.validate(changes, base=self.params)
        self._master.max_gap_s = self.params["master_timeout_s"]
        if self._filter is not None:
            self._filter_params_changed()

    def reset(self) -> None:
        """Restart the alignment from the master at the next slave sample."""
        self._count("resets")
        self._restart("reset requested", AlignmentState.WAITING)

    @property
    def state(self) -> AlignmentState:
        return self._state

    # ------------------------------------------------------------------ internals
    def _count(self, key: str, n: int = 1) -> None:
        self.counters[key] = self.counters.get(key, 0) + n

    def _reject(self, topic: str, reason: str) -> list[AlignmentOutput]:
        self._count(f"{topic}_rejected")
        self.last_rejection = f"{topic}: {reason}"
        return []

    def _restart(self, reason: str, state: AlignmentState) -> None:
        self._sins: Strapdown | None = None
        self._filter = None
        # Nominal installation used by the measurement (updated by feedback of the extra states).
        self._C_mount_flu = self._C_mount_configured_flu
        self._lever_arm_m = self._lever_arm_configured_m
        #: master read at slave stamp + this (s): the fed-back delay estimate.
        self._delay_s = 0.0
        self._state = state
        self._reason = reason
        self._t_prev: float | None = None
        self._gyro_comp_rfu = [0.0, 0.0, 0.0]
        self._accel_comp_rfu = [0.0, 0.0, 0.0]
        self._R_applied = np.eye(3)
        self._accel_sum_rfu = [0.0, 0.0, 0.0]
        self._accel_n = 0
        self._last_gyro_rfu = (0.0, 0.0, 0.0)
        self._last_diag = None
        self._verdict = VerdictMonitor()
        self._last_verdict: Verdict | None = None
        self._aligned_since: float | None = None
        self._xi = math.nan
        self._innovation = np.full(5, np.nan)

    def _drain(self) -> list[AlignmentOutput]:
        outs: list[AlignmentOutput] = []
        timeout = self.params["master_timeout_s"]
        while self._pending:
            t = self._pending[0].t + self._delay_s
            latest = self._master.latest_t
            if latest is None:
                # Nothing to start from: keep a bounded queue of the most recent samples.
                while self._pending and self._pending[-1].t - self._pending[0].t > _WAIT_QUEUE_S:
                    self._pending.popleft()
                    self._count("slave_imu_dropped_waiting")
                break
            if t <= latest or t - latest > timeout:
                outs += self._process(self._pending.popleft())
            else:
                break
        return outs

    def _initialise(self, s: ImuSample, m: MasterAt) -> None:
        """Start the slave strapdown from the master at the slave stamp."""
        p = self.params
        C_m_flu = att.dcm_from_quat(m.q_flu_enu)
        C_s_rfu = att.dcm_rfu_from_flu(C_m_flu @ self._mounting_flu())
        phi0 = np.asarray(p["init_attitude_error_deg"]) * DEG
        C_s_rfu = att.dcm_from_rotvec(-phi0) @ C_s_rfu
        gyro_m_flu = self._mounting_flu() @ np.asarray(s.gyro_flu, float)
        v, lat, lon, h = slave_point(m, C_m_flu, gyro_m_flu, self._lever_arm_m)
        self._sins = Strapdown(s.t, C_s_rfu, v, lat, lon, h, vertical="hold")
        L = self._layout
        self._S = aug.scale(L, self._state_scale(lat, h))
        sigma, beta = self._flexure_rfu()
        std = aug.initial_std(L, self._initial_std_si(lat), p["init_mounting_std_deg"] * DEG,
                              sigma, beta, p["init_delay_std_ms"] * 1e-3,
                              p["init_lever_arm_std_m"])
        self._filter_P0 = np.diag((std * self._S) ** 2)
        self._filter = make_filter(p["filter"], np.zeros(L.n), self._filter_P0,
                                   **self._filter_kwargs())
        self._t_prev = s.t
        self._t_start = s.t
        self._t_epoch = s.t
        self._state = AlignmentState.ALIGNING
        self._reason = ""
        self._count("initialisations")

    def _mounting_flu(self) -> np.ndarray:
        """C from slave body to master body (FLU): yaw, pitch, roll of ``mounting_rpy_deg``
        applied in that order about the master's z, y, x axes, times the fed-back mounting
        estimate (mount15, flex21)."""
        return self._C_mount_flu

    def _flexure_rfu(self) -> tuple[np.ndarray, np.ndarray]:
        """Flexure sigma (rad) and beta (rad/s) per slave body axis, RFU."""
        p = self.params
        return (np.abs(att.flu_to_rfu(np.asarray(p["flexure_sigma_deg"]) * DEG)),
                np.abs(att.flu_to_rfu(p["flexure_beta_rad_s"])))

    @staticmethod
    def _state_scale(lat: float, h: float) -> np.ndarray:
        """Filter units per SI unit of each state: position errors in m (not rad), velocity
        m/s, attitude arcmin, accelerometer bias mg, gyro drift deg/h.

        The filter runs on ``S x``: the SI states span 1e-7 rad to 1e-2 m/s, so P would have a
        condition number near 1e11 and the inverses of the H-infinity filters (Eqs. 33, 43-46)
        would lose most of their digits. The Kalman filter is invariant to this scaling; the
        H-infinity cost is not, which is what ``hinf_weighting`` chooses."""
        r_m, r_n = earth.radii(lat)
        return np.array([r_m + h, (r_n + h) * math.cos(lat), 1.0, 1.0,
                         1 / ARCMIN, 1 / ARCMIN, 1 / ARCMIN, 1 / MG, 1 / MG,
                         1 / DEG_H, 1 / DEG_H, 1 / DEG_H])

    def _initial_std_si(self, lat: float) -> np.ndarray:
        """Initial error standard deviations of the 12 states, SI units."""
        p = self.params
        r_m, r_n = earth.radii(lat)
        return np.array([
            p["init_position_std_m"] / r_m, p["init_position_std_m"] / (r_n * math.cos(lat)),
            p["init_velocity_std_m_s"], p["init_velocity_std_m_s"],
            p["init_level_std_deg"] * DEG, p["init_level_std_deg"] * DEG,
            p["init_yaw_std_deg"] * DEG,
            p["init_accel_bias_std_mg"] * MG, p["init_accel_bias_std_mg"] * MG,
            *(3 * [p["init_gyro_bias_std_deg_h"] * DEG_H]),
        ])

    def _x_si(self) -> np.ndarray:
        """The filter's state in SI units."""
        return self._filter.x / self._S

    def _std_si(self) -> np.ndarray:
        """The filter's standard deviations in SI units."""
        return np.sqrt(np.maximum(np.diag(self._filter.P), 0.0)) / self._S

    def _filter_kwargs(self) -> dict:
        """Constructor arguments of the chosen filter from the parameters."""
        p = self.params
        name = p["filter"]
        if name == "kf":
            return {}
        weighting = self._hinf_weights()
        if name == "hinf":
            return {"xi": p["xi"], "hinf_weighting": weighting}
        return {"zeta": p["zeta"], "sigma": p["sigma"], "xi_min": p["xi_min"],
                "xi_max": p["xi_max"], "compensation_exponent": p["compensation_exponent"],
                "order": p["adapt_order"], "hinf_weighting": weighting}

    def _hinf_weights(self) -> np.ndarray:
        """Diagonal of L of the H-infinity cost in the filter's units (``hinf_weighting``).

        'identity' is the paper's L = I on the SI states (1/S in filter units). 'engineering'
        and 'initial_std' weight velocity, attitude and biases (by 1 in m/s, arcmin, mg, deg/h,
        or by 1/initial std) and give the position errors weight 0: velocity plus attitude
        matching does not observe position, whose P grows without bound and would otherwise
        own lambda_max in Eq. 51 and break condition (33) for any fixed xi."""
        mode = self.params["hinf_weighting"]
        if mode == "identity":
            return 1.0 / self._S
        w = np.ones(self._layout.n) if mode == "engineering" else 1.0 / np.sqrt(
            np.diag(self._filter_P0))
        w[:2] = 0.0
        return w

    def _filter_params_changed(self) -> None:
        """Push live filter constants into the running filter."""
        f = self._filter
        for key, value in self._filter_kwargs().items():
            if P.param(key if key != "order" else "adapt_order").live:
                setattr(f, key, value)

    def _Qc(self) -> np.ndarray:
        p = self.params
        vrw = p["accel_noise_ug_rt_hz"] * 1e-6 * 9.80665      # m/s^2/sqrt(Hz)
        arw = p["gyro_noise_deg_rt_h"] * DEG / 60.0            # rad/sqrt(s)
        return np.diag([vrw ** 2] * 3 + [arw ** 2] * 3)

    def _R(self) -> np.ndarray:
        p = self.params
        sv, sa = p["velocity_noise_m_s"], p["attitude_noise_deg"] * DEG
        return np.diag([sv * sv, sv * sv, sa * sa, sa * sa, sa * sa])

    def _process(self, s: ImuSample) -> list[AlignmentOutput]:
        if self._sins is None:
            m = self._master.at(s.t + self._delay_s)
            if m is None:
                self._count("slave_imu_dropped_waiting")
                return []
            self._initialise(s, m)
            return []
        dt = s.t - self._t_prev
        if dt > self.params["max_slave_gap_s"]:
            self._count("slave_gaps_restarted")
            self._restart(f"slave IMU gap of {dt:.3f} s", AlignmentState.WAITING)
            return self._process(s)
        g, a = s.gyro_flu, s.accel_flu
        gc, ac = self._gyro_comp_rfu, self._accel_comp_rfu
        # FLU -> RFU: (x, y, z)_rfu = (-y, x, z)_flu; minus the compensation ("-CP").
        gyro = (-g[1] - gc[0], g[0] - gc[1], g[2] - gc[2])
        accel = (-a[1] - ac[0], a[0] - ac[1], a[2] - ac[2])
        self._sins.step(s.t, gyro, accel)
        self._t_prev = s.t
        self._last_gyro_rfu = gyro
        sa = self._accel_sum_rfu
        sa[0] += accel[0]
        sa[1] += accel[1]
        sa[2] += accel[2]
        self._accel_n += 1
        if s.t - self._t_epoch >= 1.0 / self.params["update_rate_hz"] - 0.25 * dt:
            return [self._epoch(s.t)]
        return []

    def _epoch(self, t: float) -> AlignmentOutput:
        T = t - self._t_epoch
        self._t_epoch = t
        sins = self._sins
        C = sins.C_b_n
        if self._state != AlignmentState.FREE_INERTIAL:
            n = max(self._accel_n, 1)
            accel_rfu = np.asarray(self._accel_sum_rfu) / n
            f_enu = C @ accel_rfu
            L = self._layout
            sigma, beta = self._flexure_rfu()
            F = aug.system_matrix(L, em.system_matrix(sins.lat, sins.h, sins.v_enu, f_enu, C),
                                  beta)
            G, Qc = aug.noise(L, em.noise_input_matrix(C), self._Qc(), sigma, beta,
                              self.params["delay_random_walk_ms_rt_s"] * 1e-3)
            Phi, Qd = aug.discretise(L, F, G, Qc, T)
            S = self._S
            self._filter.predict(Phi * (S[:, None] / S[None, :]), Qd * (S[:, None] * S[None, :]))
            m = self._master.at(t + self._delay_s)
            if m is None:
                age = t + self._delay_s - (self._master.latest_t or -math.inf)
                self._state = AlignmentState.DEGRADED
                self._reason = f"master data stale ({age:.2f} s old)"
                self._count("epochs_coasted")
            else:
                self._update(t, m, accel_rfu)
            if self._sins is not None:
                updated = m is not None and self._last_diag is not None
                self._verdict.add(t, math.atan2(-C[0, 1], C[1, 1]), f_enu,
                                  self._last_diag.normalised_innovation_sq if updated
                                  else math.nan, em.N_MEAS)
            if (self.params["align_duration_s"] > 0.0
                    and t - self._t_start >= self.params["align_duration_s"]):
                self._enter_free_inertial()
        self._accel_sum_rfu = [0.0, 0.0, 0.0]
        self._accel_n = 0
        return self._output(t)

    def _update(self, t: float, m: MasterAt, accel_rfu: np.ndarray) -> None:
        """Measurement update at slave stamp ``t`` with the master ``m`` read for it and the
        slave's mean specific force over the epoch ``accel_rfu`` (m/s^2, RFU)."""
        sins = self._sins
        C_m_flu = att.dcm_from_quat(m.q_flu_enu)
        gyro_s_flu = att.rfu_to_flu(np.asarray(self._last_gyro_rfu))
        gyro_m_flu = (self._master_gyro_flu if self._master_gyro_flu is not None
                      else self._mounting_flu() @ gyro_s_flu)
        v_ref, lat_ref, _, h_ref = slave_point(m, C_m_flu, gyro_m_flu, self._lever_arm_m)
        C_ref_rfu = att.dcm_rfu_from_flu(C_m_flu @ self._mounting_flu())
        # The states describe the strapdown as it runs (corrected by feedback or not).
        z, H = em.measurement(sins.C_b_n, sins.v_enu, C_ref_rfu, v_ref,
                              self.params["attitude_measurement"])
        L = self._layout
        if L.extra:
            v_dot = omega = None
            if L.delay is not None:
                v_dot = nav_rates(sins.C_b_n, sins.v_enu, sins.lat, sins.h,
                                  self._last_gyro_rfu, accel_rfu)[1]
                omega = aug.nav_rate_of_body(C_m_flu, gyro_m_flu, m.lat, m.h, m.v_enu)
            H = aug.measurement_matrix(L, H, C_ref_rfu, att.dcm_rfu_from_flu(C_m_flu),
                                       att.flu_to_rfu(gyro_m_flu), v_dot, omega)
        diag = self._filter.update(z, H / self._S[None, :], self._R())
        self._last_diag = diag
        self._xi = diag.xi
        self._innovation = np.asarray(diag.innovation, dtype=float)
        sins.set_vertical(h_ref, float(v_ref[2]))
        if not (_finite(self._filter.x, self._filter.P)):
            self._count("filter_failures")
            self._restart("filter produced non-finite numbers; restarting from the master",
                          AlignmentState.FAILED)
            return
        if self.params["correction"] == "feedback":
            self._feed_back()
        self._update_state(t)

    def _corrected_open_loop(self, C_b_n: np.ndarray, v_enu: np.ndarray):
        """The strapdown solution corrected by the current states (identity after feedback)."""
        if self.params["correction"] == "feedback" or self._filter is None:
            return C_b_n, v_enu
        x = self._x_si()
        v = np.array(v_enu, dtype=float)
        v[:2] -= x[2:4]
        return att.correct_dcm(C_b_n, x[4:7]), v

    def _feed_back(self) -> None:
        """Apply all estimates to the strapdown and the IMU compensation, zero the states."""
        x = self._x_si()
        sins = self._sins
        sins.correct_attitude(x[4:7])
        self._R_applied = att.dcm_from_rotvec(x[4:7]) @ self._R_applied
        v = sins.v_enu.copy()
        v[:2] -= x[2:4]
        sins.set_velocity(v)
        sins.set_position(sins.lat - x[0], sins.lon - x[1], sins.h)
        for i in range(2):
            self._accel_comp_rfu[i] += float(x[7 + i])
        for i in range(3):
            self._gyro_comp_rfu[i] += float(x[9 + i])
        L = self._layout
        if L.mounting is not None:
            self._C_mount_flu = self._C_mount_flu @ att.dcm_from_rotvec(
                att.rfu_to_flu(x[L.mounting]))
        if L.delay is not None:
            self._delay_s += float(x[L.delay.start])
        if L.lever_arm is not None:
            self._lever_arm_m = self._lever_arm_m + att.rfu_to_flu(x[L.lever_arm])
        self._filter.x = np.where(L.fed_back, 0.0, self._filter.x)

    def _enter_free_inertial(self) -> None:
        if self.params["correction"] == "open_loop":
            self._feed_back()
        self._state = AlignmentState.FREE_INERTIAL
        self._reason = ""
        self._sins.set_vertical(self._sins.h, 0.0)
        self._count("free_inertial_entered")

    def _update_state(self, t: float) -> None:
        """ALIGNING -> ALIGNED when the misalignment and gyro drift standard deviations stay
        below their thresholds for ``aligned_hold_s``; back to ALIGNING when they do not."""
        p = self.params
        sd = self._std_si()
        ok = (max(sd[4], sd[5]) < p["aligned_level_std_arcmin"] * ARCMIN
              and sd[6] < p["aligned_yaw_std_arcmin"] * ARCMIN
              and max(sd[9:12]) < p["aligned_gyro_std_deg_h"] * DEG_H)
        if not ok:
            self._aligned_since = None
            self._state = AlignmentState.ALIGNING
        else:
            if self._aligned_since is None:
                self._aligned_since = t
            self._state = (AlignmentState.ALIGNED if t - self._aligned_since >= p["aligned_hold_s"]
                           else AlignmentState.ALIGNING)
        self._reason = ""

    def _output(self, t: float) -> AlignmentOutput:
        sins = self._sins
        x = (self._x_si() if self._state != AlignmentState.FREE_INERTIAL
             else np.zeros(self._layout.n))
        sd = self._std_si()
        C_s, v_s = self._corrected_open_loop(sins.C_b_n, sins.v_enu)
        lat, lon = sins.lat, sins.lon
        if self.params["correction"] == "open_loop" and self._state != AlignmentState.FREE_INERTIAL:
            lat, lon = lat - x[0], lon - x[1]
        phi = att.rotvec_from_dcm(att.dcm_from_rotvec(x[4:7]) @ self._R_applied)
        gyro_rfu = np.asarray(self._gyro_comp_rfu) + x[9:12]
        accel_rfu = np.array([self._accel_comp_rfu[0] + x[7], self._accel_comp_rfu[1] + x[8], 0.0])
        nav = NavSolution(t, att.quat_from_dcm(att.dcm_flu_from_rfu(C_s)), v_s, lat, lon,
                          sins.h, att.rfu_to_flu(np.asarray(self._last_gyro_rfu)))
        diag = dict(self.counters)
        if self._last_diag is not None:
            diag.update(self._last_diag.counts)
        if self._state != AlignmentState.FREE_INERTIAL or self._last_verdict is None:
            self._last_verdict = self._verdict.verdict(
                max(sd[4], sd[5]) / ARCMIN, sd[6] / ARCMIN, max(sd[9:12]) / DEG_H, self.params)
        return AlignmentOutput(
            t=t, state=self._state, phi_enu=phi,
            gyro_bias_flu=att.rfu_to_flu(gyro_rfu), accel_bias_flu=att.rfu_to_flu(accel_rfu),
            phi_std=sd[4:7], gyro_bias_std_flu=np.abs(att.rfu_to_flu(sd[9:12])),
            accel_bias_std_flu=np.abs(att.rfu_to_flu(np.array([sd[7], sd[8], 0.0]))),
            xi=self._xi, innovation=self._innovation, nav=nav, reason=self._reason,
            diagnostics=diag, extra=self._extra(x, sd), quality=self._last_verdict.quality,
            advice=self._last_verdict.advice)

    def _extra(self, x: np.ndarray, sd: np.ndarray) -> dict:
        """The extra states' estimates (SI, FLU) with their stds (module docstring)."""
        L = self._layout
        out = {}

        def flu(block):
            return att.rfu_to_flu(x[block]), np.abs(att.rfu_to_flu(sd[block]))

        if L.mounting is not None:
            mu, mu_sd = flu(L.mounting)
            C = self._C_mount_flu @ att.dcm_from_rotvec(mu)
            out["mounting_rad_flu"] = (att.rotvec_from_dcm(self._C_mount_configured_flu.T @ C),
                                       mu_sd)
        if L.flexure_angle is not None:
            out["flexure_rad_flu"] = flu(L.flexure_angle)
            out["flexure_rate_rad_s_flu"] = flu(L.flexure_rate)
        if L.delay is not None:
            i = L.delay.start
            out["master_latency_s"] = (self.params["master_latency_s"] + self._delay_s
                                       + float(x[i]), float(sd[i]))
        if L.lever_arm is not None:
            dr, dr_sd = flu(L.lever_arm)
            out["lever_arm_m"] = (self._lever_arm_m + dr, dr_sd)
        return out
