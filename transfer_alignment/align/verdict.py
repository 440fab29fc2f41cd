"""The alignment verdict: can the alignment be trusted yet, and what manoeuvre would help.

Transfer alignment by velocity plus attitude matching observes the level misalignment and the
gyro drifts from the attitude match alone, but the horizontal accelerometer biases separate from
the tilt only when the body turns relative to the nav frame (heading changes), and the azimuth
couples into the velocity only under horizontal acceleration (f x phi). The verdict follows
four scores, each in [0, 1], and the quality index is their minimum:

- convergence: the filter's standard deviations against the ALIGNED thresholds
  (``aligned_level_std_arcmin``, ``aligned_yaw_std_arcmin``, ``aligned_gyro_std_deg_h``):
  ``min(1, threshold / std)`` for the worst of the three;
- consistency: the mean normalised innovation squared over the last ``WINDOW_S`` seconds
  against its expected value m (the number of measurements): 1 up to 2 m, falling to 0 at 10 m
  (innovations that large mean an unmodelled effect: lever arm, latency, mounting, flexure);
  ALIGNED needs it at 1 (align/machine.py);
- heading change: the span of the yaw seen since the start, against ``HEADING_CHANGE_DEG``;
- horizontal acceleration: the largest horizontal specific-force magnitude seen (gravity
  removed by the level frame), against ``HORIZONTAL_ACCEL_M_S2``.

``advice`` names what is missing, in the order a crew can act on it.

It also watches the slave's timing against the master's: the slave's compensated rate (its
latest interval mean, in master axes) minus the master's at that interval's midpoint is
``tau * dw/dt`` when the slave leads the master by ``tau``. Every epoch with a master rate
change beyond ``RATE_CHANGE_RAD_S2`` gives one ``tau`` (the difference projected on the
change), and their median (robust to vibration and flexure) is the lead. A wrong declaration
shifts a stream by half its sample interval: instantaneous slave samples declared as means lead
by half a slave sample (means declared instantaneous lag by it), instantaneous master samples
declared as means make the slave lag by half a master sample (and the reverse lead). Once the
median is beyond a quarter of a slave sample and three of its standard errors, the advice names
the declaration (or both) whose shift is nearest, or asks to check the stamps.
"""
from __future__ import annotations

import bisect
import math
from collections import deque
from dataclasses import dataclass

#: Heading change that makes the horizontal accelerometer biases observable, deg.
HEADING_CHANGE_DEG = 30.0
#: Horizontal acceleration that makes the azimuth observable through the velocity, m/s^2.
HORIZONTAL_ACCEL_M_S2 = 1.0
#: Window of the innovation consistency check, s.
WINDOW_S = 10.0
#: Master rate changes from which the slave's timing is measured, rad/s^2.
RATE_CHANGE_RAD_S2 = 0.02
#: Epochs needed (and kept, the latest) for the timing measurement.
TIMING_MIN, TIMING_MAX = 100, 3000
#: Mean NIS per measurement over the window up to which the innovations are consistent with
#: the filter's matrix (score 1; ALIGNED needs it, align/machine.py), and where the score is 0.
NIS_CONSISTENT = 2.0
NIS_INCONSISTENT = 10.0


@dataclass(frozen=True)
class Verdict:
    """``quality`` in [0, 1] (1: every criterion met), the four scores and the advice text
    ('' when nothing is missing)."""

    quality: float
    convergence: float
    consistency: float
    heading: float
    acceleration: float
    advice: str
    #: how much the slave's rates lead the master's (s, nan until measured; module docstring).
    slave_lead_s: float = math.nan


