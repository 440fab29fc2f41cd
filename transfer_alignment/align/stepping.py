"""The slave samples of the current filter epoch as the strapdown's input rows: each sample's
stamp with its means over the interval ending there (``slave_imu_sampling``, nav/sampling.py),
in FLU, before the bias compensation.

The rows depend only on the samples, so they are formed once for every loop that steps the
same stamps: a :class:`~.loop.ErrorStateLoop` owns its :class:`SlaveRows`, the candidates of a
bank share one (align/bank.py), and each candidate's strapdown integrates the same rows with
its own compensation when its epoch is due or its navigation is read (the loop keeps how many
of the current rows it has integrated)."""
from __future__ import annotations

from transfer_alignment.nav.sampling import IntervalMeans

from .types import ImuSample


class SlaveRows:
    """The rows since the latest epoch of the slave samples after ``s`` (the first of the run,
    which has no interval), read as ``sampling`` (nav/sampling.py MODES) declares them."""

    __slots__ = ("rows", "t_prev", "last_dt", "_latest", "_means")

    def __init__(self, sampling: str, s: ImuSample):
        self._means = IntervalMeans(sampling)
        self._means.start(s.t, s.gyro_flu, s.accel_flu)
        #: (t s, rate FLU rad/s, specific force FLU m/s^2) of each sample since
        #: :meth:`restart`, the interval means (replaced by a new list, never emptied).
        self.rows: list[tuple] = []
        #: stamp (s) and interval (s; 0 before the first) of the latest sample.
        self.t_prev, self.last_dt = s.t, 0.0
        self._latest = s

    def add(self, s: ImuSample, t_epoch: float, rate_hz: float) -> bool:
        """The sample ``s`` (after :attr:`t_prev`) as a row; True when a filter epoch at
        ``rate_hz`` (Hz) after the one at ``t_epoch`` (s) is due at its stamp."""
        t = s.t
        dt = t - self.t_prev
        self.rows.append(self._means.row(t, s.gyro_flu, s.accel_flu))
        self.last_dt, self.t_prev, self._latest = dt, t, s
        return t - t_epoch >= 1.0 / rate_hz - 0.25 * dt

    @property
    def cov(self) -> tuple:
        """The latest sample's (gyro, accel) covariances (ImuSample)."""
        s = self._latest
        return s.gyro_cov, s.accel_cov

    def restart(self) -> None:
        """The rows of a new epoch (every loop stepping them has integrated the previous)."""
        self.rows = []
