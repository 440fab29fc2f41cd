"""The master buffer: time-ordered master navigation samples, interpolated to slave stamps.

``message_filters`` is not available on PyPI, and an approximate-time pairing would be wrong
for a 200 Hz slave against a 10-50 Hz master anyway: the slave's stamp is the time of validity,
so the master is interpolated to it (attitude by slerp, velocity and position linearly; the
covariances of the messages linearly, :func:`_blend`).
Master stamps are shifted by the configured latency first (``t_valid = stamp - latency``).
"""
from __future__ import annotations

import bisect
import math

import numpy as np

from .types import MasterNavSample


#: The master interpolated to a time of validity: the same fields as a master sample.
MasterAt = MasterNavSample


def slerp(q0: np.ndarray, q1: np.ndarray, u: float) -> np.ndarray:
    """Spherical interpolation of unit quaternions (xyzw) at fraction ``u`` in [0, 1]."""
    d = float(q0 @ q1)
    if d < 0.0:
        q1, d = -q1, -d
    if d > 0.9995:
        q = q0 + u * (q1 - q0)
    else:
        a = math.acos(d)
        s = math.sin(a)
        q = (math.sin((1.0 - u) * a) / s) * q0 + (math.sin(u * a) / s) * q1
    return q / math.sqrt(float(q @ q))


class MasterBuffer:
    """Master samples in stamp order over a sliding window of ``window_s`` seconds."""

    def __init__(self, latency_s: float = 0.0, window_s: float = 10.0,
                 max_gap_s: float = math.inf):
        self.latency_s = latency_s
        self.window_s = window_s
        #: never interpolate across master samples further apart than this (s).
        self.max_gap_s = max_gap_s
        self._t: list[float] = []
        self._samples: list[MasterNavSample] = []
        #: latest time of validity held (s), None if empty.
        self.latest_t: float | None = None

    def __len__(self) -> int:
        return len(self._t)

    def clear(self) -> None:
        self._t.clear()
        self._samples.clear()
        self.latest_t = None

    @property
    def earliest_t(self) -> float | None:
        return self._t[0] if self._t else None

    def add(self, sample: MasterNavSample) -> str:
        """Insert a sample; returns '' or the reason it was refused ('duplicate stamp',
        'out of order')."""
        t = sample.t - self.latency_s
        times, latest = self._t, self.latest_t
        if latest is not None:
            if t == latest:
                return "duplicate stamp"
            if t < latest:
                return "out of order"
        times.append(t)
        self._samples.append(sample)
        self.latest_t = t
        if times[0] < t - self.window_s:
            cut = bisect.bisect_left(times, t - self.window_s)
            del times[:cut]
            del self._samples[:cut]
        return ""

    def covers(self, t: float) -> bool:
        """True when ``t`` lies within the held samples (interpolation possible)."""
        return bool(self._t) and self._t[0] <= t <= self._t[-1]

    def within(self, t0: float, t1: float) -> list[MasterAt]:
        """The samples held with a time of validity in (``t0``, ``t1``] (s), in order."""
        times = self._t
        i = bisect.bisect_right(times, t0)
        j = bisect.bisect_right(times, t1, i)
        return [self.at(t) for t in times[i:j]] if j > i else []

    def at(self, t: float) -> MasterAt | None:
        """The master interpolated to ``t`` (time of validity, s); None if not covered or if
        the bracketing samples are more than ``max_gap_s`` apart."""
        if not self.covers(t):
            return None
        i = bisect.bisect_left(self._t, t)
        if self._t[i] == t:
            s = self._samples[i]
            return MasterAt(t, np.asarray(s.q_flu_enu, float), np.asarray(s.v_enu, float),
                            s.lat, s.lon, s.h, s.att_cov_enu, s.vel_cov_enu)
        t0, t1 = self._t[i - 1], self._t[i]
        if t1 - t0 > self.max_gap_s:
            return None
        s0, s1 = self._samples[i - 1], self._samples[i]
        u = (t - t0) / (t1 - t0)
        q = slerp(np.asarray(s0.q_flu_enu, float), np.asarray(s1.q_flu_enu, float), u)
        v = (1.0 - u) * np.asarray(s0.v_enu, float) + u * np.asarray(s1.v_enu, float)
        return MasterAt(t, q, v, s0.lat + u * (s1.lat - s0.lat),
                        s0.lon + u * (s1.lon - s0.lon), s0.h + u * (s1.h - s0.h),
                        _blend(s0.att_cov_enu, s1.att_cov_enu, u),
                        _blend(s0.vel_cov_enu, s1.vel_cov_enu, u))


def _blend(c0, c1, u: float):
    """The covariance of an interpolated value as the messages give it: (1 - u) c0 + u c1 (the
    message's own where both agree; not reduced by the averaging), None unless both given."""
    if c0 is None or c1 is None:
        return None
    return (1.0 - u) * np.asarray(c0, float) + u * np.asarray(c1, float)