class VerdictMonitor:
    """Accumulates what the manoeuvres provided so far; ``verdict`` at each filter epoch."""

    def __init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        self._yaw_ref: float | None = None
        self._yaw_unwrapped = 0.0
        self._yaw_min = self._yaw_max = 0.0
        self._accel_max = 0.0
        #: stamps (s) and NIS per measurement of the updates within the window.
        self._nis_t: deque[float] = deque()
        self._nis: deque[float] = deque()
        self._leads: deque[float] = deque(maxlen=TIMING_MAX)
        #: the same values in ascending order.
        self._sorted: list[float] = []
        self._dt_slave = self._dt_master = math.nan

    def add_rates(self, d_rate, master_rate_change, dt_slave: float, dt_master: float) -> None:
        """One epoch's slave rate minus master rate (rad/s, master axes), the master's rate of
        change (rad/s^2) and the slave's and master's IMU sample intervals (s)."""
        d2 = sum(c * c for c in master_rate_change)
        self._dt_slave, self._dt_master = dt_slave, dt_master
        if d2 > RATE_CHANGE_RAD_S2 ** 2:
            lead = sum(a * b for a, b in zip(d_rate, master_rate_change)) / d2
            leads, ordered = self._leads, self._sorted
            if len(leads) == leads.maxlen:
                del ordered[bisect.bisect_left(ordered, leads[0])]
            leads.append(lead)
            bisect.insort(ordered, lead)

    def slave_lead(self) -> tuple[float, float]:
        """(median lead of the slave's rates over the master's, its standard error), s; nan
        before ``TIMING_MIN`` epochs."""
        n = len(self._leads)
        if n < TIMING_MIN:
            return math.nan, math.nan
        v, mid = self._sorted, n // 2
        med = v[mid]
        return med, 1.253 * 1.4826 * _kth_deviation(v, mid, mid) / math.sqrt(n)

    def add(self, t: float, yaw_rad: float, f_enu, nis: float, m: int) -> None:
        """One epoch: slave yaw (rad), specific force in ENU (m/s^2), the update's normalised
        innovation squared and measurement count (nis nan when there was no update)."""
        if self._yaw_ref is None:
            self._yaw_ref = yaw_rad
        d = math.remainder(yaw_rad - self._yaw_ref, 2.0 * math.pi)
        self._yaw_ref = yaw_rad
        self._yaw_unwrapped += d
        self._yaw_min = min(self._yaw_min, self._yaw_unwrapped)
        self._yaw_max = max(self._yaw_max, self._yaw_unwrapped)
        self._accel_max = max(self._accel_max, math.hypot(float(f_enu[0]), float(f_enu[1])))
        if math.isfinite(nis):
            self._nis_t.append(t)
            self._nis.append(nis / m)
        while self._nis_t and self._nis_t[0] < t - WINDOW_S:
            self._nis_t.popleft()
            self._nis.popleft()

    @property
    def nis_ratio(self) -> float:
        """Mean NIS per measurement over the last ``WINDOW_S`` s (nan before an update)."""
        if not self._nis:
            return math.nan
        return sum(self._nis) / len(self._nis)

    @property
    def consistent(self) -> bool:
        """The window's innovations consistent with the filter's matrix (at most
        ``NIS_CONSISTENT`` times their expected size; False before an update)."""
        return self.nis_ratio <= NIS_CONSISTENT

    @property
    def heading_change_deg(self) -> float:
        """Span of the yaw seen so far, deg."""
        return math.degrees(self._yaw_max - self._yaw_min)

    def verdict(self, std_level_arcmin: float, std_yaw_arcmin: float, std_gyro_deg_h: float,
                params: dict) -> Verdict:
        """The verdict from the current standard deviations and the ALIGNED thresholds."""
        ratios = (params["aligned_level_std_arcmin"] / max(std_level_arcmin, 1e-12),
                  params["aligned_yaw_std_arcmin"] / max(std_yaw_arcmin, 1e-12),
                  params["aligned_gyro_std_deg_h"] / max(std_gyro_deg_h, 1e-12))
        convergence = min(1.0, *ratios)
        mean_ratio = self.nis_ratio
        consistency = (0.0 if math.isnan(mean_ratio) else min(1.0, max(0.0, (
            NIS_INCONSISTENT - mean_ratio) / (NIS_INCONSISTENT - NIS_CONSISTENT))))
        heading = min(1.0, self.heading_change_deg / HEADING_CHANGE_DEG)
        acceleration = min(1.0, self._accel_max / HORIZONTAL_ACCEL_M_S2)
        advice = []
        if heading < 1.0:
            advice.append(f"needs a heading change of at least {HEADING_CHANGE_DEG:.0f} deg "
                          f"(so far {self.heading_change_deg:.0f} deg)")
        if acceleration < 1.0:
            advice.append(f"horizontal acceleration too low for azimuth (peak "
                          f"{self._accel_max:.2f} m/s^2, needs {HORIZONTAL_ACCEL_M_S2:.1f}): "
                          "turn or change speed")
        if consistency < 1.0 and self._nis:
            advice.append(f"innovations {mean_ratio:.1f}x their expected size: check lever "
                          "arm, latency, mounting and noise settings")
        if convergence < 1.0:
            names = ("level attitude", "azimuth", "gyro drift")
            worst = names[min(range(3), key=lambda i: ratios[i])]
            advice.append(f"{worst} not converged yet")
        lead, se = self.slave_lead()
        if abs(lead) > max(0.25 * self._dt_slave, 3.0 * se):
            advice.append(self._timing_advice(lead, params["slave_imu_sampling"],
                                              params["master_imu_sampling"]))
        quality = min(convergence, consistency, heading, acceleration)
        return Verdict(quality, convergence, consistency, heading, acceleration, "; ".join(advice),
                       lead)

    def _timing_advice(self, lead: float, slave: str, master: str) -> str:
        """The advice for a slave lead (s) under the declared samplings."""
        hs, hm = 0.5 * self._dt_slave, 0.5 * self._dt_master
        other = {"mean": "instantaneous", "instantaneous": "mean"}
        looks = {"mean": "instantaneous", "instantaneous": "like interval means"}
        fix_s = (hs if slave == "mean" else -hs,
                 f"slave IMU samples look {looks[slave]}: set slave_imu_sampling to "
                 f"{other[slave]}")
        fix_m = (-hm if master == "mean" else hm,
                 f"master IMU samples look {looks[master]}: set master_imu_sampling to "
                 f"{other[master]}")
        candidates = [fix_s, fix_m] if math.isfinite(hm) else [fix_s]
        if len(candidates) == 2:
            candidates.append((fix_s[0] + fix_m[0], f"{fix_s[1]}; {fix_m[1]}"))
        shift, text = min(candidates, key=lambda c: abs(lead - c[0]))
        seen = (f"slave rates {'lead' if lead > 0 else 'lag'} the master's by "
                f"{abs(lead) * 1e3:.1f} ms")
        if abs(lead - shift) < 0.5 * abs(shift):
            return f"{text} ({seen})"
        return f"{seen}: check the IMU stamps (time of validity) and master_latency_s"


def _kth_deviation(v: list[float], mid: int, k: int) -> float:
    """``sorted(abs(x - v[mid]) for x in v)[k]`` for ascending ``v``, in O(log n): the
    deviations above the median ``a(i) = v[mid + i] - med`` and below it
    ``b(i) = med - v[mid - 1 - i]`` are two ascending sequences, and the k-th smallest of
    their union splits k + 1 elements between them."""
    med = v[mid]
    la, lb = len(v) - mid, mid

    def a(i):
        return v[mid + i] - med

    def b(i):
        return med - v[mid - 1 - i]

    lo, hi = max(0, k + 1 - lb), min(k + 1, la)
    while True:
        i = (lo + hi) // 2
        j = k + 1 - i
        if i < la and j > 0 and b(j - 1) > a(i):
            lo = i + 1
        elif i > 0 and j < lb and a(i - 1) > b(j):
            hi = i - 1
        else:
            return max(a(i - 1) if i > 0 else -math.inf, b(j - 1) if j > 0 else -math.inf)
