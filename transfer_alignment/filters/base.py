"""The interface shared by the Kalman, H-infinity and adaptive compensation H-infinity filters.

Pure linear algebra on a state vector ``x`` (n,) and its matrix ``P`` (n, n); no navigation.
The discrete model is ``x_k = Phi x_{k-1} + w``, ``z_k = H x_k + v`` with ``Qd`` and ``R`` the
(already discretised) process and measurement noise matrices (MODEL.md Eqs. 23-24, 36).

A filter step is ``predict(Phi, Qd)`` followed by ``update(z, H, R)``; ``update`` returns a
:class:`StepDiagnostics`.  For the H-infinity filters ``P`` is the matrix of the Riccati
recursion (Eq. 40), which bounds rather than equals the error covariance.

Positive definiteness is always tested by Cholesky factorisation (LAPACK ``dpotrf``), never by
eigenvalue signs; inverses are applied by triangular or Cholesky solves.  The matrix work of
every step runs in the compiled kernels of :mod:`.kernels`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from . import kernels
from .lapack import dpotrf as _potrf
from .lapack import dtrtri as _trtri

#: Keys of the cumulative event counters in :attr:`StepDiagnostics.counts`: measurement
#: updates; updates where (33)/(43) failed; updates that used the compensated P_cp; updates that
#: took a fallback; updates where xi was clipped to xi_min / xi_max.
COUNT_KEYS = ("updates", "positivity_failures", "compensations", "fallbacks", "xi_min_hits",
              "xi_max_hits")


@dataclass(slots=True)
class StepDiagnostics:
    """What one measurement update did.

    ``xi``: robustness factor in use (inf for the Kalman filter; on a fallback step the value
    the H-infinity term would have used); ``phi``: adaptation
    coefficient of Eq. 52 (nan where not applicable); ``innovation``: z - H x_prior (m,);
    ``normalised_innovation_sq``: innovation^T S^-1 innovation with S = H P_used H^T + R;
    ``positivity_failed``: condition (33)/(43) failed for the prior P and the xi checked;
    ``compensated``: the adaptive filter replaced P by P_cp (Eqs. 44-48); ``fallback``: '' or
    the name of the safe step taken instead (see the filter classes); ``xi_bound_active``:
    '', 'min' or 'max'; ``counts``: cumulative counters (keys :data:`COUNT_KEYS`) after this
    update; ``P_used``: the a-priori matrix that produced the gain (the prior P, or P_cp when
    compensated) -- a reference, do not modify it.
    """

    xi: float
    phi: float
    innovation: np.ndarray
    normalised_innovation_sq: float
    positivity_failed: bool
    compensated: bool
    fallback: str
    xi_bound_active: str
    counts: dict
    P_used: np.ndarray


def cholesky_lower(A: np.ndarray) -> np.ndarray | None:
    """Lower Cholesky factor of the symmetric matrix ``A`` (only its lower triangle is read), or
    None if ``A`` is not positive definite or the factor is not finite."""
    c, info = _potrf(A, lower=1, clean=1)
    # a non-finite entry of A propagates into the last diagonal element of the factor
    if info != 0 or not math.isfinite(c[-1, -1]):
        return None
    return c


def tri_inv_lower(c: np.ndarray) -> np.ndarray:
    """Inverse of the lower triangular ``c`` (LAPACK ``dtrtri``).  Used instead of multi-column
    triangular solves, which OpenBLAS may run multi-threaded even at n = 12, at a large cost
    in latency on a loaded machine."""
    return _trtri(c, lower=1)[0]


def contiguous(a) -> np.ndarray:
    """``a`` as a C-contiguous float64 array (no copy when it is one): what the kernels of
    :mod:`.kernels` take."""
    return np.ascontiguousarray(a, dtype=float)


def symmetrise(A: np.ndarray) -> np.ndarray:
    """(A + A^T) / 2."""
    return 0.5 * (A + A.T)


def require_positive(name: str, value: float, allow_inf: bool = False) -> float:
    """``value`` as float if it is > 0 (and finite unless ``allow_inf``), else ValueError
    naming the parameter ``name``."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {value!r}") from None
    if not (v > 0.0) or (math.isinf(v) and not allow_inf):
        raise ValueError(f"{name} must be > 0{'' if allow_inf else ' and finite'}, got {value!r}")
    return v


