"""The error-state loop: slave strapdown -> error model -> filter epoch -> feedback (MODEL.md),
one :class:`ErrorStateLoop` per alignment run, with its own model (state layout) and filter.

The loop knows nothing of the input streams: the caller checks and pairs them (align/guards.py,
align/pairing.py) and hands the loop each slave IMU sample (:meth:`ErrorStateLoop.step`) and,
at each epoch, the master read at :meth:`ErrorStateLoop.master_time` of that epoch
(:meth:`ErrorStateLoop.epoch`).  Several loops (other ``model``, ``filter``, noise parameters)
can so run side by side on one synchronised stream; the loop owns no state machine, counter
or verdict (align/machine.py, align/aligner.py).

Frames: slave IMU samples arrive in FLU (instantaneous values or interval means, as
``slave_imu_sampling`` declares; the strapdown takes their means over the interval ending at
each stamp, nav/sampling.py), the strapdown and the filter states run in RFU body axes (the
paper's core: ``x[0:2]`` latitude and longitude error rad, ``x[2:4]`` east and north velocity
error m/s, ``x[4:7]`` misalignment phi rad (ENU), ``x[7:9]`` accelerometer bias m/s^2,
``x[9:12]`` gyro drift rad/s; the full core of full15 / full21 in its own order, no position;
every block found through the :class:`~transfer_alignment.model.augmented.Layout`, then the
extra states of model/augmented.py), the outputs are FLU again.
"""
from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from transfer_alignment.filters import adaptation_kwargs, make_filter
from transfer_alignment.model import augmented as aug
from transfer_alignment.model import residuals
from transfer_alignment.model.estimates import estimate_fields
from transfer_alignment.nav import attitude as att
from transfer_alignment.nav import earth
from transfer_alignment.nav.strapdown import Strapdown, nav_rates

from . import params as P
from .averaging import MasterAverage
from .health import (Consistency, Failure, SlaveGravity, covariance_fault,
                     innovation_statistics)
from .noise import measurement_noise, process_noise
from .reference import mounting_dcm_flu, slave_point
from .stepping import SlaveRows
from .sync import MasterAt, MasterBuffer
from .types import AlignmentOutput, AlignmentState, ImuSample, NavSolution
from .units import ARCMIN, DEG, DEG_H, MG
from .verdict import Verdict


def state_scale(lat: float, h: float) -> np.ndarray:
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


def initial_std_si(p: dict, lat: float) -> np.ndarray:
    """Initial error standard deviations of the 12 paper states, SI units."""
    r_m, r_n = earth.radii(lat)
    return np.array([
        p["init_position_std_m"] / r_m, p["init_position_std_m"] / (r_n * math.cos(lat)),
        p["init_velocity_std_m_s"], p["init_velocity_std_m_s"],
        p["init_level_std_deg"] * DEG, p["init_level_std_deg"] * DEG,
        p["init_yaw_std_deg"] * DEG,
        p["init_accel_bias_std_mg"] * MG, p["init_accel_bias_std_mg"] * MG,
        *(3 * [p["init_gyro_bias_std_deg_h"] * DEG_H]),
    ])


def flexure_rfu(p: dict) -> tuple[np.ndarray, np.ndarray]:
    """Flexure sigma (rad) and beta (rad/s) per slave body axis, RFU."""
    return (np.abs(att.flu_to_rfu(np.asarray(p["flexure_sigma_deg"]) * DEG)),
            np.abs(att.flu_to_rfu(p["flexure_beta_rad_s"])))


#: Filter keyword arguments named differently from the parameter they come from.
_FILTER_KWARG_PARAM = {"order": "adapt_order", "noise_memory": "noise_memory_s"}


class Epoch(NamedTuple):
    """What one :meth:`ErrorStateLoop.epoch` did."""
    #: (counter, reason) when the loop failed (the caller reports FAILED and restarts).
    failure: Failure | None
    #: predicted without a measurement update (no master given), the filter healthy.
    coasted: bool = False
    #: normalised innovation squared of the update (nan without one).
    nis: float = math.nan
    #: slave yaw (rad, ENU) and mean specific force over the epoch (ENU, m/s^2) after a
    #: healthy filter epoch; None while free-inertial or failed.
    yaw: float = math.nan
    f_enu: np.ndarray | None = None
    #: for the verdict's timing check, when an update was tried with a timing reference: the
    #: slave's latest rate (master FLU axes) minus the master's at its interval's midpoint
    #: (rad/s), the master's rate change (rad/s^2), the slave and master IMU intervals (s).
    rates: tuple | None = None


