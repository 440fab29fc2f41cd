"""The filters' matrix work compiled with numba: time update, Kalman measurement step,
H-infinity posterior and lambda_max of Eq. 51, each one call from Python on C-contiguous float64
arrays (n = 12...24 states, m = 5...6 measurements: a numpy expression costs more in call
overhead than in arithmetic at these sizes).

The equations are those of :mod:`.kalman`, :mod:`.hinf` and :mod:`.adaptive_hinf`, whose
docstrings give them; test/reference_filters.py keeps the numpy implementation they replaced,
which test_filters.py compares them with (they agree to rounding: the order of the sums
differs from BLAS's).  Positive definiteness is tested by the Cholesky factorisation itself
(a pivot not > 0, or not finite, fails it).

Compiled at import for fixed signatures and cached on disk (``cache=True``) like
:mod:`transfer_alignment.nav.strapdown`: in ``__pycache__/`` beside this file, or numba's
user-wide cache directory where that is not writable; ``NUMBA_CACHE_DIR`` overrides both.
"""
from __future__ import annotations

import math

import numba
import numpy as np
from numba import types as nt

from transfer_alignment.jit import kernel

_V = nt.float64[::1]
_M = nt.float64[:, ::1]
_F8 = nt.float64
_jit = numba.njit(cache=True)


@_jit
def _cholesky(A, L) -> bool:
    """Lower Cholesky factor of the symmetric ``A`` (lower triangle read) into ``L`` (upper
    triangle zeroed); False when a pivot is not > 0 or not finite."""
    n = A.shape[0]
    for j in range(n):
        s = A[j, j]
        for k in range(j):
            s -= L[j, k] * L[j, k]
        if not (s > 0.0 and s < math.inf):
            return False
        d = math.sqrt(s)
        L[j, j] = d
        for i in range(j):
            L[i, j] = 0.0
        for i in range(j + 1, n):
            s = A[i, j]
            for k in range(j):
                s -= L[i, k] * L[j, k]
            L[i, j] = s / d
    return True


@_jit
def _forward(L, B) -> None:
    """B <- L^-1 B in place (``L`` lower triangular, ``B`` (k, j))."""
    k, j = B.shape
    for c in range(j):
        for i in range(k):
            s = B[i, c]
            for r in range(i):
                s -= L[i, r] * B[r, c]
            B[i, c] = s / L[i, i]


@_jit
def _backward_t(L, B) -> None:
    """B <- L^-T B in place (``L`` lower triangular, ``B`` (k, j))."""
    k, j = B.shape
    for c in range(j):
        for i in range(k - 1, -1, -1):
            s = B[i, c]
            for r in range(i + 1, k):
                s -= L[r, i] * B[r, c]
            B[i, c] = s / L[i, i]


@_jit
def _sparse_product(A, B):
    """A B as a new array, skipping the zeros of ``A`` (F, Phi and H are mostly zeros): each
    row's sum taken in the order of A's columns."""
    rows, inner = A.shape
    out = np.zeros((rows, B.shape[1]))
    for i in range(rows):
        for k in range(inner):
            a = A[i, k]
            if a != 0.0:
                for j in range(B.shape[1]):
                    out[i, j] += a * B[k, j]
    return out


@kernel(nt.Tuple((_V, _M))(_V, _M, _M, _M))
def predict(x, P, Phi, Qd):
    """x = Phi x and P = sym(Phi P Phi^T + Qd) (``Filter.predict``), as new arrays."""
    n = x.shape[0]
    xo = np.empty(n)
    for i in range(n):
        s = 0.0
        for k in range(n):
            s += Phi[i, k] * x[k]
        xo[i] = s
    A = _sparse_product(Phi, P)
    Po = np.empty((n, n))
    for i in range(n):
        for j in range(i + 1):
            s = 0.0
            for k in range(n):
                s += A[i, k] * Phi[j, k]
            Po[i, j] = s
    for i in range(n):             # the lower triangle of Phi P Phi^T + Qd, Qd symmetrised
        Po[i, i] += Qd[i, i]
        for j in range(i):
            v = Po[i, j] + 0.5 * (Qd[i, j] + Qd[j, i])
            Po[i, j] = v
            Po[j, i] = v
    return xo, Po


