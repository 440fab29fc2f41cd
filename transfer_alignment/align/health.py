"""Health and consistency tests of one error-state loop (align/loop.py), each returning
``(counter, reason)`` of a failure or None: the covariance itself (finite, positive variances,
symmetric), the innovations over time (divergence, condition (33)/(43) failing), and the
slave's gravity direction.  The counters are the ``filter_failures_<kind>`` and
``slave_frame_faults`` of the aligner's Robustness list (align/aligner.py)."""
from __future__ import annotations

from collections import deque

import numpy as np

from transfer_alignment.filters import kernels
from transfer_alignment.filters.base import contiguous

from .units import HALF_G

Failure = tuple[str, str]


def covariance_fault(x: np.ndarray, P: np.ndarray, max_asymmetry: float) -> Failure | None:
    """x or P not finite, P with a negative variance or not symmetric within
    ``max_asymmetry`` (of its largest variance); None when healthy."""
    finite, d_min, i_min, asym, d_max = kernels.covariance_summary(contiguous(x), contiguous(P))
    if not finite:
        return "filter_failures_non_finite", "filter state or P not finite"
    if d_min < 0.0:
        return ("filter_failures_not_positive",
                f"P has a negative variance ({d_min:.3g}, state {i_min})")
    asym /= max(d_max, 1e-300)
    if asym > max_asymmetry:
        return ("filter_failures_asymmetric", f"P not symmetric (|P - P^T| {asym:.3g} of "
                "the largest variance, beyond max_covariance_asymmetry)")
    return None


class Consistency:
    """The innovations of one filter over time: a divergence (mean NIS per measurement over
    ``divergence_window_s`` beyond ``divergence_nis``) or (33)/(43) failing on every update
    for ``max_positivity_failure_s``."""

    def __init__(self):
        #: stamps (s) and nis / m of the updates within the divergence window.
        self._nis_t: deque[float] = deque()
        self._nis_window: deque[float] = deque()
        self._t_updates0: float | None = None
        self._positivity_since: float | None = None

    def check(self, t: float, diag, p: dict, nis: float) -> Failure | None:
        """After the update at ``t`` (s) with the filter's ``diag`` (filters/base.py), under
        the parameters ``p``; ``nis``: the update's normalised innovation squared against the
        nominal R (:func:`innovation_statistics`), so that an adapted R cannot hide a divergence."""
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
        ts, w = self._nis_t, self._nis_window
        ts.append(t)
        w.append(nis / len(diag.innovation))
        while ts[0] <= t - window:
            ts.popleft()
            w.popleft()
        if self._t_updates0 is None:
            self._t_updates0 = t
        if t - self._t_updates0 < window:
            return None
        mean = sum(w) / len(w)
        if not mean <= threshold:
            return ("filter_failures_divergence", f"innovations {mean:.3g} times their "
                    f"expected size over {window:g} s (divergence_nis {threshold:g})")
        return None


def innovation_statistics(diag, H: np.ndarray, R: np.ndarray,
                          adapted: bool) -> tuple[np.ndarray, float]:
    """(S, NIS) of an update's ``diag`` with S = H P_used H^T + R for the nominal ``R`` (H and
    R in the filter's units), in one compiled call (:func:`.kernels.innovation_cov`): the
    NIS Delta^T S^-1 Delta against that S when the filter ``adapted`` R (numpy's solve where
    S is not positive definite), the filter's own otherwise."""
    d = contiguous(diag.innovation)
    S, nis = kernels.innovation_cov(contiguous(H), contiguous(diag.P_used), contiguous(R), d)
    if not adapted:
        return S, diag.normalised_innovation_sq
    if nis != nis:
        nis = float(d @ np.linalg.solve(S, d))
    return S, nis


class SlaveGravity:
    """The slave's mean specific force over ``frame_check_window_s`` pointing down in ENU
    (FRD data labelled FLU, a wrong mounting); windows start at ``t0`` (s)."""

    def __init__(self, t0: float):
        self._sum, self._n, self._t0 = 0.0, 0, t0

    def check(self, t: float, f_up: float, window: float) -> Failure | None:
        """One epoch at ``t`` (s) with the up component ``f_up`` (m/s^2, ENU) of its mean
        specific force; ``window`` s (0: no check)."""
        if window <= 0.0:
            return None
        self._sum += f_up
        self._n += 1
        if t - self._t0 < window:
            return None
        mean = self._sum / self._n
        self._sum, self._n, self._t0 = 0.0, 0, t
        if mean < -HALF_G:
            return ("slave_frame_faults", f"slave IMU specific force points down in ENU (up "
                    f"{mean:.2f} m/s^2 over {window:g} s): FRD data labelled FLU (slave_frd) "
                    "or a wrong mounting_rpy_deg?")
        return None