class ErrorStateLoop:
    """Strapdown, error model and filter of one alignment run.

    ``params``: validated parameters (align/params.py: ``model``, ``filter``, the noises, ...);
    the loop starts at the slave sample ``s`` (FLU) from the master ``m`` read at its stamp:
    the strapdown at the master's attitude (times the mounting and the configured initial
    error), velocity and position carried over the lever arm; P0 from the ``init_*`` stds.

    Per slave sample, in stamp order: :meth:`step`; when it returns True, an epoch is due:
    :meth:`epoch` with the master read at :meth:`master_time` (None when there is none to
    use), the master IMU rate of that time (or None) and the master's timing reference
    (align/pairing.py ``Pairing.timing_reference``, or None).  :meth:`output` builds the
    output of the latest epoch, :meth:`end_alignment` switches to free-inertial navigation.
    """

    def __init__(self, params: dict, s: ImuSample, m: MasterAt, rows: SlaveRows | None = None):
        self.params = p = params
        self.layout = L = aug.layout(p["model"], p["estimate_delay"], p["estimate_lever_arm"])
        self._C_mount_configured_flu = mounting_dcm_flu(p["mounting_rpy_deg"])
        # Nominal installation used by the measurement (updated by feedback of the extra states).
        self._C_mount_flu = self._C_mount_configured_flu
        self._lever_arm_m = np.asarray(p["lever_arm_m"], dtype=float)
        self._rx: tuple = (None, None)          # (lever arm, [r x]) of _lever_arm_cov
        #: master read at slave stamp + this (s): the fed-back delay estimate.
        self.delay_s = 0.0
        self._gyro_comp_rfu = [0.0, 0.0, 0.0]
        self._accel_comp_rfu = [0.0, 0.0, 0.0]
        self._R_applied = np.eye(3)
        self._accel_sum_rfu = [0.0, 0.0, 0.0]
        self._accel_n = 0
        self._last_gyro_rfu = (0.0, 0.0, 0.0)
        #: the latest update's diagnostics (filters/base.py; None before the first) and NIS
        #: (against the nominal R when R is adapted).
        self.last_diag, self.last_nis = None, math.nan
        self.free_inertial = False
        #: innovation of the latest update (zero before the first), filter units, and its
        #: covariance H P_used H^T + R with the nominal R (align/bank.py's likelihood).
        self.innovation = np.zeros(L.n_meas)
        self.innovation_cov = np.eye(L.n_meas)
        self._consistency = Consistency()
        #: the master rate covariance for the lever-arm term (FLU 9 values, set by the caller;
        #: None: not given), and where Q and R came from (process_noise, measurement_noise).
        self.master_gyro_cov = None
        #: variances (rad^2, ENU) of the master attitude the latest update matched (its
        #: message's covariance; zero when not given): inherited by the reported phi std.
        self._master_att_var = np.zeros(3)
        self.noise_sources = {"process_noise_source": "parameters",
                              "measurement_noise_source": "parameters"}
        #: (sd, estimates) of :meth:`estimates` while free-inertial.
        self._frozen_estimates: tuple[np.ndarray, dict] | None = None
        #: (P, master attitude variances, :meth:`std_si`): both replaced, never changed in place.
        self._sd_of: tuple | None = None

        C_m_flu = att.dcm_from_quat(m.q_flu_enu)
        C_s_rfu = att.dcm_rfu_from_flu(C_m_flu @ self._C_mount_flu)
        phi0 = np.asarray(p["init_attitude_error_deg"]) * DEG
        C_s_rfu = att.dcm_from_rotvec(-phi0) @ C_s_rfu
        gyro_m_flu = self._C_mount_flu @ np.asarray(s.gyro_flu, float)
        v, lat, lon, h = slave_point(m, C_m_flu, gyro_m_flu, self._lever_arm_m)
        self._sins = Strapdown(s.t, C_s_rfu, v, lat, lon, h, vertical=L.vertical)
        #: the slave rows of the epoch (align/stepping.py; a bank's, shared, are stepped by
        #: the bank) and how many of them (the list) are through the strapdown.
        self.slave_rows = SlaveRows(p["slave_imu_sampling"], s) if rows is None else rows
        self._fed: tuple[list, int] = (self.slave_rows.rows, 0)
        #: the residuals of the epoch's master samples (``master_averaging``).
        self.average = MasterAverage(s.t, self._sins.q, self._sins.v_enu)
        self._gyro_at = None
        self._S = S = aug.scale(L, state_scale(lat, h))
        #: Phi and Qd in filter units.
        self._discrete = aug.ScaledDiscretisation(L, S)
        self._fed_back = L.fed_back
        sigma, beta = flexure_rfu(p)
        #: (params, flexure_rfu(params)) of the latest epoch.
        self._flexure = p, (sigma, beta)
        std = aug.initial_std(L, initial_std_si(p, lat), p["init_mounting_std_deg"] * DEG,
                              sigma, beta, p["init_delay_std_ms"] * 1e-3,
                              p["init_lever_arm_std_m"])
        self._P0 = np.diag((std * self._S) ** 2)
        self.filter = make_filter(p["filter"], np.zeros(L.n), self._P0, **self._filter_kwargs())
        #: stamps (s) of the start and of the latest epoch.
        self.t_start = self._t_epoch = s.t
        self._gravity = SlaveGravity(s.t)
        #: the filter's (x, P) after the last healthy epoch, reported when it fails.
        self.healthy: tuple[np.ndarray, np.ndarray] | None = (self.filter.x.copy(),
                                                              self.filter.P.copy())
        self.xi = float(self.filter.xi)

    # ------------------------------------------------------------------ per sample
    def master_time(self, t: float) -> float:
        """The time of validity (s) at which the master is read for slave stamp ``t``."""
        return t + self.delay_s

    @property
    def t_prev(self) -> float:
        """Stamp of the latest slave sample (s)."""
        return self.slave_rows.t_prev

    @property
    def last_dt(self) -> float:
        """Interval of the latest slave sample (s; 0 before the first step)."""
        return self.slave_rows.last_dt

    @property
    def _slave_cov(self) -> tuple:
        """The latest slave sample's (gyro, accel) covariances (ImuSample)."""
        return self.slave_rows.cov

    def step(self, s: ImuSample) -> bool:
        """One slave sample (FLU, rad/s and m/s^2; after :attr:`t_prev`): its mean over the
        interval since the previous one (``slave_imu_sampling``), bias compensation ("-CP"),
        strapdown step; True when a filter epoch is due at its stamp.

        The samples between two epochs are integrated together when the epoch is due (or
        :attr:`sins` is read): the compensation only changes at an epoch, so the numbers are
        those of one strapdown step per sample, at a fraction of the Python cost."""
        rows = self.slave_rows
        if rows.add(s, self._t_epoch, self.params["update_rate_hz"]):
            self._feed_strapdown()
            rows.restart()
            return True
        return False

    def _unfed(self) -> int:
        """How many of the epoch's slave rows are not through the strapdown yet."""
        rows, (of, n) = self.slave_rows.rows, self._fed
        return len(rows) - n if of is rows else len(rows)

    @property
    def sins(self) -> Strapdown:
        """The slave strapdown, every stepped sample integrated."""
        if self._unfed():
            self._feed_strapdown()
        return self._sins

    def _feed_strapdown(self) -> None:
        """Integrate the slave rows not integrated yet: minus the compensation, FLU -> RFU,
        strapdown (nav/strapdown.py ``Strapdown.feed``), the sum of the compensated specific
        force and the latest compensated rate kept for the epoch."""
        src, (of, k) = self.slave_rows.rows, self._fed
        rows = src[k:] if of is src and k else src
        self._fed = src, len(src)
        avg = self.average
        nav = (np.empty((len(rows), 4)), np.empty((len(rows), 3))) if avg.waiting else None
        sums, self._last_gyro_rfu = self._sins.feed(rows, self._gyro_comp_rfu,
                                                    self._accel_comp_rfu, self._accel_sum_rfu,
                                                    nav)
        if nav is not None:
            avg.rows_fed(*nav)
        sa = self._accel_sum_rfu
        sa[0], sa[1], sa[2] = sums
        self._accel_n += len(rows)

    def observe_master(self, master: MasterBuffer, gyro_at) -> None:
        """After each :meth:`step` (``master_averaging``): the master samples since the last
        slave stamp held with the slave navigation at their time (``MasterAverage.observe``)."""
        avg, d, t = self.average, self.delay_s, self.t_prev
        self._gyro_at = gyro_at
        avg.observe(master.within(avg.t_prev + d, t + d), d, t, self._unfed() - 1, self._sins)

    def averaged_residual(self) -> tuple[np.ndarray, int]:
        """(mean residual of the epoch's held master samples, their number; at least one held),
        each formed now with the master rate at its stamp, come by the epoch whenever
        master/imu arrives (the epoch's update calls it only when samples are held)."""
        held = self.average.held
        assert held, "averaged_residual without a held master sample"
        L = self.layout
        return self.average.mean_residual(
            self._gyro_at, self._slave_rate_master_flu, self._C_mount_flu, self._lever_arm_m,
            L.meas_velocity.stop - L.meas_velocity.start, self.params["attitude_measurement"],
            self.residual), len(held)

    def residual(self, m: MasterAt, q_k, v_k, gyro_m_flu) -> np.ndarray:
        """z (numpy) of the master ``m`` with its rate (FLU rad/s) against the slave attitude
        ``q_k`` (xyzw RFU -> ENU) and velocity ``v_k`` (ENU m/s) at its time."""
        ref = self._reference(m, gyro_m_flu)
        return aug.core_measurement(self.layout, att.dcm_from_quat(q_k), v_k, ref[1], ref[2],
                                    self.params["attitude_measurement"])[0]

    def nav_finite(self) -> bool:
        """The strapdown's attitude, velocity and position all finite (their sum: inf or nan
        when one is not, and for finite ones only beyond 1e308)."""
        sins = self.sins
        return math.isfinite(sins.lat + sins.lon + sins.h + sum(sins.v_enu.tolist())
                             + sum(sins.q.tolist()))

    def epoch(self, t: float, m: MasterAt | None, gyro_m: tuple[float, float, float] | None,
              timing: tuple | None = None) -> Epoch:
        """The filter epoch at slave stamp ``t`` (s): discretise F over the interval since the
        previous epoch, predict, and with the master ``m`` read at :meth:`master_time` of
        ``t`` update (``gyro_m``: the master body rate FLU rad/s of that time, None without
        one), feed back; health tests before and after.  ``timing``: the master's rate and
        rate change at :meth:`master_time` of the latest slave interval's midpoint and its IMU
        interval (``Pairing.timing_reference``), for :attr:`Epoch.rates`.  Free-inertial:
        nothing but the navigation check."""
        T = t - self._t_epoch
        self._t_epoch = t
        sins = self.sins
        if not self.nav_finite():
            return Epoch(("filter_failures_non_finite", "slave navigation became non-finite"))
        out = Epoch(None)
        if not self.free_inertial:
            C = sins.C_b_n
            n = max(self._accel_n, 1)
            accel_rfu = np.asarray(self._accel_sum_rfu) / n
            f_enu = C @ accel_rfu
            p = self.params
            if self._flexure[0] is not p:
                self._flexure = p, flexure_rfu(p)
            sigma, beta = self._flexure[1]
            Qc, self.noise_sources["process_noise_source"] = process_noise(
                p, self._slave_cov[1], self._slave_cov[0], T / n)
            self.filter.predict(*self._discrete(sins.lat, sins.h, sins.v_enu, f_enu, C, Qc,
                                                sigma, beta,
                                                p["delay_random_walk_ms_rt_s"] * 1e-3, T))
            failure = self._health()
            coasted = failure is None and m is None
            rates = None
            if failure is None and m is not None:
                if timing is not None:
                    rate_m, change, dt_m = timing
                    rates = (self._slave_rate_master_flu() - rate_m, change, self.last_dt, dt_m)
                failure = self._update(t, m, gyro_m, accel_rfu)
            failure = failure or self._gravity.check(t, float(f_enu[2]),
                                                     p["frame_check_window_s"])
            if failure:
                return Epoch(failure, coasted, rates=rates)
            self.healthy = (self.filter.x.copy(), self.filter.P.copy())
            updated = m is not None and self.last_diag is not None
            out = Epoch(None, coasted,
                        self.last_nis if updated else math.nan,
                        math.atan2(-C[0, 1], C[1, 1]), f_enu, rates)
        self._accel_sum_rfu = [0.0, 0.0, 0.0]
        self._accel_n = 0
        self.average.restart(t, sins.q, sins.v_enu)
        return out

    # ------------------------------------------------------------------ filter
    def _health(self) -> Failure | None:
        f = self.filter
        return covariance_fault(f.x, f.P, self.params["max_covariance_asymmetry"])

    def _slave_rate_master_flu(self) -> np.ndarray:
        """The slave's latest compensated rate in master body axes (FLU, rad/s)."""
        return self._C_mount_flu @ att.rfu_to_flu(np.asarray(self._last_gyro_rfu))

    def _reference(self, m: MasterAt, gyro_m_flu: np.ndarray):
        """(C_m FLU -> ENU, reference C RFU -> ENU through the mounting, slave point's v ENU,
        lat, lon, h over the lever arm) of the master ``m`` with its rate ``gyro_m_flu``."""
        return residuals.master_reference(m, gyro_m_flu, self._C_mount_flu, self._lever_arm_m)

    def _update(self, t: float, m: MasterAt, gyro_m, accel_rfu: np.ndarray) -> Failure | None:
        """Measurement update at slave stamp ``t`` with the master ``m`` read for it, the
        master rate ``gyro_m`` (FLU rad/s or None: the slave's through the mounting) and the
        slave's mean specific force over the epoch ``accel_rfu`` (m/s^2, RFU); (counter,
        reason) of a failed filter (nothing fed back then), None otherwise."""
        sins = self.sins
        p = self.params
        gyro_m_flu = (np.array(gyro_m) if gyro_m is not None
                      else self._slave_rate_master_flu())
        C_m_flu, C_ref_rfu, v_ref, lat_ref, lon_ref, h_ref = self._reference(m, gyro_m_flu)
        # The states describe the strapdown as it runs (corrected by feedback or not).
        L = self.layout
        how = p["attitude_measurement"]
        if p["master_averaging"] and self.average.held:     # z the held samples' mean
            z, n_mean = self.averaged_residual()
        else:
            z, n_mean = aug.core_measurement(L, sins.C_b_n, sins.v_enu, C_ref_rfu, v_ref,
                                             how)[0], 1
        v_dot = omega = C_m_rfu = w_m_rfu = None
        if L.delay is not None:
            v_dot = nav_rates(sins.C_b_n, sins.v_enu, sins.lat, sins.h, self._last_gyro_rfu,
                              accel_rfu)[1]
            omega = aug.nav_rate_of_body(C_m_flu, gyro_m_flu, m.lat, m.h, m.v_enu)
        if L.lever_arm is not None:
            C_m_rfu, w_m_rfu = att.dcm_rfu_from_flu(C_m_flu), att.flu_to_rfu(gyro_m_flu)
        H, Hs = aug.scaled_measurement_matrix(L, self._S, C_ref_rfu, how, C_m_rfu, w_m_rfu,
                                              v_dot, omega)
        R, self.noise_sources["measurement_noise_source"] = measurement_noise(
            p, L, m, H[L.meas_attitude, L.attitude], self._lever_arm_cov(C_m_flu), n_mean)
        self._master_att_var = (np.zeros(3) if m.att_cov_enu is None
                                else np.diag(np.asarray(m.att_cov_enu, float)).copy())
        try:
            diag = self.filter.update(z, Hs, R)
        except (np.linalg.LinAlgError, ValueError) as err:
            return "filter_failures_numerical", f"filter update failed: {err}"
        self.last_diag = diag
        if L.position is None:
            sins.set_position(lat_ref, lon_ref, h_ref)   # the full core: aug module docstring
        else:
            sins.set_vertical(h_ref, float(v_ref[2]))
        S, nis = innovation_statistics(diag, Hs, R, getattr(self.filter, "noise_adaptation",
                                                            "none") != "none")
        self.last_nis = nis
        failure = self._health() or self._consistency.check(t, diag, p, nis)
        if failure:
            return failure
        self.xi = diag.xi
        self.innovation = np.asarray(diag.innovation, dtype=float)
        self.innovation_cov = S
        if p["correction"] == "feedback":
            self._feed_back()
        return None

    def _lever_arm_cov(self, C_m_flu: np.ndarray) -> np.ndarray | None:
        """ENU covariance of the lever-arm velocity C_m (w x r) from the master rate
        covariance (:attr:`master_gyro_cov`): C_m [r x] G [r x]^T C_m^T; None without one."""
        r = self._lever_arm_m
        if self._rx[0] is not r:                    # [r x] (None for r = 0) once per r
            self._rx = r, (np.array([[0.0, -r[2], r[1]], [r[2], 0.0, -r[0]],
                                     [-r[1], r[0], 0.0]]) if r.any() else None)
        rx = self._rx[1]
        if self.master_gyro_cov is None or rx is None:
            return None
        A = C_m_flu @ rx
        return A @ np.asarray(self.master_gyro_cov, float).reshape(3, 3) @ A.T

    def _feed_back(self) -> None:
        """Apply all estimates to the strapdown and the IMU compensation, zero the states."""
        x, L = self.x_si(), self.layout
        xs, sins = x.tolist(), self.sins
        phi = xs[L.attitude]
        sins.correct_attitude(phi)
        self._R_applied = att.dcm_from_rotvec(phi) @ self._R_applied
        v = sins.v_enu
        v[:L.velocity.stop - L.velocity.start] -= x[L.velocity]
        sins.set_velocity(v)
        if L.position is not None:
            sins.set_position(sins.lat - xs[L.position.start],
                              sins.lon - xs[L.position.start + 1], sins.h)
        for comp, block in ((self._accel_comp_rfu, L.accel_bias),
                            (self._gyro_comp_rfu, L.gyro_drift)):
            for i, value in enumerate(xs[block]):
                comp[i] += value
        if L.mounting is not None:
            self._C_mount_flu = self._C_mount_flu @ att.dcm_from_rotvec(
                att.rfu_to_flu(x[L.mounting]))
        if L.delay is not None:
            self.delay_s += xs[L.delay.start]
        if L.lever_arm is not None:
            self._lever_arm_m = self._lever_arm_m + att.rfu_to_flu(x[L.lever_arm])
        self.filter.x = np.where(self._fed_back, 0.0, self.filter.x)

    def end_alignment(self) -> None:
        """Stop the filter: the open-loop estimates applied once, the vertical channel held at
        the current height with zero vertical velocity; the slave navigates free-inertially."""
        if self.params["correction"] == "open_loop":
            self._feed_back()
        self.free_inertial = True
        self.sins.vertical = "hold"
        self.sins.set_vertical(self.sins.h, 0.0)

    def restore_healthy(self) -> bool:
        """Put the last healthy epoch's (x, P) back into the filter (to report them when it
        failed); False when there is none."""
        if self.healthy is None:
            return False
        self.filter.x, self.filter.P = self.healthy
        return True

    def x_si(self) -> np.ndarray:
        """The filter's state in SI units."""
        return self.filter.x / self._S

    def std_si(self) -> np.ndarray:
        """The reported standard deviations in SI units: the filter's, the misalignment's
        with the variance of the master attitude it is matched to added (the slave cannot be
        known better than its reference; zero when the master's messages give none)."""
        P, var = self.filter.P, self._master_att_var
        if self._sd_of is not None and self._sd_of[0] is P and self._sd_of[1] is var:
            return self._sd_of[2].copy()                      # neither changed since
        sd = np.sqrt(np.maximum(np.diag(P), 0.0)) / self._S
        a = self.layout.attitude
        sd[a] = np.sqrt(sd[a] ** 2 + var)
        self._sd_of = P, var, sd.copy()
        return sd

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
                "order": p["adapt_order"], "hinf_weighting": weighting,
                **adaptation_kwargs(p)}

    def _hinf_weights(self) -> np.ndarray:
        """Diagonal of L of the H-infinity cost in the filter's units (``hinf_weighting``):
        'identity', the paper's L = I on the SI states (1/S in filter units); 'navigation', the
        same, 0 on the installation states (their degree-level SI priors compete with the
        velocity for Eq. 51's lambda_max); 'engineering', 'initial_std': velocity, attitude and
        biases by 1 in m/s, arcmin, mg, deg/h or by 1/initial std, position 0 (unobserved, its
        P grows without bound and would break (33) for any xi); 'sensor_std', only the sensor
        and installation states by 1/initial std."""
        mode = self.params["hinf_weighting"]
        if mode in ("identity", "navigation"):
            w = 1.0 / self._S
            if mode == "navigation":
                w[self.layout.installation] = 0.0
            return w
        w = np.ones(self.layout.n) if mode == "engineering" else 1.0 / np.sqrt(np.diag(self._P0))
        L = self.layout
        unweighted = ((L.position, L.velocity, L.attitude) if mode == "sensor_std"
                      else (L.position,))
        for block in unweighted:
            if block is not None:
                w[block] = 0.0
        return w

    def set_params(self, params: dict) -> None:
        """Take new (validated) parameters: the live filter constants go into the running
        filter, the others are read where they are used."""
        self.params = params
        f = self.filter
        for key, value in self._filter_kwargs().items():
            if P.param(_FILTER_KWARG_PARAM.get(key, key)).live:
                setattr(f, key, value)

    # ------------------------------------------------------------------ output
    def output(self, t: float, state: AlignmentState, reason: str, diagnostics: dict,
               verdict: Verdict, sd: np.ndarray) -> AlignmentOutput:
        """The output at slave stamp ``t`` (the latest epoch's): the slave navigation
        (corrected by the states with ``open_loop``), the estimates in FLU and their stds
        ``sd`` (:meth:`std_si`), with the caller's state, reason, diagnostics and verdict."""
        return self.output_with(t, state, reason, diagnostics, verdict, self.estimates(sd))

    def output_with(self, t: float, state: AlignmentState, reason: str, diagnostics: dict,
                    verdict: Verdict, estimates: dict) -> AlignmentOutput:
        """:meth:`output` with the fields ``estimates`` (:meth:`estimates`, or a blend)."""
        sins, L = self.sins, self.layout
        C_s, v_s = sins.C_b_n, sins.v_enu
        lat, lon = sins.lat, sins.lon
        if self.params["correction"] == "open_loop":
            # The strapdown solution corrected by the current states (identity after feedback).
            xs = self.x_si()
            v_s = np.array(v_s, dtype=float) - L.vec3(xs, "velocity")
            C_s = att.correct_dcm(C_s, xs[L.attitude])
            if not self.free_inertial and L.position is not None:
                lat, lon = lat - xs[L.position.start], lon - xs[L.position.start + 1]
        nav = NavSolution(t, att.quat_from_dcm(att.dcm_flu_from_rfu(C_s)), v_s, lat, lon,
                          sins.h, att.rfu_to_flu(np.asarray(self._last_gyro_rfu)))
        return AlignmentOutput(t=t, state=state, xi=self.xi, innovation=self.innovation,
                               nav=nav, reason=reason, diagnostics=diagnostics,
                               quality=verdict.quality, advice=verdict.advice,
                               **estimates)

    def estimates(self, sd: np.ndarray) -> dict:
        """The estimate fields of :class:`AlignmentOutput`: total misalignment and biases (fed
        back plus the states, zero while free-inertial, when only ``sd`` can change them: then
        computed once per ``sd``), their stds from ``sd`` (:meth:`std_si`), ``extra``
        (model/estimates.py)."""
        cached = self._frozen_estimates if self.free_inertial else None
        if cached is not None and np.array_equal(cached[0], sd):
            return cached[1]
        L = self.layout
        out = estimate_fields(L, self.x_si() if not self.free_inertial else np.zeros(L.n), sd,
                              self._R_applied, self._gyro_comp_rfu, self._accel_comp_rfu,
                              self._C_mount_flu, self._C_mount_configured_flu,
                              self._lever_arm_m,
                              self.params["master_latency_s"] + self.delay_s)
        if self.free_inertial:
            self._frozen_estimates = (sd.copy(), out)
        return out