@kernel(nt.Tuple((nt.boolean, _V, _M, _F8))(_V, _M, _V, _M, _M))
def kalman(x, P, nu, H, R):
    """Kalman measurement step of ``kalman.kalman_step`` with the innovation ``nu`` = z - H x:
    (ok, x+, Y (Joseph form), nu^T S^-1 nu); ok False (and the rest placeholders) when
    S = H P H^T + R is not positive definite."""
    n, m = x.shape[0], nu.shape[0]
    HP = _sparse_product(H, P)
    S = np.empty((m, m))
    for i in range(m):
        for j in range(i + 1):
            s = R[i, j]
            for k in range(n):
                s += HP[i, k] * H[j, k]
            S[i, j] = s
    c = np.empty((m, m))
    if not _cholesky(S, c):
        return False, x, P, math.nan
    # [K^T, w] = S^-1 [H P, nu]
    B = np.empty((m, n + 1))
    for i in range(m):
        for j in range(n):
            B[i, j] = HP[i, j]
        B[i, n] = nu[i]
    _forward(c, B)
    nis = 0.0
    for i in range(m):
        nis += B[i, n] * B[i, n]
    _backward_t(c, B)
    xo = np.empty(n)
    for i in range(n):
        s = x[i]
        for k in range(m):
            s += B[k, i] * nu[k]
        xo[i] = s
    # Joseph form (I - K H) P (I - K H)^T + K R K^T
    IKH = np.empty((n, n))
    for i in range(n):
        for j in range(n):
            s = 1.0 if i == j else 0.0
            for k in range(m):
                s -= B[k, i] * H[k, j]
            IKH[i, j] = s
    A = _sparse_product(IKH, P)     # (I - K H) P
    KR = np.zeros((n, m))
    for i in range(n):
        for k in range(m):
            a = B[k, i]
            for j in range(m):
                KR[i, j] += a * R[k, j]
    Y = np.empty((n, n))
    for i in range(n):
        for j in range(i + 1):
            s = 0.0
            for k in range(n):
                s += A[i, k] * IKH[j, k]
            for k in range(m):
                s += KR[i, k] * B[k, j]
            Y[i, j] = s
    for i in range(n):
        for j in range(i):
            Y[j, i] = Y[i, j]
    return True, xo, Y, nis


@kernel(nt.Tuple((nt.boolean, _M))(_M, _F8, _V))
def hinf_posterior(Y, xi, lw):
    """``hinf.hinf_posterior`` for L = diag(``lw``): (ok, Y + B^T B) with B = C^-1 L Y and
    C the Cholesky factor of xi^2 I - L Y L^T; ok False (Y returned) when that is not
    positive definite, i.e. condition (33) fails.  xi = inf gives (True, Y)."""
    if math.isinf(xi):
        return True, Y
    n = Y.shape[0]
    LY = np.empty((n, n))
    A = np.empty((n, n))
    for i in range(n):
        for j in range(n):
            LY[i, j] = Y[i, j] * lw[i]
            A[i, j] = -(LY[i, j] * lw[j])
        A[i, i] += xi * xi
    c = np.empty((n, n))
    if not _cholesky(A, c):
        return False, Y
    _forward(c, LY)
    out = np.empty((n, n))
    for i in range(n):
        for j in range(i + 1):
            s = 0.0
            for k in range(n):
                s += LY[k, i] * LY[k, j]
            out[i, j] = Y[i, j] + s
            out[j, i] = Y[j, i] + s
    return True, out


@_jit
def _tridiagonal(A, d, e) -> None:
    """Householder reduction of the symmetric ``A`` (overwritten) to the tridiagonal matrix of
    the same eigenvalues: diagonal ``d`` (n,), off-diagonal ``e`` (its first n - 1)."""
    n = A.shape[0]
    v, w = np.empty(n), np.empty(n)
    for k in range(n - 2):
        m = n - k - 1
        s = 0.0
        for i in range(m):
            s += A[k + 1 + i, k] * A[k + 1 + i, k]
        alpha = -math.sqrt(s) if A[k + 1, k] > 0.0 else math.sqrt(s)
        d[k], e[k] = A[k, k], alpha
        for i in range(m):
            v[i] = A[k + 1 + i, k]
        v[0] -= alpha                          # H = I - beta v v^T maps the column to alpha e1
        vv = 0.0
        for i in range(m):
            vv += v[i] * v[i]
        if vv == 0.0:
            continue
        beta = 2.0 / vv
        c = 0.0
        for i in range(m):                     # w = beta A v - (beta / 2) (v^T beta A v) v
            t = 0.0
            for j in range(m):
                t += A[k + 1 + i, k + 1 + j] * v[j]
            w[i] = beta * t
            c += v[i] * w[i]
        c *= 0.5 * beta
        for i in range(m):
            w[i] -= c * v[i]
        for i in range(m):                     # H A H = A - v w^T - w v^T
            for j in range(m):
                A[k + 1 + i, k + 1 + j] -= v[i] * w[j] + w[i] * v[j]
    if n > 1:
        d[n - 2], e[n - 2] = A[n - 2, n - 2], A[n - 1, n - 2]
    d[n - 1] = A[n - 1, n - 1]


