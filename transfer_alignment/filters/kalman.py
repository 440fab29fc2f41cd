"""The Kalman filter (Joseph-form covariance update) and the Kalman measurement step that the
H-infinity filters share (their gain is the Kalman gain of the prior matrix, Eqs. 37, 41)."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from . import kernels
from .base import Filter, StepDiagnostics, contiguous


@dataclass(slots=True)
class KalmanStep:
    """Result of :func:`kalman_step`: posterior state ``x``, Joseph-form posterior matrix
    ``Y`` = (I - K H) P (Eq. 38), innovation z - H x_prior and its normalised square
    innovation^T S^-1 innovation."""

    x: np.ndarray
    Y: np.ndarray
    innovation: np.ndarray
    nis: float


def kalman_step(x: np.ndarray, P: np.ndarray, z: np.ndarray, H: np.ndarray,
                R: np.ndarray) -> KalmanStep:
    """Kalman measurement update of prior (``x``, ``P``) with ``z = H x + v``, cov(v) = ``R``.

    K = P H^T S^-1 with S = H P H^T + R (Eqs. 37, 41), x+ = x + K (z - H x) (Eq. 42) and the
    Joseph form Y = (I - K H) P (I - K H)^T + K R K^T, which equals (I - K H) P of Eq. 38 for
    this gain and stays symmetric positive definite under rounding (:func:`.kernels.kalman`).
    Raises ``numpy.linalg.LinAlgError`` if S is not positive definite (R not positive
    definite).
    """
    x, H = contiguous(x), contiguous(H)
    innovation = z - H @ x
    ok, xo, Y, nis = kernels.kalman(x, contiguous(P), innovation, H, contiguous(R))
    if not ok:
        raise np.linalg.LinAlgError("H P H^T + R is not positive definite (check R)")
    return KalmanStep(xo, Y, innovation, nis)


class KalmanFilter(Filter):
    """Standard linear Kalman filter; ``update`` is :func:`kalman_step` and P becomes Y."""

    name = "kf"

    def update(self, z, H, R) -> StepDiagnostics:
        """Kalman measurement update; diagnostics carry xi = inf and phi = nan."""
        P = self.P
        s = kalman_step(self.x, P, z, H, R)
        self.x, self.P = s.x, s.Y
        return self._diagnostics(self.xi, math.nan, s.innovation, s.nis, P_used=P)
