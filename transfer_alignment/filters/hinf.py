"""The fixed-xi H-infinity filter, MODEL.md Eqs. 33, 36-42, split into update and predict.

The paper's recursion, with the prior P at the update:

- gain: K = P H^T (H P H^T + R)^-1 (Eqs. 37 and 41 are the same formula for the same P),
  x += K (z - H x) (Eq. 42);
- Y = (I - K H) P (Eq. 38); U = Y L^T (-xi^2 I + L Y L^T)^-1 L (Eq. 39);
- P_post = (I - U) Y, so that ``predict`` gives Eq. 40:
  Phi P Phi^T - Phi [(I - U) K H + U] P Phi^T + Qd = Phi P_post Phi^T + Qd.

By the matrix inversion lemma P_post = (P^-1 + H^T R^-1 H - xi^-2 L^T L)^-1 =
(Y^-1 - xi^-2 L^T L)^-1; it is computed as Y + B^T B with B = C^-1 L Y and C the Cholesky
factor of A = xi^2 I - L Y L^T, which is symmetric and positive definite by construction
(-U Y = Y L^T A^-1 L Y).

Existence condition (33), P^-1 + H^T R^-1 H - xi^-2 L^T L > 0, is checked on every update by
the Cholesky factorisation of A: by the two Schur complements of [[Y^-1, L^T], [L, xi^2 I]],
A > 0 exactly when (33) holds.  This avoids forming P^-1, which is badly conditioned in SI
units (latitude variances near 1e-13 rad^2 beside velocity variances near 1e-2 m^2/s^2).

Weighting L (Eq. 25, the estimated combination Z = L X).  The paper uses L = I.  In mixed SI
units xi then only bites on the states whose posterior variance is comparable to xi^2: with
xi = 1.89, xi^-2 = 0.28 is negligible beside the diagonal of Y^-1 for the misalignment angles
(1e4 rad^-2 and more), the accelerometer biases (1e5 s^4/m^2 and more), the gyro drifts
(1e10 s^2/rad^2) and position (1e12 rad^-2), and matters only for velocity (about 1e2 s^2/m^2).
``hinf_weighting='initial_std'`` uses L = diag(1 / sqrt(diag(P0))), so that L Y L^T is the
posterior relative to the initial uncertainty and xi acts on every state in the same,
dimensionless way.  An explicit (n,) array sets any non-negative diagonal; a zero weight leaves
a state out of the H-infinity cost.  That matters for states whose variance grows without bound
relative to P0 (in transfer alignment the position errors, which velocity matching barely
observes): with 'initial_std' they dominate lambda_max(L Y L^T), so a fixed xi soon violates
(33) and the adaptive xi of Eq. 51 runs into its upper bound.

Plain H-infinity does not compensate.  If (33) fails, the step does not produce a non-positive
P: it drops the -xi^-2 L^T L term for that step (P_post = Y, the Kalman posterior), reports
``positivity_failed`` and ``fallback = 'hinf_term_dropped'`` and counts both.
"""
from __future__ import annotations

import math

import numpy as np

from . import kernels
from .base import Filter, StepDiagnostics, contiguous, require_positive
from .kalman import kalman_step

#: Default fixed robustness factor, the paper's baseline (Section 5).
XI_PAPER = 1.89
#: Names accepted by ``hinf_weighting`` besides an explicit weight vector.
WEIGHTINGS = ("identity", "initial_std")


def resolve_l_weights(hinf_weighting, P0: np.ndarray) -> np.ndarray | None:
    """Diagonal of L (n,): None (L = I) for 'identity', 1/sqrt(diag(P0)) for 'initial_std', or
    the given non-negative finite vector; ValueError naming ``hinf_weighting`` otherwise."""
    n = P0.shape[0]
    if isinstance(hinf_weighting, str):
        if hinf_weighting == "identity":
            return None
        if hinf_weighting == "initial_std":
            return 1.0 / np.sqrt(np.diag(P0))
        raise ValueError(f"hinf_weighting must be one of {', '.join(WEIGHTINGS)} or a vector "
                         f"of {n} non-negative weights, got {hinf_weighting!r}")
    w = np.array(hinf_weighting, dtype=float).reshape(-1)
    if w.shape != (n,) or not np.all(np.isfinite(w)) or not np.all(w >= 0.0):
        raise ValueError(f"hinf_weighting must be a vector of {n} non-negative finite weights")
    return w


def hinf_posterior(Y: np.ndarray, xi: float, l_weights: np.ndarray | None) -> np.ndarray | None:
    """P_post = (I - U) Y = (Y^-1 - xi^-2 L^T L)^-1 (Eqs. 38-40) for L = diag(``l_weights``)
    (L = I when None), or None when condition (33) fails (xi^2 I - L Y L^T not positive
    definite).  xi = inf gives Y (the Kalman limit).  Exactly symmetric if Y is
    (:func:`.kernels.hinf_posterior`)."""
    ok, P_post = kernels.hinf_posterior(contiguous(Y), xi, ones_if_none(l_weights, len(Y)))
    return P_post if ok else None


def ones_if_none(l_weights: np.ndarray | None, n: int) -> np.ndarray:
    """The diagonal of L as a C-contiguous array: ``l_weights``, or ones (L = I) when None."""
    return np.ones(n) if l_weights is None else contiguous(l_weights)


class HInfFilter(Filter):
    """Fixed-xi H-infinity filter (Eqs. 36-42); see the module docstring for L and the
    fallback when (33) fails.

    ``xi`` > 0 (inf gives the Kalman filter); ``hinf_weighting``: 'identity' (L = I, the
    paper), 'initial_std' or an (n,) vector of non-negative weights.  Attribute ``l_weights`` is
    the diagonal of L, None for L = I.
    """

    name = "hinf"

    def __init__(self, x0, P0, xi: float = XI_PAPER, hinf_weighting="identity"):
        self.xi = require_positive("xi", xi, allow_inf=True)
        self._weighting = hinf_weighting
        super().__init__(x0, P0)

    def reset(self, x0, P0) -> None:
        """Restart from (``x0``, ``P0``); L is re-derived from ``P0`` for 'initial_std'."""
        super().reset(x0, P0)
        self.l_weights = resolve_l_weights(self._weighting, self.P)

    def update(self, z, H, R) -> StepDiagnostics:
        """Kalman gain from the prior P, then the H-infinity posterior matrix for ``predict``."""
        P = self.P
        s = kalman_step(self.x, P, z, H, R)
        P_post = hinf_posterior(s.Y, self.xi, self.l_weights)
        failed = P_post is None
        self.x, self.P = s.x, s.Y if failed else P_post
        return self._diagnostics(self.xi, math.nan, s.innovation, s.nis,
                                 positivity_failed=failed,
                                 fallback="hinf_term_dropped" if failed else "", P_used=P)
