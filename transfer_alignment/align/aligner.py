"""The transfer aligner: slave strapdown + 12-state error filter with velocity plus attitude
matching against an interpolated master (MODEL.md), the same object offline and live.

Data flow per slave IMU sample (FLU; instantaneous or interval means, ``slave_imu_sampling``):
its mean over the interval ending at the stamp (nav/sampling.py) -> bias compensation ("-CP",
Eqs. 20, 22) -> strapdown step (RFU inside) -> every ``1 / update_rate_hz`` seconds a filter
epoch: discretise F over the elapsed interval, predict, and, while aligning and the master
covers the epoch, form the measurement
``[V_s - V_m, yaw_s - yaw_m, pitch_s - pitch_m, roll_s - roll_m]`` (slave minus master, lever
arm and latency compensated) and update the chosen filter.

Time order: slave samples wait in a queue until the master buffer covers their stamp (or the
master is older than ``master_timeout_s``, then the filter coasts), and, while a master IMU
stream is coming, until it covers their stamp too (or is older than ``master_timeout_s``); the
lever-arm term takes the master rate at the epoch, read as ``master_imu_sampling`` declares
the samples.  So the estimates depend only on the stamps and the per-topic order of the
messages, never on how the streams interleave on arrival: the live node and the offline bag
command give the same numbers.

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

Robustness (every case counted in :attr:`Aligner.counters`, its latest occurrence in
:attr:`Aligner.last` as ``"<counter>_last"``; both in ``AlignmentOutput.diagnostics`` and
:meth:`Aligner.diagnostics`). Streams: ``slave_imu``, ``master_nav``, ``master_imu``.

- Refused samples (nothing of them is used, the outputs are as if they never came):
  ``<stream>_rejected`` and ``<stream>_rejected_<category>``, category ``bad_size`` (wrong array
  length or type), ``non_finite``, ``implausible`` (beyond ``max_gyro_rate_rad_s``,
  ``max_specific_force_m_s2``, ``max_master_speed_m_s``, ``max_master_height_m``, latitude or
  longitude out of range), ``quaternion`` (not unit), ``duplicate``, ``out_of_order`` (back by
  at most ``max_time_jump_back_s``), ``zero_stamp`` (0 in a running stream: header not set),
  ``time_jump`` (a jump not confirmed yet, below), ``frame`` (master refused, below).
- Time jumps: a stamp back by more than ``max_time_jump_back_s`` (any, with
  ``reset_on_time_jump``), or ahead of its stream beyond its gap limit (``max_slave_gap_s``,
  ``master_timeout_s``) while not agreeing with the other stream's clock, is a jump once
  samples beyond it span ``time_jump_confirm_s`` (until then they are rejected: a single bad
  stamp never moves the stream). Back: the old time base's queued samples are processed, the
  master buffer is emptied, the alignment restarts WAITING (``time_jumps_back``); the other
  stream's own jump back, when it follows within ``max_time_jump_back_s`` of its old stamps, is
  the same reset. Ahead: ``time_jumps_forward``; the slave's gap then restarts the alignment.
- Slave gaps: up to ``max_slave_gap_s`` bridged by one longer step (``slave_gaps_bridged``
  when longer than 1.8 mean intervals), longer ones restart from the master
  (``slave_gaps_restarted``).
- Master stale (older than ``master_timeout_s``): the filter coasts, DEGRADED
  (``degraded_episodes``, ``epochs_coasted``), updates resume when it returns.
- Clock offset: each master sample's stamp (minus ``master_clock_offset_s``) against the
  latest slave stamp at its arrival is ``clock_offset_s``; beyond ``max_clock_offset_s`` the
  master is not used (WAITING / DEGRADED with the reason, ``clock_offset_episodes``) until
  they agree again.
- Gravity direction: the master IMU's mean specific force over ``frame_check_window_s``
  pointing down in ENU (NED/FRD data labelled ENU/FLU) restarts the alignment and refuses the
  master until it points up (``master_frame_faults``, WAITING); the slave's pointing down is
  FAILED (``slave_frame_faults``).
- Filter health, at every epoch: x or P not finite, a negative variance, P asymmetric beyond
  ``max_covariance_asymmetry``, the mean NIS per measurement over ``divergence_window_s``
  beyond ``divergence_nis``, condition (33)/(43) failing on every update for
  ``max_positivity_failure_s``, a non-finite slave navigation or output: FAILED with the
  reason (``filter_failures`` and ``filter_failures_<kind>``: ``non_finite``,
  ``not_positive``, ``asymmetric``, ``numerical`` (the update raised), ``divergence``,
  ``positivity``). The FAILED output carries the last healthy epoch's estimates; the
  alignment restarts from the master at the next slave sample.
- No output carries a non-finite number: ``innovation`` is zero before the first update, xi
  starts at the filter's (inf for the Kalman filter, the only non-finite value, by design).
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
from transfer_alignment.nav.sampling import IntervalMeans, value_at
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
#: A slave interval longer than this multiple of the running mean interval is a bridged gap.
_GAP_FACTOR = 1.8
#: Master IMU rate samples kept for the lever-arm term, s of master time.
_GYRO_HISTORY_S = 2.0
#: The gravity-direction checks decide only beyond +-half of standard gravity, m/s^2.
_HALF_G = 0.5 * 9.80665
#: The input streams, as named in the counters.
SLAVE, MASTER_NAV, MASTER_IMU = "slave_imu", "master_nav", "master_imu"


def _floats(v, n: int) -> tuple[float, ...]:
    """An n-vector as a tuple of Python floats (the per-sample path avoids numpy calls);
    ValueError if it has another length."""
    out = tuple(map(float, v.tolist() if isinstance(v, np.ndarray) else v))
    if len(out) != n:
        raise ValueError(f"expected {n} components, got {len(out)}")
    return out


def _imu_magnitudes(t: float, g, a) -> str:
    return (f"angular rate {math.hypot(*g):.4g} rad/s or specific force {math.hypot(*a):.4g} "
            f"m/s^2 beyond max_gyro_rate_rad_s / max_specific_force_m_s2 at stamp {t}")


def _up_component(q, f) -> float:
    """Up (ENU z) component of the body vector ``f`` rotated by the unit quaternion ``q`` (xyzw,
    body -> ENU): the third row of its DCM times ``f``."""
    x, y, z, w = q
    return (2.0 * (x * z - w * y) * f[0] + 2.0 * (y * z + w * x) * f[1]
            + (1.0 - 2.0 * (x * x + y * y)) * f[2])


def _output_finite(out: AlignmentOutput) -> bool:
    """Every number of an output finite (xi may be inf: the Kalman filter's)."""
    nav = out.nav
    parts = [out.phi_enu, out.gyro_bias_flu, out.accel_bias_flu, out.phi_std,
             out.gyro_bias_std_flu, out.accel_bias_std_flu, out.innovation, nav.q_flu_enu,
             nav.v_enu, nav.gyro_flu, (nav.lat, nav.lon, nav.h, out.quality)]
    for value, std in out.extra.values():
        parts += [np.ravel(value), np.ravel(std)]
    return bool(np.isfinite(np.concatenate([np.ravel(np.asarray(v, float)) for v in parts])).all()
                and not math.isnan(out.xi))


def _nav_finite(sins: Strapdown) -> bool:
    """The strapdown's attitude, velocity and position all finite."""
    q, v = sins.q, sins.v_enu
    return math.isfinite(sins.lat + sins.lon + sins.h + float(v @ v) + float(q @ q))


def mounting_dcm_flu(mounting_rpy_deg) -> np.ndarray:
    """C from slave body to master body (FLU) of a ``mounting_rpy_deg`` (roll, pitch, yaw, deg,
    applied yaw first about the master's z, then y, then x)."""
    r, pch, y = (np.asarray(mounting_rpy_deg, dtype=float) * DEG).tolist()
    return Rotation.from_euler("ZYX", [y, pch, r]).as_matrix()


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
    :attr:`state`, :attr:`reason` and :meth:`diagnostics` tell where it stands between outputs
    (before the first one, after a restart).
    """

    def __init__(self, params: dict | None = None):
        self.params = p = P.validate(params or {})
        self._layout = aug.layout(p["model"], p["estimate_delay"], p["estimate_lever_arm"])
        self._C_mount_configured_flu = mounting_dcm_flu(p["mounting_rpy_deg"])
        self._lever_arm_configured_m = np.asarray(p["lever_arm_m"], dtype=float)
        #: event and rejection counts (module docstring: Robustness).
        self.counters: dict[str, int] = {}
        #: latest occurrence of each counted event or rejection: "<counter>_last" -> text.
        self.last: dict[str, str] = {}
        #: the latest rejection of any input, "<topic>: <reason>".
        self.last_rejection = ""
        self._master = MasterBuffer(p["master_latency_s"], max_gap_s=p["master_timeout_s"])
        self._pending: deque[ImuSample] = deque()
        # Latest accepted stamp of each stream (s; the master's in the slave clock).
        self._last_queued_t: float | None = None
        self._last_master_t: float | None = None
        self._last_master_imu_t: float | None = None
        #: stream -> [first, latest] stamp of the unconfirmed time jump in progress.
        self._jump_runs: dict[str, list[float]] = {}
        #: stream -> its latest stamp when the other stream jumped back: the same jump expected.
        self._jump_expect: dict[str, float] = {}
        #: (time of validity s, body rate FLU rad/s) of the latest master IMU samples.
        self._master_gyro: deque[tuple[float, tuple[float, float, float]]] = deque()
        self._last_master_q: tuple[float, float, float, float] | None = None
        # Clock offset: master stamp minus latest slave stamp at the master's arrival.
        self._clock_offset_s: float | None = None
        self._slave_since_master = False
        self._offset_reason = ""
        # Gravity direction of the master IMU: sums over the current window.
        self._master_frame_reason = ""
        self._mf_sum = [0.0, 0.0, 0.0]
        self._mf_n = 0
        self._mf_t0: float | None = None
        self._apply_params()
        self._restart("started", AlignmentState.WAITING)

    # ------------------------------------------------------------------ intake
    def add_slave_imu(self, s: ImuSample) -> list[AlignmentOutput]:
        """Queue one slave IMU sample (FLU); process what the master now covers."""
        try:
            t = float(s.t)
            g, a = _floats(s.gyro_flu, 3), _floats(s.accel_flu, 3)
        except (TypeError, ValueError):
            return self._reject(SLAVE, "bad_size", "wrong array size or type")
        # A sum of finite floats is finite unless it overflows: one cheap test for NaN and Inf.
        if not math.isfinite(t + g[0] + g[1] + g[2] + a[0] + a[1] + a[2]):
            return self._reject(SLAVE, "non_finite", f"non-finite value at stamp {t}")
        if (g[0] * g[0] + g[1] * g[1] + g[2] * g[2] > self._w2_max
                or a[0] * a[0] + a[1] * a[1] + a[2] * a[2] > self._f2_max):
            return self._reject(SLAVE, "implausible", _imu_magnitudes(t, g, a))
        outs: list[AlignmentOutput] = []
        last = self._last_queued_t
        if last is not None and not last < t <= last + self._slave_ahead_s:
            jump = self._time_check(SLAVE, t, last, self._slave_ahead_s, self._last_master_t)
            if jump is None:
                return []
            if jump == "back":
                outs = self._jumped_back(SLAVE, t, last)
        elif self._jump_runs:
            self._jump_runs.pop(SLAVE, None)
        if self._jump_expect:
            self._expire_expectation(SLAVE, t)
        self._last_queued_t = t
        self._slave_since_master = True
        self._count("slave_imu_received")
        self._pending.append(ImuSample(t, g, a))
        return outs + self._drain()

    def add_master_nav(self, m: MasterNavSample) -> list[AlignmentOutput]:
        """Add one master navigation sample; process the slave samples it releases."""
        try:
            t = float(m.t)
            q = _floats(m.q_flu_enu, 4)
            ve, vn, vu = _floats(m.v_enu, 3)
            lat, lon, h = float(m.lat), float(m.lon), float(m.h)
        except (TypeError, ValueError):
            return self._reject(MASTER_NAV, "bad_size", "wrong array size or type")
        if not math.isfinite(t + q[0] + q[1] + q[2] + q[3] + ve + vn + vu + lat + lon + h):
            return self._reject(MASTER_NAV, "non_finite", f"non-finite value at stamp {t}")
        norm2 = q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]
        if abs(norm2 - 1.0) > 2e-3:
            return self._reject(MASTER_NAV, "quaternion",
                                f"quaternion not normalised (norm {math.sqrt(norm2):.6g})")
        self._last_master_q = q
        if self._master_frame_reason:
            return self._reject(MASTER_NAV, "frame", self._master_frame_reason)
        p = self.params
        speed2 = ve * ve + vn * vn + vu * vu
        if speed2 > self._v2_max:
            return self._reject(MASTER_NAV, "implausible", f"speed {math.sqrt(speed2):.4g} m/s "
                                f"beyond max_master_speed_m_s at stamp {t}")
        if abs(lat) > 0.5 * math.pi or abs(lon) > math.pi or abs(h) > p["max_master_height_m"]:
            return self._reject(MASTER_NAV, "implausible", f"position lat {lat:.6g} rad, lon "
                                f"{lon:.6g} rad, h {h:.6g} m out of range at stamp {t}")
        t -= p["master_clock_offset_s"]
        outs: list[AlignmentOutput] = []
        last = self._last_master_t
        ahead = p["master_timeout_s"]
        if last is not None and not last < t <= last + ahead:
            jump = self._time_check(MASTER_NAV, t, last, ahead, self._last_queued_t)
            if jump is None:
                return []
            if jump == "back":
                outs = self._jumped_back(MASTER_NAV, t, last)
        elif self._jump_runs:
            self._jump_runs.pop(MASTER_NAV, None)
        if self._jump_expect:
            self._expire_expectation(MASTER_NAV, t)
        reason = self._master.add(MasterNavSample(t, np.array(q), np.array((ve, vn, vu)),
                                                  lat, lon, h))
        if reason:
            return outs + self._reject(MASTER_NAV, "out_of_order", reason)
        self._last_master_t = t
        self._count("master_nav_received")
        self._measure_clock_offset(t)
        return outs + self._drain()

    def add_master_imu(self, s: ImuSample) -> list[AlignmentOutput]:
        """Master body rate and specific force (FLU): the rate for the lever-arm velocity term,
        the specific force for the gravity-direction check; the outputs of the slave samples
        that waited for its rate."""
        try:
            t = float(s.t)
            g, a = _floats(s.gyro_flu, 3), _floats(s.accel_flu, 3)
        except (TypeError, ValueError):
            self._reject(MASTER_IMU, "bad_size", "wrong array size or type")
            return []
        if not math.isfinite(t + g[0] + g[1] + g[2] + a[0] + a[1] + a[2]):
            self._reject(MASTER_IMU, "non_finite", f"non-finite value at stamp {t}")
            return []
        if (g[0] * g[0] + g[1] * g[1] + g[2] * g[2] > self._w2_max
                or a[0] * a[0] + a[1] * a[1] + a[2] * a[2] > self._f2_max):
            self._reject(MASTER_IMU, "implausible", _imu_magnitudes(t, g, a))
            return []
        last = self._last_master_imu_t
        ahead = self.params["master_timeout_s"]
        if last is not None and not last < t <= last + ahead:
            jump = self._time_check(MASTER_IMU, t, last, ahead, self._last_master_t)
            if jump is None:
                return []
            if jump == "back":
                # The gravity check starts over; the master navigation decides the reset.
                self._mf_t0 = None
                self._master_gyro.clear()
        elif self._jump_runs:
            self._jump_runs.pop(MASTER_IMU, None)
        self._last_master_imu_t = t
        self._count("master_imu_received")
        hist = self._master_gyro
        if self._master_frame_reason:
            hist.clear()
        else:
            t_valid = t - self._master.latency_s
            hist.append((t_valid, g))
            while t_valid - hist[0][0] > _GYRO_HISTORY_S:
                hist.popleft()
        self._check_master_gravity(t, a)
        return self._drain()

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
                outs += self.add_master_imu(sample)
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
        self._apply_params()
        if self._filter is not None:
            self._filter_params_changed()

    def reset(self) -> None:
        """Restart the alignment from the master at the next slave sample."""
        self._count("resets")
        self._restart("reset requested", AlignmentState.WAITING)

    @property
    def state(self) -> AlignmentState:
        return self._state

    @property
    def reason(self) -> str:
        """Why the state is what it is ('' when ALIGNING / ALIGNED / FREE_INERTIAL)."""
        return self._reason

    def diagnostics(self) -> dict:
        """Counters, their "<counter>_last" texts, ``clock_offset_s`` (master stamp minus the
        latest slave stamp at the master's arrival, once measured) and the running filter's
        event counts (filters/base.py COUNT_KEYS)."""
        out: dict = dict(self.counters)
        out.update(self.last)
        if self._clock_offset_s is not None:
            out["clock_offset_s"] = self._clock_offset_s
        if self._last_diag is not None:
            out.update(self._last_diag.counts)
        return out

    # ------------------------------------------------------------------ input checks
    def _apply_params(self) -> None:
        """Cache the per-sample limits of the current parameters."""
        p = self.params
        self._master.max_gap_s = p["master_timeout_s"]
        self._w2_max = p["max_gyro_rate_rad_s"] ** 2
        self._f2_max = p["max_specific_force_m_s2"] ** 2
        self._v2_max = p["max_master_speed_m_s"] ** 2
        self._slave_ahead_s = p["max_slave_gap_s"]

    def _count(self, key: str, n: int = 1) -> None:
        self.counters[key] = self.counters.get(key, 0) + n

    def _event(self, key: str, text: str, t: float) -> None:
        """Count one event and keep it as the latest of its kind."""
        self._count(key)
        self.last[f"{key}_last"] = f"t = {t:.3f} s: {text}"

    def _reject(self, topic: str, category: str, reason: str) -> list[AlignmentOutput]:
        """Count a refused sample of ``topic`` under ``category``; nothing of it is used."""
        self._count(f"{topic}_rejected")
        self._count(f"{topic}_rejected_{category}")
        self.last[f"{topic}_rejected_last"] = f"{category}: {reason}"
        self.last_rejection = f"{topic}: {reason}"
        return []

    def _time_check(self, stream: str, t: float, last: float, ahead_s: float,
                    other_t: float | None) -> str | None:
        """A stamp ``t`` outside (last, last + ahead_s] of its stream (``other_t``: the other
        stream's latest stamp, the slave's for the master and the master's for the slave).
        Returns None when refused (counted), 'resume' for a gap after which the stream agrees
        with the other one again, 'back' or 'ahead' when it confirms a time jump (counted)."""
        if t == last:
            self._reject(stream, "duplicate", f"duplicate stamp {t:.6f} s")
            return None
        if t == 0.0:
            self._reject(stream, "zero_stamp", "zero stamp (header not set)")
            return None
        p = self.params
        back = t < last
        if back and last - t <= p["max_time_jump_back_s"] and not p["reset_on_time_jump"]:
            self._reject(stream, "out_of_order",
                         f"stamp {t:.6f} s is {last - t:.6f} s before the previous")
            return None
        if not back and other_t is not None and abs(t - other_t) <= p["max_clock_offset_s"]:
            self._jump_runs.pop(stream, None)
            return "resume"
        run = self._jump_runs.get(stream)
        if run and run[1] < t <= run[1] + ahead_s:
            run[1] = t
        else:
            run = self._jump_runs[stream] = [t, t]
        if t - run[0] < p["time_jump_confirm_s"]:
            self._reject(stream, "time_jump", f"stamp {t:.6f} s is {abs(t - last):.3f} s "
                         f"{'before' if back else 'after'} the stream's {last:.6f} s (a time "
                         "jump once confirmed over time_jump_confirm_s)")
            return None
        del self._jump_runs[stream]
        if not back:
            self._event("time_jumps_forward", f"{stream} stamp jumped {t - last:.3f} s ahead, "
                        f"from {last:.3f} to {t:.3f} s", t)
        return "back" if back else "ahead"

    def _jumped_back(self, stream: str, t: float, last: float) -> list[AlignmentOutput]:
        """A confirmed backwards time jump on ``stream`` (now at ``t``, was at ``last``): the
        samples of the old time base still queued are processed, then the alignment restarts
        on the new one. The other stream's jump, when it follows, is the same reset."""
        if self._jump_expect.pop(stream, None) is not None:
            if stream == MASTER_NAV:
                self._master.clear()
            else:
                self._count("slave_imu_dropped_waiting", len(self._pending))
                self._pending.clear()
            self._restart(f"time jumped back on {stream} too; restarted",
                          AlignmentState.WAITING)
            return []
        self._event("time_jumps_back", f"{stream} stamp jumped {last - t:.3f} s back, from "
                    f"{last:.3f} to {t:.3f} s; alignment restarted", t)
        outs = self.flush()
        self._master.clear()
        self._restart(f"time jumped back {last - t:.3f} s on {stream}; restarted",
                      AlignmentState.WAITING)
        other, other_last = ((MASTER_NAV, self._last_master_t) if stream == SLAVE
                             else (SLAVE, self._last_queued_t))
        if other_last is not None:
            self._jump_expect[other] = other_last
        self._clock_offset_s, self._offset_reason = None, ""
        return outs

    def _expire_expectation(self, stream: str, t: float) -> None:
        """The other stream jumped back but this one went on past its old stamps: its own
        later jump, if any, is a new one."""
        since = self._jump_expect.get(stream)
        if since is not None and t > since + self.params["max_time_jump_back_s"]:
            del self._jump_expect[stream]

    def _measure_clock_offset(self, t: float) -> None:
        """Master stamp ``t`` minus the latest slave stamp, when the slave has delivered since
        the previous master sample (both streams flowing, no time jump in progress)."""
        fresh = self._slave_since_master
        self._slave_since_master = False
        d = t - self._last_queued_t if fresh else math.nan
        if not math.isfinite(d) or self._jump_expect:
            return
        self._clock_offset_s = d
        if abs(d) > self.params["max_clock_offset_s"]:
            reason = (f"master stamps {abs(d):.0f} s {'ahead of' if d > 0 else 'behind'} the "
                      "slave's on arrival (clock_offset_s): a clock offset "
                      "(master_clock_offset_s corrects a fixed one) or "
                      f"{'slave' if d > 0 else 'master'} data that late; master not used")
            if not self._offset_reason:
                self._event("clock_offset_episodes", reason, t)
            self._offset_reason = reason
        else:
            self._offset_reason = ""

    def _check_master_gravity(self, t: float, a: tuple[float, float, float]) -> None:
        """Mean master specific force over ``frame_check_window_s``, up component in ENU (by the
        latest master attitude; body z before one): pointing down refuses the master until it
        points up again."""
        window = self.params["frame_check_window_s"]
        if window <= 0.0:
            return
        if self._mf_t0 is None:
            self._mf_t0, self._mf_sum, self._mf_n = t, [0.0, 0.0, 0.0], 0
        sf = self._mf_sum
        sf[0] += a[0]
        sf[1] += a[1]
        sf[2] += a[2]
        self._mf_n += 1
        if t - self._mf_t0 < window:
            return
        n = self._mf_n
        f = (sf[0] / n, sf[1] / n, sf[2] / n)
        self._mf_t0 = None
        q = self._last_master_q
        up = f[2] if q is None else _up_component(q, f)
        if up < -_HALF_G:
            if not self._master_frame_reason:
                reason = (f"master IMU specific force points down (up {up:.2f} m/s^2 over "
                          f"{window:g} s): NED/FRD data labelled ENU/FLU (master_ned)?; "
                          "master refused until it points up")
                self._event("master_frame_faults", reason, t)
                self._master_frame_reason = reason
                self._master.clear()
                self._master_gyro.clear()
                self._restart(reason, AlignmentState.WAITING)
        elif up > _HALF_G:
            self._master_frame_reason = ""

    def _master_blocked(self) -> str:
        """'' or why the master must not be used now (frame fault, clock offset)."""
        return self._master_frame_reason or self._offset_reason

    # ------------------------------------------------------------------ internals
    def _restart(self, reason: str, state: AlignmentState) -> None:
        self._sins: Strapdown | None = None
        self._filter = None
        # Nominal installation used by the measurement (updated by feedback of the extra states).
        self._C_mount_flu = self._C_mount_configured_flu
        self._lever_arm_m = self._lever_arm_configured_m
        #: master read at slave stamp + this (s): the fed-back delay estimate.
        self._delay_s = 0.0
        self._state = state
        self._reason = self._restart_reason = reason
        self._t_prev: float | None = None
        self._dt_mean: float | None = None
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
        self._innovation = np.zeros(em.N_MEAS)
        # Filter health: normalised innovations (t, nis / m) over the divergence window, the
        # first update's stamp, since when (33) fails; slave gravity-direction sums.
        self._nis_window: deque[tuple[float, float]] = deque()
        self._t_updates0: float | None = None
        self._positivity_since: float | None = None
        self._sf_sum, self._sf_n, self._sf_t0 = 0.0, 0, None
        #: the filter's (x, P) after the last healthy epoch, reported when it fails.
        self._healthy: tuple[np.ndarray, np.ndarray] | None = None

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
                if self._sins is None:
                    self._reason = (self._master_blocked() or self._restart_reason
                                    + "; waiting for master navigation data")
                break
            if t <= latest or t - latest > timeout:
                gyro = self._master_gyro
                if gyro and 0.0 < t - gyro[-1][0] <= timeout:
                    break  # the master rate of this stamp is still on its way
                outs += self._process(self._pending.popleft())
            else:
                break
        return outs

    def _master_gyro_at(self, t: float, extrapolate: bool = False):
        """Master body rate (FLU rad/s) at master time ``t`` (s) and its rate of change
        (rad/s^2), read from the master IMU samples as ``master_imu_sampling`` declares them
        (nav/sampling.py value_at; ``extrapolate``: means beyond their latest midpoint),
        unless the first sample at or after ``t`` is more than ``master_timeout_s`` later (a
        gap); None without one (no master IMU, stale, or a gap)."""
        hist = self._master_gyro
        if not hist or hist[-1][0] < t:
            return None
        i = len(hist) - 1
        while i > 0 and hist[i - 1][0] >= t:
            i -= 1
        if hist[i][0] - t > self.params["master_timeout_s"]:
            return None
        return value_at([hist[j] for j in range(max(i - 2, 0), i + 1)], t,
                        self.params["master_imu_sampling"], extrapolate)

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
        self._slave_means = IntervalMeans(p["slave_imu_sampling"])
        self._slave_means.start(s.t, s.gyro_flu, s.accel_flu)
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
        self._sf_t0 = s.t
        self._healthy = (self._filter.x.copy(), self._filter.P.copy())
        self._xi = float(self._filter.xi)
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
            blocked = self._master_blocked()
            m = None if blocked else self._master.at(s.t + self._delay_s)
            if m is None:
                self._count("slave_imu_dropped_waiting")
                self._reason = blocked or (self._restart_reason
                                           + "; waiting for the master to cover the slave stamps")
                return []
            self._initialise(s, m)
            return []
        dt = s.t - self._t_prev
        if dt > self.params["max_slave_gap_s"]:
            self._event("slave_gaps_restarted", f"slave IMU gap of {dt:.3f} s; alignment "
                        "restarted from the master", s.t)
            self._restart(f"slave IMU gap of {dt:.3f} s", AlignmentState.WAITING)
            return self._process(s)
        mean = self._dt_mean
        if mean is None:
            self._dt_mean = dt
        elif dt > _GAP_FACTOR * mean:
            self._event("slave_gaps_bridged", f"slave IMU gap of {dt:.4f} s ({dt / mean:.1f} "
                        "sample intervals) bridged by one step", s.t)
        else:
            self._dt_mean = mean + 0.05 * (dt - mean)
        g, a = self._slave_means.mean(s.t, s.gyro_flu, s.accel_flu)
        self._last_dt = dt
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
            return self._epoch(s.t)
        return []

    def _epoch(self, t: float) -> list[AlignmentOutput]:
        T = t - self._t_epoch
        self._t_epoch = t
        sins = self._sins
        if not _nav_finite(sins):
            return self._fail(t, "filter_failures_non_finite",
                              "slave navigation became non-finite")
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
            blocked = self._master_blocked()
            m = None if blocked else self._master.at(t + self._delay_s)
            failure = self._filter_health()
            if failure is None:
                if m is None:
                    self._coast(t, blocked)
                else:
                    failure = self._update(t, m, accel_rfu)
            failure = failure or self._check_slave_gravity(t, float(f_enu[2]))
            if failure:
                return self._fail(t, *failure)
            self._healthy = (self._filter.x.copy(), self._filter.P.copy())
            updated = m is not None and self._last_diag is not None
            self._verdict.add(t, math.atan2(-C[0, 1], C[1, 1]), f_enu,
                              self._last_diag.normalised_innovation_sq if updated
                              else math.nan, em.N_MEAS)
            if (self.params["align_duration_s"] > 0.0
                    and t - self._t_start >= self.params["align_duration_s"]):
                self._enter_free_inertial()
        self._accel_sum_rfu = [0.0, 0.0, 0.0]
        self._accel_n = 0
        out = self._output(t)
        if _output_finite(out):
            return [out]
        # Never publish a non-finite number: withhold it and start over.
        self._healthy = None
        self._fail(t, "filter_failures_non_finite", "non-finite output withheld")
        return []

    def _coast(self, t: float, blocked: str) -> None:
        """An epoch without update: DEGRADED with why (the master blocked, stale, absent)."""
        buf, tm = self._master, t + self._delay_s
        if blocked or buf.latest_t is None:
            reason = blocked or "no master data"
        elif tm > buf.latest_t:
            reason = f"master data stale ({tm - buf.latest_t:.2f} s old)"
        elif tm < buf.earliest_t:
            reason = (f"slave data {buf.earliest_t - tm:.2f} s older than the master buffer "
                      "(the slave late)")
        else:
            reason = "master data stale: a gap in the master stream longer than master_timeout_s"
        if self._state != AlignmentState.DEGRADED:
            self._event("degraded_episodes", reason, t)
        self._state = AlignmentState.DEGRADED
        self._reason = reason
        self._count("epochs_coasted")

    def _fail(self, t: float, key: str, reason: str) -> list[AlignmentOutput]:
        """FAILED at epoch ``t``: count it, report the estimates of the last healthy epoch
        with the reason (when they and the navigation are finite) and restart from the master
        at the next slave sample."""
        self._event(key, reason, t)
        if key.startswith("filter_failures_"):
            self._event("filter_failures", reason, t)
        reason += "; restarting from the master"
        outs: list[AlignmentOutput] = []
        if self._healthy is not None:
            self._filter.x, self._filter.P = self._healthy
            self._state, self._reason = AlignmentState.FAILED, reason
            if _nav_finite(self._sins):
                out = self._output(t)
                if _output_finite(out):
                    outs.append(out)
        self._restart(reason, AlignmentState.FAILED)
        return outs

    def _filter_health(self) -> tuple[str, str] | None:
        """(counter, reason) when x or P is not finite, P has a negative variance or is not
        symmetric within ``max_covariance_asymmetry``; None when healthy."""
        f = self._filter
        Pm = f.P
        if not (np.isfinite(f.x).all() and np.isfinite(Pm).all()):
            return "filter_failures_non_finite", "filter state or P not finite"
        d = np.diag(Pm)
        if d.min() < 0.0:
            return ("filter_failures_not_positive",
                    f"P has a negative variance ({d.min():.3g}, state {int(d.argmin())})")
        asym = float(np.abs(Pm - Pm.T).max()) / max(float(d.max()), 1e-300)
        if asym > self.params["max_covariance_asymmetry"]:
            return ("filter_failures_asymmetric", f"P not symmetric (|P - P^T| {asym:.3g} of "
                    "the largest variance, beyond max_covariance_asymmetry)")
        return None

    def _filter_consistency(self, t: float, diag) -> tuple[str, str] | None:
        """(counter, reason) for a divergence (mean NIS per measurement over
        ``divergence_window_s`` beyond ``divergence_nis``) or (33)/(43) failing on every
        update for ``max_positivity_failure_s``; None otherwise."""
        p = self.params
        if not (diag.positivity_failed or diag.fallback):
            self._positivity_since = None
        elif self._positivity_since is None:
            self._positivity_since = t
        limit = p["max_positivity_failure_s"]
        if limit and self._positivity_since is not None and t - self._positivity_since >= limit:
            return ("filter_failures_positivity", f"condition (33) failed on every update for "
                    f"{t - self._positivity_since:.1f} s (xi {diag.xi:.4g})")
        threshold, window = p["divergence_nis"], p["divergence_window_s"]
        if threshold <= 0.0:
            return None
        w = self._nis_window
        w.append((t, diag.normalised_innovation_sq / len(diag.innovation)))
        while w[0][0] <= t - window:
            w.popleft()
        if self._t_updates0 is None:
            self._t_updates0 = t
        if t - self._t_updates0 < window:
            return None
        mean = sum(v for _, v in w) / len(w)
        if not mean <= threshold:
            return ("filter_failures_divergence", f"innovations {mean:.3g} times their "
                    f"expected size over {window:g} s (divergence_nis {threshold:g})")
        return None

    def _check_slave_gravity(self, t: float, f_up: float) -> tuple[str, str] | None:
        """(counter, reason) when the slave's mean specific force over ``frame_check_window_s``
        points down in ENU (m/s^2 per epoch in ``f_up``); None otherwise."""
        window = self.params["frame_check_window_s"]
        if window <= 0.0 or self._state == AlignmentState.FREE_INERTIAL:
            return None
        self._sf_sum += f_up
        self._sf_n += 1
        if t - self._sf_t0 < window:
            return None
        mean = self._sf_sum / self._sf_n
        self._sf_sum, self._sf_n, self._sf_t0 = 0.0, 0, t
        if mean < -_HALF_G:
            return ("slave_frame_faults", f"slave IMU specific force points down in ENU (up "
                    f"{mean:.2f} m/s^2 over {window:g} s): FRD data labelled FLU (slave_frd) "
                    "or a wrong mounting_rpy_deg?")
        return None

    def _update(self, t: float, m: MasterAt, accel_rfu: np.ndarray) -> tuple[str, str] | None:
        """Measurement update at slave stamp ``t`` with the master ``m`` read for it and the
        slave's mean specific force over the epoch ``accel_rfu`` (m/s^2, RFU); (counter,
        reason) of a failed filter (nothing fed back then), None otherwise."""
        sins = self._sins
        C_m_flu = att.dcm_from_quat(m.q_flu_enu)
        gyro_s_flu = att.rfu_to_flu(np.asarray(self._last_gyro_rfu))
        gyro_m = self._master_gyro_at(t + self._delay_s)
        gyro_s_m_flu = self._mounting_flu() @ gyro_s_flu
        gyro_m_flu = np.array(gyro_m[0]) if gyro_m is not None else gyro_s_m_flu
        # The slave's latest mean against the master at its interval's midpoint (verdict).
        mid = self._master_gyro_at(t + self._delay_s - 0.5 * self._last_dt, extrapolate=True)
        hist = self._master_gyro
        if mid is not None and len(hist) > 1:
            self._verdict.add_rates(gyro_s_m_flu - mid[0], mid[1], self._last_dt,
                                    hist[-1][0] - hist[-2][0])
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
        try:
            diag = self._filter.update(z, H / self._S[None, :], self._R())
        except (np.linalg.LinAlgError, ValueError) as err:
            return "filter_failures_numerical", f"filter update failed: {err}"
        self._last_diag = diag
        sins.set_vertical(h_ref, float(v_ref[2]))
        failure = self._filter_health() or self._filter_consistency(t, diag)
        if failure:
            return failure
        self._xi = diag.xi
        self._innovation = np.asarray(diag.innovation, dtype=float)
        if self.params["correction"] == "feedback":
            self._feed_back()
        self._update_state(t)
        return None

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
        if (self.params["correction"] == "open_loop"
                and self._state != AlignmentState.FREE_INERTIAL):
            lat, lon = lat - x[0], lon - x[1]
        phi = att.rotvec_from_dcm(att.dcm_from_rotvec(x[4:7]) @ self._R_applied)
        gyro_rfu = np.asarray(self._gyro_comp_rfu) + x[9:12]
        accel_rfu = np.array([self._accel_comp_rfu[0] + x[7], self._accel_comp_rfu[1] + x[8], 0.0])
        nav = NavSolution(t, att.quat_from_dcm(att.dcm_flu_from_rfu(C_s)), v_s, lat, lon,
                          sins.h, att.rfu_to_flu(np.asarray(self._last_gyro_rfu)))
        if self._state != AlignmentState.FREE_INERTIAL or self._last_verdict is None:
            self._last_verdict = self._verdict.verdict(
                max(sd[4], sd[5]) / ARCMIN, sd[6] / ARCMIN, max(sd[9:12]) / DEG_H, self.params)
        return AlignmentOutput(
            t=t, state=self._state, phi_enu=phi,
            gyro_bias_flu=att.rfu_to_flu(gyro_rfu), accel_bias_flu=att.rfu_to_flu(accel_rfu),
            phi_std=sd[4:7], gyro_bias_std_flu=np.abs(att.rfu_to_flu(sd[9:12])),
            accel_bias_std_flu=np.abs(att.rfu_to_flu(np.array([sd[7], sd[8], 0.0]))),
            xi=self._xi, innovation=self._innovation, nav=nav, reason=self._reason,
            diagnostics=self.diagnostics(), extra=self._extra(x, sd),
            quality=self._last_verdict.quality,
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
