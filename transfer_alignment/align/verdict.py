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
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

#: Heading change that makes the horizontal accelerometer biases observable, deg.
HEADING_CHANGE_DEG = 30.0
#: Horizontal acceleration that makes the azimuth observable through the velocity, m/s^2.
HORIZONTAL_ACCEL_M_S2 = 1.0
#: Window of the innovation consistency check, s.
WINDOW_S = 10.0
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


class VerdictMonitor:
    """Accumulates what the manoeuvres provided so far; ``verdict`` at each filter epoch."""

    def __init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        self._yaw_ref: float | None = None
        self._yaw_unwrapped = 0.0
        self._yaw_min = self._yaw_max = 0.0
        self._accel_max = 0.0
        self._nis: deque[tuple[float, float, int]] = deque()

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
            self._nis.append((t, nis, m))
        while self._nis and self._nis[0][0] < t - WINDOW_S:
            self._nis.popleft()

    @property
    def nis_ratio(self) -> float:
        """Mean NIS per measurement over the last ``WINDOW_S`` s (nan before an update)."""
        if not self._nis:
            return math.nan
        return sum(n / m for _, n, m in self._nis) / len(self._nis)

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
        quality = min(convergence, consistency, heading, acceleration)
        return Verdict(quality, convergence, consistency, heading, acceleration, "; ".join(advice))
