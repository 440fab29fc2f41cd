"""The alignment's state machine and verdict: WAITING -> ALIGNING <-> ALIGNED, DEGRADED while
the filter coasts, FREE_INERTIAL after ``align_duration_s``, FAILED on a failed health test
(align/aligner.py: Robustness), each with the reason; and the verdict of the manoeuvres so
far (align/verdict.py), from the running loop's standard deviations."""
from __future__ import annotations

import numpy as np

from .events import EventLog
from .types import AlignmentState
from .units import ARCMIN, DEG_H
from .verdict import Verdict, VerdictMonitor


def _criteria(sd: np.ndarray, layout) -> tuple[float, float, float]:
    """Level and yaw misalignment and largest gyro drift standard deviations (rad, rad, rad/s)
    from ``sd`` (SI, the states of ``layout``, model/augmented.py)."""
    sd_phi = sd[layout.attitude]
    return max(sd_phi[0], sd_phi[1]), sd_phi[2], max(sd[layout.gyro_drift])


class AlignmentMachine:
    """:attr:`state` and :attr:`reason` of one alignment; :meth:`restart` starts it over."""

    def __init__(self, log: EventLog):
        self.log = log
        self.restart("started", AlignmentState.WAITING)

    def restart(self, reason: str, state: AlignmentState) -> None:
        """Back to ``state`` (WAITING or FAILED) with ``reason``, the verdict started over."""
        self.state = state
        #: why the state is what it is ('' when ALIGNED / FREE_INERTIAL; when ALIGNING, why
        #: ALIGNED is withheld, if it is).
        self.reason = self.restart_reason = reason
        self._verdict = VerdictMonitor()
        self._last_verdict: Verdict | None = None
        self._aligned_since: float | None = None

    def started(self) -> None:
        """A loop started from the master: ALIGNING."""
        self.state = AlignmentState.ALIGNING
        self.reason = ""
        self.log.count("initialisations")

    def coasted(self, t: float, reason: str) -> None:
        """An epoch at ``t`` (s) without update: DEGRADED with why."""
        if self.state != AlignmentState.DEGRADED:
            self.log.event("degraded_episodes", reason, t)
        self.state = AlignmentState.DEGRADED
        self.reason = reason
        self.log.count("epochs_coasted")

    def updated(self, t: float, sd: np.ndarray, layout, p: dict) -> None:
        """After an update at ``t`` (s) with the standard deviations ``sd`` (SI, the loop's
        states, laid out by ``layout``): ALIGNING -> ALIGNED when the misalignment and gyro
        drift stay below their thresholds and the innovations consistent with the filter's
        matrix (the verdict's window test, VerdictMonitor.consistent) for ``aligned_hold_s``;
        back to ALIGNING when they do not.  Converged but inconsistent: ALIGNING with the
        reason."""
        level, yaw, gyro = _criteria(sd, layout)
        converged = (level < p["aligned_level_std_arcmin"] * ARCMIN
                     and yaw < p["aligned_yaw_std_arcmin"] * ARCMIN
                     and gyro < p["aligned_gyro_std_deg_h"] * DEG_H)
        ok = converged and self._verdict.consistent
        self.reason = ""
        if converged and not ok:
            self.reason = (f"ALIGNED withheld: innovations {self._verdict.nis_ratio:.1f}x their "
                           "expected size (check lever arm, latency, mounting and noise)")
        if not ok:
            self._aligned_since = None
            self.state = AlignmentState.ALIGNING
        else:
            if self._aligned_since is None:
                self._aligned_since = t
            self.state = (AlignmentState.ALIGNED if t - self._aligned_since >= p["aligned_hold_s"]
                          else AlignmentState.ALIGNING)

    def epoch(self, t: float, yaw_rad: float, f_enu, nis: float, m: int) -> None:
        """A healthy filter epoch for the verdict (VerdictMonitor.add)."""
        self._verdict.add(t, yaw_rad, f_enu, nis, m)

    def rates(self, d_rate, master_rate_change, dt_slave: float, dt_master: float) -> None:
        """An epoch's slave-minus-master rate for the verdict's timing check
        (VerdictMonitor.add_rates; the loop's Epoch.rates)."""
        self._verdict.add_rates(d_rate, master_rate_change, dt_slave, dt_master)

    def free_inertial(self) -> None:
        self.state = AlignmentState.FREE_INERTIAL
        self.reason = ""
        self.log.count("free_inertial_entered")

    def failed(self, reason: str) -> None:
        self.state, self.reason = AlignmentState.FAILED, reason

    def verdict(self, sd: np.ndarray, layout, p: dict) -> Verdict:
        """The verdict from the standard deviations ``sd`` (SI, laid out by ``layout``); kept
        once free-inertial."""
        if self.state != AlignmentState.FREE_INERTIAL or self._last_verdict is None:
            level, yaw, gyro = _criteria(sd, layout)
            self._last_verdict = self._verdict.verdict(level / ARCMIN, yaw / ARCMIN,
                                                       gyro / DEG_H, p)
        return self._last_verdict
