"""``master_averaging``: the match residual of a filter epoch as the mean over every master
sample within it, instead of the one master read at the epoch's stamp.

A 10 Hz update against a 50 Hz master otherwise uses one master sample in five.  Here the
slave navigation is read at each master sample's time of validity t_k within the epoch
(t_prev, t] (interpolated between the bracketing slave stamps: velocity linearly, attitude by
slerp; exact when the stamps coincide) and held; at the epoch each residual z_k is formed as
the epoch's own (:meth:`~.loop.ErrorStateLoop.averaged_residual`: lever arm with the master
rate at t_k, mounting), and the update uses their mean with the master's covariances divided
by their number N.

Assumptions, both documented with the parameter:

- the master's errors are white from sample to sample (independent noise per message), so the
  mean of N residuals has the master's covariance over N; the installation noise (flexure,
  vibration: correlated over the epoch) and the parameters' R are not divided;
- the residuals are read as of the epoch's stamp: the mean lags it by half the span of the
  samples (0.04 s for five at 50 Hz), which is not modelled.  With feedback on a rigid
  installation the residual's drift over that time (f x phi dt) is far below the noise of the
  mean; a fast state is not (a flexure of 0.1 deg at 1 rad/s moves 0.24 arcmin in 0.04 s), nor
  is the drift of an open-loop run: there the mean costs accuracy (test/test_model_options.py
  runs those cases with one master read per epoch).

For an INS master whose output errors are correlated from sample to sample (Schuler, filter
smoothing) the division overstates the information: set ``master_averaging`` false there.
"""
from __future__ import annotations

import numpy as np

from transfer_alignment.model import residuals

from .sync import slerp


