"""The pairing of slave and master: the slave samples wait in a queue until the master covers
their stamp (or has gone stale), the master navigation buffer (align/sync.py) interpolates the
master to them, and a short history of master IMU rates gives the lever-arm term the master
rate at an epoch and the verdict's timing check the rate at the slave interval's midpoint, read
as ``master_imu_sampling`` declares the samples (nav/sampling.py; align/aligner.py: Time
order)."""
from __future__ import annotations

from collections import deque

from transfer_alignment.nav.sampling import value_at

from .sync import MasterAt, MasterBuffer
from .types import ImuSample

#: Slave samples held while waiting for the first master sample, s of data.
WAIT_QUEUE_S = 2.0
#: Master IMU rate samples kept for the lever-arm term, s of master time.
GYRO_HISTORY_S = 2.0


class Pairing:
    """Slave queue, master buffer and master rate history under the parameters ``p``
    (``master_latency_s``, ``master_imu_sampling``, ``master_timeout_s``: :attr:`timeout_s`,
    kept current by the caller)."""

    def __init__(self, p: dict):
        self.master = MasterBuffer(p["master_latency_s"], max_gap_s=p["master_timeout_s"])
        #: slave samples (FLU) waiting for the master, in stamp order.
        self.pending: deque[ImuSample] = deque()
        #: (time of validity s, body rate FLU rad/s) of the latest master IMU samples.
        self._master_gyro: deque[tuple[float, tuple[float, float, float]]] = deque()
        self.timeout_s = p["master_timeout_s"]
        self._sampling = p["master_imu_sampling"]
        #: the latest master rate's covariance (ImuSample.gyro_cov), None: not given.
        self.master_gyro_cov = None

    def set_timeout(self, timeout_s: float) -> None:
        """``master_timeout_s``: staleness of the master and of its rate, s."""
        self.timeout_s = timeout_s
        self.master.max_gap_s = timeout_s

    def add_master_gyro(self, t: float, gyro_flu: tuple[float, float, float],
                        cov=None) -> None:
        """A master IMU rate (FLU rad/s) stamped ``t`` (s, master clock, before the latency)
        with its covariance (FLU 9 values, (rad/s)^2, or None: :attr:`master_gyro_cov`)."""
        self.master_gyro_cov = cov
        hist = self._master_gyro
        t_valid = t - self.master.latency_s
        hist.append((t_valid, gyro_flu))
        while t_valid - hist[0][0] > GYRO_HISTORY_S:
            hist.popleft()

    def clear_master_gyro(self) -> None:
        self._master_gyro.clear()

    def drop_old_waiting(self) -> int:
        """Without any master: keep only the latest ``WAIT_QUEUE_S`` of slave samples; the
        number dropped."""
        pending, n = self.pending, 0
        while pending and pending[-1].t - pending[0].t > WAIT_QUEUE_S:
            pending.popleft()
            n += 1
        return n

    def pop_ready(self, delay_s: float) -> ImuSample | None:
        """The oldest queued slave sample when the master read at its stamp + ``delay_s`` (s)
        is covered or stale, and no master rate for it is still on its way; else None (also
        with no master at all: :meth:`drop_old_waiting`)."""
        pending = self.pending
        if not pending:
            return None
        latest = self.master.latest_t
        if latest is None:
            return None
        t = pending[0].t + delay_s
        timeout = self.timeout_s
        if t <= latest or t - latest > timeout:
            gyro = self._master_gyro
            if gyro and 0.0 < t - gyro[-1][0] <= timeout:
                return None  # the master rate of this stamp is still on its way
            return pending.popleft()
        return None

    def master_gyro_at(self, t: float, extrapolate: bool = False):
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
        if hist[i][0] - t > self.timeout_s:
            return None
        return value_at([hist[j] for j in range(max(i - 2, 0), i + 1)], t, self._sampling,
                        extrapolate)

    def timing_reference(self, t: float):
        """For the verdict's timing check: the master rate and its change at master time ``t``
        (s, the slave interval's midpoint; means extrapolated, :meth:`master_gyro_at`) and the
        latest master IMU interval (s); None before two master IMU samples or without a rate."""
        hist = self._master_gyro
        mid = self.master_gyro_at(t, extrapolate=True)
        if mid is None or len(hist) < 2:
            return None
        return mid[0], mid[1], hist[-1][0] - hist[-2][0]

    def pair(self, t: float, blocked: str) -> tuple[MasterAt | None, tuple | None]:
        """The master and its rate at master time ``t`` (s) for an epoch; (None, None) when
        ``blocked`` (the reason the master must not be used) or not covered."""
        m = None if blocked else self.master.at(t)
        gyro = None if m is None else self.master_gyro_at(t)
        return m, (None if gyro is None else gyro[0])

    def coast_reason(self, t: float, blocked: str) -> str:
        """Why there is no master for master time ``t`` (s): ``blocked``, none, stale, the
        slave late or a master gap."""
        buf = self.master
        if blocked or buf.latest_t is None:
            return blocked or "no master data"
        if t > buf.latest_t:
            return f"master data stale ({t - buf.latest_t:.2f} s old)"
        if t < buf.earliest_t:
            return (f"slave data {buf.earliest_t - t:.2f} s older than the master buffer "
                    "(the slave late)")
        return "master data stale: a gap in the master stream longer than master_timeout_s"