@kernel(_F8(_M, _V))
def lambda_max(Y, lw):
    """Largest eigenvalue of L Y L^T, L = diag(``lw``) (Eq. 51): the Householder tridiagonal
    form T, then Newton's method on det(T - x I) from the Gershgorin upper bound, which for a
    polynomial with real roots descends monotonically onto the largest; the pivots q_i of
    T - x I give det'/det = sum q_i' / q_i.  Stops when a step no longer descends."""
    n = Y.shape[0]
    A = np.empty((n, n))
    for i in range(n):
        for j in range(n):
            A[i, j] = Y[i, j] * lw[i] * lw[j]
    d, e = np.empty(n), np.zeros(n)
    _tridiagonal(A, d, e)
    x = -math.inf
    for i in range(n):
        x = max(x, d[i] + abs(e[i]) + (abs(e[i - 1]) if i > 0 else 0.0))
    for _ in range(200):
        q, dq, g = d[0] - x, -1.0, 0.0
        if q == 0.0:
            break                              # x is an eigenvalue
        g = dq / q
        for i in range(1, n):
            e2 = e[i - 1] * e[i - 1]
            r = 1.0 / q
            dq = -1.0 + e2 * dq * r * r
            q = d[i] - x - e2 * r
            if q == 0.0:
                break
            g += dq / q
        if q == 0.0 or not g > 0.0:
            break
        step = 1.0 / g
        if not (step > 0.0 and x - step < x):
            break
        x -= step
    return x


@kernel(nt.Tuple((nt.boolean, _F8, nt.intp, _F8, _F8))(_V, _M))
def covariance_summary(x, P):
    """(all of x and P finite, the smallest variance and its index, max |P - P^T|, the
    largest variance): what the health test of a filter state reads (align/health.py)."""
    n = x.shape[0]
    finite = True
    for i in range(n):
        finite &= math.isfinite(x[i])
        for j in range(n):
            finite &= math.isfinite(P[i, j])
    dmin, imin, dmax, asym = P[0, 0], 0, P[0, 0], 0.0
    for i in range(n):
        d = P[i, i]
        if d < dmin:
            dmin, imin = d, i
        dmax = max(dmax, d)
        for j in range(i):
            asym = max(asym, abs(P[i, j] - P[j, i]))
    return finite, dmin, imin, asym, dmax


@_jit
def _fmin(a, b):
    """numpy's minimum of two floats (nan when either is nan)."""
    return a + b if a != a or b != b else (a if a < b else b)


@_jit
def _fmax(a, b):
    """numpy's maximum of two floats (nan when either is nan)."""
    return a + b if a != a or b != b else (a if a > b else b)


@kernel(nt.void(_V, _M, _M, nt.intp, _F8, _F8, _F8, nt.boolean, _F8, _V, _V, _V, _V, _M))
def sage_husa(nu, HPHt, R0, k, d, gate, ceiling, colour, rho_max, r, c0, c1, e_prev, R):
    """Steps 1-5 of ``noise_adaptation.SageHusaR.adapt`` for its ``k``-th update (1: the
    first) with the fading weight ``d``: the prior innovation ``nu``, ``HPHt`` = H P H^T and
    the nominal ``R0``; the estimator's state ``r``, ``c0``, ``c1`` (read from the second,
    third update on) and ``e_prev`` (the gated innovation, read from the second) updated in
    place, R_hat written into ``R``."""
    m = nu.shape[0]
    g2 = gate * gate
    for i in range(m):
        d0, hph = R0[i, i], HPHt[i, i]
        r_prev = d0 if k == 1 else _fmax(r[i], d0)
        e2 = _fmin(nu[i] * nu[i], g2 * (hph + r_prev))
        sample = e2 - hph
        e = math.sqrt(e2) if nu[i] > 0.0 else -math.sqrt(e2) if nu[i] < 0.0 else nu[i] * e2
        if k == 1:
            r[i], c0[i] = sample, e2
        else:
            r[i] = (1.0 - d) * r[i] + d * sample
            c0[i] = (1.0 - d) * c0[i] + d * e2
            lag = e * e_prev[i]
            c1[i] = lag if k == 2 else (1.0 - d) * c1[i] + d * lag
        e_prev[i] = e
        r[i] = _fmin(_fmax(r[i], 0.0), ceiling * d0)
    for i in range(m):
        for j in range(m):
            R[i, j] = R0[i, j]
    for i in range(m):
        rho = 0.0
        if colour and k >= 2 and c0[i] > 0.0:
            rho = _fmin(_fmax(c1[i] / c0[i], 0.0), rho_max)
        v = r[i] * (1.0 + rho) / (1.0 - rho)
        R[i, i] += _fmax(v - R0[i, i], 0.0)