class MasterAverage:
    """The running sum of one epoch's residuals and the slave navigation at the previous
    slave stamp (for the interpolation to master stamps between slave stamps)."""

    def __init__(self, t: float, q_rfu_enu: np.ndarray, v_enu: np.ndarray):
        #: True once a master sample fell between two slave stamps: from then on the slave
        #: navigation is kept at every stamp (:meth:`advance`), not only at the master's.
        self.interpolating = False
        self.restart(t, q_rfu_enu, v_enu)

    def restart(self, t: float, q_rfu_enu: np.ndarray, v_enu: np.ndarray) -> None:
        """A new epoch from the slave navigation at stamp ``t`` (s; after the feedback):
        quaternion xyzw RFU -> ENU, velocity ENU m/s."""
        self._prev = (t, q_rfu_enu, v_enu)
        #: (master sample, slave quaternion, slave velocity at its time) of this epoch.
        self.held: list[tuple] = []
        #: (master sample, its time, previous stamp's (t, q, v), stamp, row) of
        #: :meth:`hold_row`, waiting for :meth:`rows_fed`.
        self._waiting: list[tuple] = []

    @property
    def t_prev(self) -> float:
        """The previous slave stamp (s)."""
        return self._prev[0]

    def slave_at(self, t_k: float, t: float, q: np.ndarray, v: np.ndarray):
        """(q, v) of the slave navigation at ``t_k`` in [previous stamp, ``t``], from the
        previous slave stamp's and this one's (``t``, ``q``, ``v``); this one's when the
        previous stamp's was not kept (:meth:`skip`)."""
        if t_k < t:
            self.interpolating = True
        return _between(t_k, *self._prev, t, q, v)

    def observe(self, masters: list, d: float, t: float, j: int, sins) -> None:
        """The master samples ``masters`` (read at slave time + ``d``, s) since the previous
        slave stamp, at stamp ``t`` (s): held with the slave navigation at their time, that
        after row ``j`` of the strapdown's next integration when ``j >= 0``, else ``sins``'s
        (nav/strapdown.py, every row integrated)."""
        if observe_all((self,), masters, d, t, j):
            return
        q, v = sins.q, sins.v_enu
        for m in masters:
            self.hold(m, *self.slave_at(m.t - d, t, q, v))
        self.advance(t, q, v)

    def hold(self, m, q: np.ndarray, v: np.ndarray) -> None:
        """A master sample ``m`` of this epoch with the slave navigation at its time (the
        residual is formed at the epoch, when the master rates of its stamps have come)."""
        self.held.append((m, q, v))

    # The slave navigation not integrated yet (align/loop.py integrates the samples of an
    # epoch in one call): the stamps' navigation named by its row j of that call.
    def hold_row(self, m, t_k: float, t: float, j: int) -> None:
        """:meth:`hold` of ``m`` at ``t_k`` in [previous stamp, ``t``], the navigation at
        ``t`` that after row ``j`` of the strapdown's next integration (:meth:`rows_fed`)."""
        if t_k < t:
            self.interpolating = True
        self._waiting.append((m, t_k, self._prev, t, j))

    def advance_row(self, t: float, j: int) -> None:
        """:meth:`advance` to stamp ``t`` with the navigation after row ``j`` to come."""
        self._prev = (t, j, None)

    @property
    def waiting(self) -> bool:
        """True while a navigation named by its row is still to come."""
        return bool(self._waiting) or isinstance(self._prev[1], int)

    def rows_fed(self, q_rows: np.ndarray, v_rows: np.ndarray) -> None:
        """The strapdown's quaternion and velocity after each row of the integration the
        waiting samples named: they are held (in order) as :meth:`slave_at` and
        :meth:`hold` would have held them."""
        def nav(prev):
            t0, j, _ = prev
            return (t0, q_rows[j], v_rows[j]) if isinstance(j, int) else prev

        for m, t_k, prev, t, j in self._waiting:
            self.held.append((m, *_between(t_k, *nav(prev), t, q_rows[j], v_rows[j])))
        self._waiting = []
        self._prev = nav(self._prev)

    def mean_residual(self, rate_at, slave_rate, C_mount_flu: np.ndarray,
                      lever_arm_m: np.ndarray, nv: int, attitude: str, residual) -> np.ndarray:
        """The mean residual (``nv`` velocity rows, 3 attitude rows) of the held samples,
        formed now (model/residuals.py): each with the master rate ``rate_at(t_k)`` (the
        pairing's ``master_gyro_at``), ``slave_rate()`` where that is None (FLU rad/s), the
        mounting ``C_mount_flu`` and the lever arm (m, FLU); ``residual(m, q, v, rate)`` (the
        numpy residual of one) where the compiled one cannot be formed."""
        held = self.held
        n = len(held)
        masters, qs, vs = zip(*held)
        q_s, v_s = np.array(qs, dtype=float), np.array(vs, dtype=float)
        q_m = np.array([m.q_flu_enu for m in masters], dtype=float)
        v_m = np.array([m.v_enu for m in masters], dtype=float)
        w_m = np.empty((n, 3))
        own = None
        for k, m in enumerate(masters):
            rate = rate_at(m.t)
            if rate is None:
                own = slave_rate() if own is None else own
            w_m[k] = own if rate is None else rate[0]
        z = np.empty(nv + 3)
        if residuals.mean_residual(q_s, v_s, q_m, v_m, w_m, np.ascontiguousarray(C_mount_flu),
                                   np.ascontiguousarray(lever_arm_m, dtype=float), nv,
                                   attitude == "euler", z) < 0:
            return z
        return sum(residual(m, q, v, w) for (m, q, v), w in zip(held, w_m)) / n

    def skip(self, t: float) -> None:
        """Slave stamp ``t`` passed with no master sample and its navigation not read: a master
        sample before the next stamp is read at that stamp (once; :attr:`interpolating` then
        keeps every stamp)."""
        self._prev = (t, None, None)

    def advance(self, t: float, q: np.ndarray, v: np.ndarray) -> None:
        """The slave navigation at stamp ``t`` becomes the previous one."""
        self._prev = (t, q, v)


def observe_all(averages, masters: list, d: float, t: float, j: int) -> bool:
    """:meth:`MasterAverage.observe` of the same ``masters``, ``d``, ``t`` and ``j`` for each of
    ``averages`` (a bank's candidates reading the master at the same times, their rows
    integrated alike) in one step, when it needs none's own navigation: no master sample
    since their previous stamp (a skip), or the navigation named by row ``j >= 0``.  False,
    nothing done, otherwise (``j < 0`` with a sample or while interpolating; the averages not
    at the same previous stamp, or not all interpolating alike)."""
    first = averages[0]
    t0, interpolating = first._prev[0], first.interpolating
    for a in averages:
        if a._prev[0] != t0 or a.interpolating is not interpolating:
            return False
    if not masters and not interpolating:
        prev = (t, None, None)
        for a in averages:
            a._prev = prev
        return True
    if j < 0:
        return False
    for a in averages:
        for m in masters:
            a.hold_row(m, m.t - d, t, j)
        a.advance_row(t, j)
    return True


def _between(t_k: float, t0: float, q0, v0, t: float, q: np.ndarray, v: np.ndarray):
    """(q, v) at ``t_k`` in [``t0``, ``t``] between the navigation (``q0``, ``v0``) at ``t0``
    and (``q``, ``v``) at ``t``: slerp and linear; (``q``, ``v``) at or after ``t``, for an
    empty interval or without the first (``q0`` None)."""
    if q0 is None or t - t0 <= 0.0 or t_k >= t:
        return q, v
    u = max((t_k - t0) / (t - t0), 0.0)
    return slerp(q0, q, u), (1.0 - u) * v0 + u * v
