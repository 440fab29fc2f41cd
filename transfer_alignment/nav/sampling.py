"""IMU sample timing: what a sample at stamp ``t_k`` means, and the strapdown's input from it.

Two conventions (parameters ``slave_imu_sampling``, ``master_imu_sampling``):

- ``mean``: the angular rate and specific force are the averages over ``(t_{k-1}, t_k]``
  (increments divided by the interval), the strapdown's own input;
- ``instantaneous``: the values at ``t_k`` (REP-145 drivers, most MEMS and FOG units).

:class:`IntervalMeans` turns either into the strapdown's input. Instantaneous samples give the
mean over ``(t_{k-1}, t_k]`` of the quadratic through the samples at ``t_{k-2}, t_{k-1}, t_k``
(unequal intervals allowed; the trapezoid for the first interval of a run). For equal
intervals the weights are ``(-1, 8, 5) / 12``: third-order accurate (error ``T^3 w''' / 24`` in
the mean), centred on the interval (their centroid is its midpoint, so there is no delay) and
causal, so no sample of delay is added; a cubic through ``t_{k+1}`` would gain one order at the
cost of a sample of latency on every output, which the flight dynamics (and the 1.3 % / 0.5 %
amplitude error of the trapezoid / this quadratic at 20 Hz vibration sampled at 200 Hz) do not
justify. Reading instantaneous samples as means instead shifts the whole motion half a sample
early.

The strapdown's coning and sculling terms are built from its successive means (exact for rates
linear across its two intervals, nav/strapdown.py); fed with the means of the polynomial, they are
the corrections of that polynomial to the strapdown's own order, as for a mean-sampling IMU.

:func:`value_at` reads the rate at an instant from a short history of samples (the lever-arm
term omega x r, the verdict's timing check): instantaneous samples interpolated linearly
between the stamps around it, means interpolated between their interval midpoints (beyond the
latest one, extrapolated by at most half an interval, or for the lever-arm term the mean of the
interval holding the instant, as before the option: never beyond the data).
"""
from __future__ import annotations

MODES = ("mean", "instantaneous")


class IntervalMeans:
    """One IMU stream's samples -> means over the interval ending at each stamp.

    :meth:`start` takes the first sample of a run (it has no interval), :meth:`mean` each later
    one and returns ``(gyro, accel)`` as tuples, the means over ``(t_prev, t]`` in the units and
    axes of the input (:meth:`row`: the same as one row with the stamp)."""

    __slots__ = ("_inst", "_t1", "_y1", "_t0", "_y0")

    def __init__(self, mode: str):
        if mode not in MODES:
            raise ValueError(f"IMU sampling must be one of {', '.join(MODES)}, not {mode!r}")
        self._inst = mode == "instantaneous"
        self._t1 = self._y1 = self._t0 = self._y0 = None

    def start(self, t: float, gyro, accel) -> None:
        """Begin a run at sample ``t`` (s); the previous samples are forgotten."""
        self._t1, self._y1 = float(t), (*gyro, *accel)
        self._t0 = self._y0 = None

    def row(self, t: float, gyro, accel) -> tuple:
        """``(t, gyro mean (3), accel mean (3))`` over (t_prev, t] of the sample at ``t`` (s),
        which must follow the previous one: the strapdown's input row (nav/strapdown.py
        ``Strapdown.feed``)."""
        if not self._inst:
            return (t, *gyro, *accel)
        t1, y1 = self._t1, self._y1
        g0, g1, g2 = gyro
        a0, a1, a2 = accel
        y2 = (g0, g1, g2, a0, a1, a2)
        b0, b1, b2, b3, b4, b5 = y1
        h = t - t1
        # Element by element (unrolled: the per-sample path) the trapezoid or the quadratic.
        if self._t0 is None:
            out = (t, 0.5 * (b0 + g0), 0.5 * (b1 + g1), 0.5 * (b2 + g2), 0.5 * (b3 + a0),
                   0.5 * (b4 + a1), 0.5 * (b5 + a2))
        else:
            h1 = t1 - self._t0
            w0 = -h * h / (6.0 * h1 * (h1 + h))
            w1 = (h + 3.0 * h1) / (6.0 * h1)
            w2 = (2.0 * h + 3.0 * h1) / (6.0 * (h + h1))
            c0, c1, c2, c3, c4, c5 = self._y0
            out = (t, w0 * c0 + w1 * b0 + w2 * g0, w0 * c1 + w1 * b1 + w2 * g1,
                   w0 * c2 + w1 * b2 + w2 * g2, w0 * c3 + w1 * b3 + w2 * a0,
                   w0 * c4 + w1 * b4 + w2 * a1, w0 * c5 + w1 * b5 + w2 * a2)
        self._t0, self._y0, self._t1, self._y1 = t1, y1, float(t), y2
        return out

    def mean(self, t: float, gyro, accel):
        """Means (gyro (3,), accel (3,)) over (t_prev, t] of the sample at ``t`` (s): the
        tuples of :meth:`row`."""
        r = self.row(t, gyro, accel)
        return r[1:4], r[4:7]


def value_at(history, t: float, mode: str, extrapolate: bool = True):
    """The value (tuple) at instant ``t`` (s) from ``history``, a sequence of ``(stamp, value)``
    in stamp order whose last stamp is at or after ``t`` (the sample whose interval holds
    ``t`` has come), with the slope (per s) used, ``(value, slope)``; too short a history gives the
    nearest sample and a zero slope. ``extrapolate`` False: means beyond the latest midpoint
    give the latest mean (the interval holding ``t``) instead."""
    i = len(history) - 1
    while i > 0 and history[i - 1][0] >= t:
        i -= 1
    # i: the first sample at or after t (its interval holds t).
    need = 1 if mode == "instantaneous" else 2
    if i < need:
        y = history[i][1]
        return tuple(y), tuple(0.0 for _ in y)
    if mode == "instantaneous":
        (t0, y0), (t1, y1) = history[i - 1], history[i]
    else:
        # Means belong to their interval midpoints: t lies between the midpoints of intervals
        # i - 1 and i, or at most half an interval beyond the latter.
        t0 = 0.5 * (history[i - 2][0] + history[i - 1][0])
        t1 = 0.5 * (history[i - 1][0] + history[i][0])
        y0, y1 = history[i - 1][1], history[i][1]
        if t > t1 and not extrapolate:
            return tuple(y1), tuple(0.0 for _ in y1)
    k = 1.0 / (t1 - t0)
    slope = tuple((b - a) * k for a, b in zip(y0, y1))
    return tuple(b + s * (t - t1) for b, s in zip(y1, slope)), slope
