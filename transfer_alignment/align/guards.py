"""The stream guards: every input sample checked before the aligner uses it (align/aligner.py:
Robustness) -- sizes, finite values, plausible magnitudes, unit quaternions, stamps (duplicates,
out of order, zero, time jumps confirmed over ``time_jump_confirm_s``), the clock offset between
master and slave, and the master IMU's gravity direction.  Refusals and events are counted in
the shared :class:`~.events.EventLog`; what a confirmed time jump or a frame fault does to the
alignment (restart, flush) is the caller's."""
from __future__ import annotations

import math

import numpy as np

from .events import EventLog
from .types import ImuSample, MasterNavSample
from .units import HALF_G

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


class StreamGuards:
    """The checks of the three input streams under the parameters ``params`` (kept current by
    :meth:`set_params`), counting in ``log``.

    ``check_<stream>`` returns None for a refused sample (counted, nothing of it to be used)
    or ``(sample, back_from)``: the sample as Python floats (the master's stamp in the slave
    clock) and, when it confirms a time jump back, the stream's previous stamp (else None);
    ``accept_<stream>`` then records it as the stream's latest."""

    def __init__(self, params: dict, log: EventLog):
        self.log = log
        # Latest accepted stamp of each stream (s; the master's in the slave clock).
        self.last_slave_t: float | None = None
        self.last_master_t: float | None = None
        self._last_master_imu_t: float | None = None
        #: stream -> [first, latest] stamp of the unconfirmed time jump in progress.
        self._jump_runs: dict[str, list[float]] = {}
        #: stream -> its latest stamp when the other stream jumped back: the same jump expected.
        self._jump_expect: dict[str, float] = {}
        self._last_master_q: tuple[float, float, float, float] | None = None
        #: master stamp minus latest slave stamp at the master's arrival (s), once measured.
        self.clock_offset_s: float | None = None
        self._slave_since_master = False
        self._offset_reason = ""
        # Gravity direction of the master IMU: sums over the current window.
        self.master_frame_reason = ""
        self._mf_sum = [0.0, 0.0, 0.0]
        self._mf_n = 0
        self._mf_t0: float | None = None
        self.set_params(params)

    def set_params(self, p: dict) -> None:
        """Take the current parameters; cache the per-sample limits."""
        self.params = p
        self._w2_max = p["max_gyro_rate_rad_s"] ** 2
        self._f2_max = p["max_specific_force_m_s2"] ** 2
        self._v2_max = p["max_master_speed_m_s"] ** 2
        self._slave_ahead_s = p["max_slave_gap_s"]

    def master_blocked(self) -> str:
        """'' or why the master must not be used now (frame fault, clock offset)."""
        return self.master_frame_reason or self._offset_reason

    # ------------------------------------------------------------------ slave IMU
    def _imu(self, stream: str, s: ImuSample):
        """(t, gyro, accel) of a finite, plausible IMU sample; None when refused."""
        t, g, a = s.t, s.gyro_flu, s.accel_flu
        # The intake's samples (tuples of Python floats) as they are; anything else converted.
        if type(g) is tuple and type(a) is tuple and len(g) == 3 == len(a):
            g0, g1, g2 = g
            a0, a1, a2 = a
            floats = (type(t) is float is type(g0) is type(g1) is type(g2) is type(a0)
                      is type(a1) is type(a2))
        else:
            floats = False
        if not floats:
            try:
                t = float(t)
                g, a = _floats(g, 3), _floats(a, 3)
            except (TypeError, ValueError):
                return self.log.reject(stream, "bad_size", "wrong array size or type") or None
            g0, g1, g2 = g
            a0, a1, a2 = a
        # A sum of finite floats is finite unless it overflows: one cheap test for NaN and Inf.
        if not math.isfinite(t + g0 + g1 + g2 + a0 + a1 + a2):
            return self.log.reject(stream, "non_finite", f"non-finite value at stamp {t}") or None
        if (g0 * g0 + g1 * g1 + g2 * g2 > self._w2_max
                or a0 * a0 + a1 * a1 + a2 * a2 > self._f2_max):
            return self.log.reject(stream, "implausible", _imu_magnitudes(t, g, a)) or None
        return t, g, a

    def check_slave(self, s: ImuSample) -> tuple[ImuSample, float | None] | None:
        checked = self._imu(SLAVE, s)
        if checked is None:
            return None
        t, g, a = checked
        back_from = None
        last = self.last_slave_t
        if last is not None and not last < t <= last + self._slave_ahead_s:
            jump = self._time_check(SLAVE, t, last, self._slave_ahead_s, self.last_master_t)
            if jump is None:
                return None
            if jump == "back":
                back_from = last
        elif self._jump_runs:
            self._jump_runs.pop(SLAVE, None)
        if type(s) is ImuSample and g is s.gyro_flu and a is s.accel_flu and t is s.t:
            return s, back_from                     # already floats: no copy
        return ImuSample(t, g, a, s.gyro_cov, s.accel_cov), back_from

    def accept_slave(self, t: float) -> None:
        if self._jump_expect:
            self._expire_expectation(SLAVE, t)
        self.last_slave_t = t
        self._slave_since_master = True
        self.log.count("slave_imu_received")

    # ------------------------------------------------------------------ master navigation
    def check_master_nav(self, m: MasterNavSample) -> tuple[MasterNavSample, float | None] | None:
        reject = self.log.reject
        q, v = m.q_flu_enu, m.v_enu
        # The intake's samples (tuples of Python floats) as they are; anything else converted.
        if (type(q) is tuple and type(v) is tuple and len(q) == 4 and len(v) == 3
                and type(m.t) is float is type(q[0]) is type(q[1]) is type(q[2]) is type(q[3])
                is type(v[0]) is type(v[1]) is type(v[2]) is type(m.lat) is type(m.lon)
                is type(m.h)):
            t, lat, lon, h = m.t, m.lat, m.lon, m.h
            ve, vn, vu = v
        else:
            try:
                t = float(m.t)
                q = _floats(q, 4)
                ve, vn, vu = _floats(v, 3)
                lat, lon, h = float(m.lat), float(m.lon), float(m.h)
            except (TypeError, ValueError):
                return reject(MASTER_NAV, "bad_size", "wrong array size or type") or None
        if not math.isfinite(t + q[0] + q[1] + q[2] + q[3] + ve + vn + vu + lat + lon + h):
            return reject(MASTER_NAV, "non_finite", f"non-finite value at stamp {t}") or None
        norm2 = q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]
        if abs(norm2 - 1.0) > 2e-3:
            return reject(MASTER_NAV, "quaternion",
                          f"quaternion not normalised (norm {math.sqrt(norm2):.6g})") or None
        self._last_master_q = q
        if self.master_frame_reason:
            return reject(MASTER_NAV, "frame", self.master_frame_reason) or None
        p = self.params
        speed2 = ve * ve + vn * vn + vu * vu
        if speed2 > self._v2_max:
            return reject(MASTER_NAV, "implausible", f"speed {math.sqrt(speed2):.4g} m/s "
                          f"beyond max_master_speed_m_s at stamp {t}") or None
        if abs(lat) > 0.5 * math.pi or abs(lon) > math.pi or abs(h) > p["max_master_height_m"]:
            return reject(MASTER_NAV, "implausible", f"position lat {lat:.6g} rad, lon "
                          f"{lon:.6g} rad, h {h:.6g} m out of range at stamp {t}") or None
        t -= p["master_clock_offset_s"]
        back_from = None
        last = self.last_master_t
        ahead = p["master_timeout_s"]
        if last is not None and not last < t <= last + ahead:
            jump = self._time_check(MASTER_NAV, t, last, ahead, self.last_slave_t)
            if jump is None:
                return None
            if jump == "back":
                back_from = last
        elif self._jump_runs:
            self._jump_runs.pop(MASTER_NAV, None)
        return MasterNavSample(t, np.array(q), np.array((ve, vn, vu)), lat, lon, h,
                               m.att_cov_enu, m.vel_cov_enu), back_from

    def expire_master_nav(self, t: float) -> None:
        """Before the master sample at ``t`` goes into the buffer."""
        if self._jump_expect:
            self._expire_expectation(MASTER_NAV, t)

    def accept_master_nav(self, t: float) -> None:
        """The master sample at ``t`` went into the buffer: the stream's latest, and the clock
        offset measured."""
        self.last_master_t = t
        self.log.count("master_nav_received")
        self._measure_clock_offset(t)

    # ------------------------------------------------------------------ master IMU
    def check_master_imu(self, s: ImuSample) -> tuple[ImuSample, bool] | None:
        """As the others; the flag is a confirmed time jump back (the gravity check starts
        over, the caller drops its rate history; the master navigation decides the reset)."""
        checked = self._imu(MASTER_IMU, s)
        if checked is None:
            return None
        t, g, a = checked
        back = False
        last = self._last_master_imu_t
        ahead = self.params["master_timeout_s"]
        if last is not None and not last < t <= last + ahead:
            jump = self._time_check(MASTER_IMU, t, last, ahead, self.last_master_t)
            if jump is None:
                return None
            if jump == "back":
                self._mf_t0 = None
                back = True
        elif self._jump_runs:
            self._jump_runs.pop(MASTER_IMU, None)
        if type(s) is ImuSample and g is s.gyro_flu and a is s.accel_flu and t is s.t:
            return s, back
        return ImuSample(t, g, a, s.gyro_cov, s.accel_cov), back

    def accept_master_imu(self, t: float) -> None:
        self._last_master_imu_t = t
        self.log.count("master_imu_received")

    def check_master_gravity(self, t: float, a: tuple[float, float, float]) -> str:
        """Mean master specific force over ``frame_check_window_s``, up component in ENU (by the
        latest master attitude; body z before one): pointing down refuses the master until it
        points up again.  Returns the reason when a fault starts (counted; the caller empties
        the master buffers and restarts), else ''."""
        window = self.params["frame_check_window_s"]
        if window <= 0.0:
            return ""
        if self._mf_t0 is None:
            self._mf_t0, self._mf_sum, self._mf_n = t, [0.0, 0.0, 0.0], 0
        sf = self._mf_sum
        sf[0] += a[0]
        sf[1] += a[1]
        sf[2] += a[2]
        self._mf_n += 1
        if t - self._mf_t0 < window:
            return ""
        n = self._mf_n
        f = (sf[0] / n, sf[1] / n, sf[2] / n)
        self._mf_t0 = None
        q = self._last_master_q
        up = f[2] if q is None else _up_component(q, f)
        if up < -HALF_G:
            if not self.master_frame_reason:
                reason = (f"master IMU specific force points down (up {up:.2f} m/s^2 over "
                          f"{window:g} s): NED/FRD data labelled ENU/FLU (master_ned)?; "
                          "master refused until it points up")
                self.log.event("master_frame_faults", reason, t)
                self.master_frame_reason = reason
                return reason
        elif up > HALF_G:
            self.master_frame_reason = ""
        return ""

    # ------------------------------------------------------------------ stamps
    def _time_check(self, stream: str, t: float, last: float, ahead_s: float,
                    other_t: float | None) -> str | None:
        """A stamp ``t`` outside (last, last + ahead_s] of its stream (``other_t``: the other
        stream's latest stamp, the slave's for the master and the master's for the slave).
        Returns None when refused (counted), 'resume' for a gap after which the stream agrees
        with the other one again, 'back' or 'ahead' when it confirms a time jump (counted)."""
        reject = self.log.reject
        if t == last:
            reject(stream, "duplicate", f"duplicate stamp {t:.6f} s")
            return None
        if t == 0.0:
            reject(stream, "zero_stamp", "zero stamp (header not set)")
            return None
        p = self.params
        back = t < last
        if back and last - t <= p["max_time_jump_back_s"] and not p["reset_on_time_jump"]:
            reject(stream, "out_of_order", f"stamp {t:.6f} s is {last - t:.6f} s before the "
                   "previous")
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
            reject(stream, "time_jump", f"stamp {t:.6f} s is {abs(t - last):.3f} s "
                   f"{'before' if back else 'after'} the stream's {last:.6f} s (a time "
                   "jump once confirmed over time_jump_confirm_s)")
            return None
        del self._jump_runs[stream]
        if not back:
            self.log.event("time_jumps_forward", f"{stream} stamp jumped {t - last:.3f} s "
                           f"ahead, from {last:.3f} to {t:.3f} s", t)
        return "back" if back else "ahead"

    def take_expected_jump(self, stream: str) -> bool:
        """True when this jump back of ``stream`` follows the other stream's (the same reset)."""
        return self._jump_expect.pop(stream, None) is not None

    def expect_jump_after(self, stream: str) -> None:
        """``stream`` jumped back (and the alignment restarted): the other stream's jump back
        within ``max_time_jump_back_s`` of its old stamps is the same one; the clock offset is
        measured anew."""
        other, other_last = ((MASTER_NAV, self.last_master_t) if stream == SLAVE
                             else (SLAVE, self.last_slave_t))
        if other_last is not None:
            self._jump_expect[other] = other_last
        self.clock_offset_s, self._offset_reason = None, ""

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
        d = t - self.last_slave_t if fresh else math.nan
        if not math.isfinite(d) or self._jump_expect:
            return
        self.clock_offset_s = d
        if abs(d) > self.params["max_clock_offset_s"]:
            reason = (f"master stamps {abs(d):.0f} s {'ahead of' if d > 0 else 'behind'} the "
                      "slave's on arrival (clock_offset_s): a clock offset "
                      "(master_clock_offset_s corrects a fixed one) or "
                      f"{'slave' if d > 0 else 'master'} data that late; master not used")
            if not self._offset_reason:
                self.log.event("clock_offset_episodes", reason, t)
            self._offset_reason = reason
        else:
            self._offset_reason = ""
