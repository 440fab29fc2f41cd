"""The filters' matrix steps as they were in numpy (LAPACK Cholesky, triangular inverse and
symmetric eigenvalues, BLAS products): the reference that test_filters.py compares the
compiled kernels of ``transfer_alignment.filters.kernels`` against (same equations, other order
of the sums, so the two agree to rounding).

:func:`use_reference` swaps them into the filter modules, so that a whole filter (or an
aligner) runs on the reference."""
from __future__ import annotations

import math

import numpy as np
from scipy.linalg import lapack

from transfer_alignment.filters import adaptive_hinf, base, hinf, kernels
from transfer_alignment.filters import kalman as kalman_module
from transfer_alignment.filters.noise_adaptation import RHO_MAX


def cholesky_lower(A):
    c, info = lapack.dpotrf(A, lower=1, clean=1)
    if info != 0 or not math.isfinite(c[-1, -1]):
        return None
    return c


def symmetrise(A):
    return 0.5 * (A + A.T)


def predict(x, P, Phi, Qd):
    """(Phi x, sym(Phi P Phi^T + Qd))."""
    return Phi @ x, symmetrise(Phi @ P @ Phi.T + Qd)


def kalman(x, P, innovation, H, R):
    """Kalman step with the Joseph form and Cholesky solves of S, for the prior innovation
    z - H x: (x+, Y, nis), or None when S = H P H^T + R is not positive definite."""
    HP = H @ P
    c = cholesky_lower(HP @ H.T + R)
    if c is None:
        return None
    sol = lapack.dpotrs(c, np.concatenate((HP, innovation[:, None]), axis=1), lower=1)[0]
    K = sol[:, :-1].T
    w = sol[:, -1]
    IKH = np.eye(len(x)) - K @ H
    Y = symmetrise(IKH @ P @ IKH.T + K @ R @ K.T)
    return x + K @ innovation, Y, float(innovation @ w)


def weighted(Y, l_weights):
    """(L Y, L Y L^T)."""
    if l_weights is None:
        return Y, Y
    LY = Y * l_weights[:, None]
    return LY, LY * l_weights


def hinf_posterior(Y, xi, l_weights):
    """Y + B^T B, B = C^-1 L Y, C C^T = xi^2 I - L Y L^T; None when that is not PD."""
    if math.isinf(xi):
        return Y
    LY, LYL = weighted(Y, l_weights)
    A = -LYL
    A.flat[::A.shape[0] + 1] += xi * xi
    c = cholesky_lower(A)
    if c is None:
        return None
    B = lapack.dtrtri(c, lower=1)[0] @ LY
    return Y + B.T @ B


def lambda_max(Y, l_weights):
    """Largest eigenvalue of L Y L^T (LAPACK dsyevd)."""
    return lapack.dsyevd(weighted(Y, l_weights)[1], compute_v=0)[0][-1]


class _Kernels:
    """Stand-in for ``transfer_alignment.filters.kernels`` with the reference functions (and
    their calling conventions)."""

    predict = staticmethod(predict)
    lambda_max = staticmethod(lambda_max)
    WEIGHT_MATRIX = kernels.WEIGHT_MATRIX

    @staticmethod
    def adaptive_step(x, P, *args):
        """Always 'take the general path': the adaptive filter's steps one by one."""
        return 3, x, P, math.nan, math.nan, math.nan, 0, P

    @staticmethod
    def kalman(x, P, nu, H, R):
        r = kalman(x, P, nu, H, R)
        return (False, x, P, math.nan) if r is None else (True, *r)

    @staticmethod
    def hinf_posterior(Y, xi, lw):
        P = hinf_posterior(Y, xi, lw)
        return (False, Y) if P is None else (True, P)


def sage_husa(est, innovation, HPHt, R0):
    """``SageHusaR.adapt`` of the estimator ``est`` (a fresh ``SimpleNamespace(k=0, r=None,
    c0=None, c1=None, e_prev=None)`` before the first update) with its ``memory``, ``gate``,
    ``ceiling`` and ``colour``, as it was in numpy; returns R_hat."""
    d0 = np.diag(R0).copy()
    hph = np.diag(HPHt)
    r_prev = d0 if est.r is None else np.maximum(est.r, d0)
    e2 = np.minimum(np.square(innovation), est.gate ** 2 * (hph + r_prev))
    sample = e2 - hph
    b = math.exp(-1.0 / est.memory)
    est.k += 1
    d = (1.0 - b) / (1.0 - b ** est.k)
    e = np.sign(innovation) * np.sqrt(e2)
    if est.r is None:
        est.r, est.c0 = sample, e2
    else:
        est.r = (1.0 - d) * est.r + d * sample
        est.c0 = (1.0 - d) * est.c0 + d * e2
    if est.e_prev is not None:
        lag = e * est.e_prev
        est.c1 = lag if est.c1 is None else (1.0 - d) * est.c1 + d * lag
    est.e_prev = e
    est.r = np.clip(est.r, 0.0, est.ceiling * d0)
    if not est.colour or est.c1 is None:
        rho = np.zeros_like(est.r)
    else:
        with np.errstate(invalid="ignore", divide="ignore"):
            rho = np.clip(np.where(est.c0 > 0.0, est.c1 / est.c0, 0.0), 0.0, RHO_MAX)
    v = est.r * (1.0 + rho) / (1.0 - rho)
    R = np.array(R0, dtype=float, copy=True)
    R.flat[::R.shape[0] + 1] += np.maximum(v - d0, 0.0)
    return R


def use_reference(monkeypatch) -> None:
    """Make the filter modules use the reference instead of the kernels (for the test)."""
    for module in (base, kalman_module, hinf, adaptive_hinf):
        monkeypatch.setattr(module, "kernels", _Kernels)