class Filter:
    """Common state and bookkeeping of the three filters; subclasses implement ``update``."""

    name = ""
    #: Robustness factor in use (inf: the Kalman filter).
    xi = math.inf

    def __init__(self, x0, P0):
        self.reset(x0, P0)

    def reset(self, x0, P0) -> None:
        """Restart from state ``x0`` (n,) and matrix ``P0`` (n, n, symmetric positive definite);
        zero the event counters."""
        x = np.array(x0, dtype=float).reshape(-1)
        P = np.array(P0, dtype=float)
        n = x.size
        if n == 0 or not np.all(np.isfinite(x)):
            raise ValueError(f"x0 must be a non-empty finite vector, got shape {x.shape}")
        if P.shape != (n, n):
            raise ValueError(f"P0 must have shape ({n}, {n}), got {P.shape}")
        if not np.all(np.isfinite(P)) or np.abs(P - P.T).max() > 1e-9 * np.abs(P).max():
            raise ValueError("P0 must be finite and symmetric")
        if cholesky_lower(P) is None:
            raise ValueError("P0 must be positive definite")
        self.x = x
        self.P = symmetrise(P)
        self._counts = dict.fromkeys(COUNT_KEYS, 0)

    @property
    def n(self) -> int:
        """State dimension."""
        return self.x.size

    @property
    def std(self) -> np.ndarray:
        """Square roots of the diagonal of P (state units)."""
        return np.sqrt(np.diag(self.P))

    @property
    def counts(self) -> dict:
        """Cumulative event counters (a copy)."""
        return dict(self._counts)

    def predict(self, Phi: np.ndarray, Qd: np.ndarray) -> None:
        """Time update (Eq. 36 and the last two terms of Eq. 40): x = Phi x,
        P = Phi P Phi^T + Qd, with ``Qd`` already discretised over the step; the result
        symmetric (:func:`.kernels.predict`)."""
        self.x, self.P = kernels.predict(contiguous(self.x), contiguous(self.P),
                                         contiguous(Phi), contiguous(Qd))

    def update(self, z: np.ndarray, H: np.ndarray, R: np.ndarray) -> StepDiagnostics:
        """Measurement update with measurement ``z`` (m,), matrix ``H`` (m, n) and noise ``R``
        (m, m, positive definite)."""
        raise NotImplementedError

    def correct_states(self, states=None) -> np.ndarray:
        """Feedback bookkeeping: return the current estimates of ``states`` (index sequence,
        boolean mask of length n, or None for all) as a length-n vector (zero elsewhere) and set
        those entries of x to zero.  Call it after applying the estimates to the navigation
        solution; P is unchanged (feeding back an estimate does not change its uncertainty)."""
        idx = slice(None) if states is None else np.asarray(states)
        fed = np.zeros_like(self.x)
        fed[idx] = self.x[idx]
        self.x[idx] = 0.0
        return fed

    def _diagnostics(self, xi: float, phi: float, innovation: np.ndarray, nis: float,
                     positivity_failed: bool = False, compensated: bool = False,
                     fallback: str = "", xi_bound_active: str = "",
                     P_used: np.ndarray | None = None) -> StepDiagnostics:
        c = self._counts
        c["updates"] += 1
        c["positivity_failures"] += positivity_failed
        c["compensations"] += compensated
        c["fallbacks"] += bool(fallback)
        c["xi_min_hits"] += xi_bound_active == "min"
        c["xi_max_hits"] += xi_bound_active == "max"
        return StepDiagnostics(xi, phi, innovation, nis, positivity_failed, compensated,
                               fallback, xi_bound_active, dict(c), P_used)