@kernel(nt.Tuple((_M, _F8))(_M, _M, _M, _V))
def innovation_cov(H, P, R, nu):
    """(S, nu^T S^-1 nu) with the innovation covariance S = H P H^T + R (H P H^T exactly
    symmetric: its lower triangle mirrored); the quadratic form nan when S is not positive
    definite (its lower triangle read)."""
    m, n = H.shape
    HP = _sparse_product(H, P)
    S = np.empty((m, m))
    for i in range(m):
        for j in range(i + 1):
            s = 0.0
            for k in range(n):
                s += HP[i, k] * H[j, k]
            S[i, j] = s + R[i, j]
            S[j, i] = s + R[j, i]
    c = np.empty((m, m))
    if not _cholesky(S, c):
        return S, math.nan
    y = np.empty((m, 1))
    for i in range(m):
        y[i, 0] = nu[i]
    _forward(c, y)
    q = 0.0
    for i in range(m):
        q += y[i, 0] * y[i, 0]
    return S, q


#: Values of ``weight`` of :func:`adaptive_step` (``AdaptiveHInfFilter.innovation_weight``).
WEIGHT_R_INV, WEIGHT_MATRIX, WEIGHT_INNOVATION, WEIGHT_IDENTITY = 0, 1, 2, 3


@kernel(nt.Tuple((nt.intp, _V, _M, _F8, _F8, _F8, nt.intp, _M))(
_V, _M, _V, _M, _M, _V, nt.intp, _M, _F8, _F8, _F8, _F8))
def adaptive_step(x, P, nu, H, R, lw, weight, W, zeta, q_cap, xi_min, xi_max):
    """``AdaptiveHInfFilter.update`` with ``order`` 'adapt_first' where condition (43) holds,
    in one call: the Kalman step of :func:`kalman` with the innovation ``nu``, Eq. 52's
    phi = zeta / (n q) (q = nu^T W nu: ``weight`` WEIGHT_R_INV for R^-1, WEIGHT_MATRIX for
    ``W``, WEIGHT_INNOVATION for the NIS up to ``q_cap``, WEIGHT_IDENTITY for I; inf when
    q = 0), xi of Eq. 51 with :func:`lambda_max` clipped to [``xi_min``, ``xi_max``] and the
    posterior of :func:`hinf_posterior` (L = diag(``lw``)).  Returns (status, x+, Y, NIS, phi,
    xi, bound: 0, 1 min or 2 max, P_post): status 0 when R is not positive definite, 1 when
    H P H^T + R is not, 3 when (43) fails (the caller takes the general path), else 2."""
    n, m = x.shape[0], nu.shape[0]
    c = np.empty((m, m))
    if not _cholesky(R, c):
        return 0, x, P, math.nan, math.nan, math.nan, 0, P
    ok, xo, Y, nis = kalman(x, P, nu, H, R)
    if not ok:
        return 1, x, P, math.nan, math.nan, math.nan, 0, P
    q = 0.0
    if weight == WEIGHT_R_INV:                 # |C^-1 nu|^2, R = C C^T
        y = np.empty((m, 1))
        for i in range(m):
            y[i, 0] = nu[i]
        _forward(c, y)
        for i in range(m):
            q += y[i, 0] * y[i, 0]
    elif weight == WEIGHT_MATRIX:
        for i in range(m):
            for j in range(m):
                q += nu[i] * W[i, j] * nu[j]
    elif weight == WEIGHT_INNOVATION:
        q = q_cap if q_cap < nis else nis
    else:
        for i in range(m):
            q += nu[i] * nu[i]
    phi = zeta / (n * q) if q > 0.0 else math.inf
    if math.isinf(phi):
        xi = math.inf
    else:
        lam = lambda_max(Y, lw)
        xi = (1.0 + phi) * math.sqrt(0.0 if lam < 0.0 else lam)
    bound = 0
    if xi < xi_min:
        xi, bound = xi_min, 1
    elif xi > xi_max:
        xi, bound = xi_max, 2
    ok, P_post = hinf_posterior(Y, xi, lw)
    return (2 if ok else 3), xo, Y, nis, phi, xi, bound, P_post
