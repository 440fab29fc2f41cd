"""The error model's per-epoch matrices compiled with numba: the system matrices F of the
paper's core (:func:`.error_model.system_matrix`) and of the full core
(:func:`.full_model.system_matrix`), the Taylor discretisation of the 12 core states
(:func:`.error_model.discretise`, ``"taylor"``) and the exact discretisation of the flexure
states (:func:`.augmented.discretise`), each one call from Python, and all of them with the
scaling to the filter's units in one (:func:`scaled_discrete_model`, the time update of an
epoch): at these sizes numpy's call overhead costs more than the arithmetic.

The equations are in the docstrings of those functions; the flexure's is the closed form of
the critically damped second-order Gauss-Markov process, which test_error_model.py checks
against Van Loan's matrix exponential.  Compiled at import for fixed signatures and cached on
disk (``cache=True``) like :mod:`transfer_alignment.nav.strapdown` (numba keys a cached kernel
on its own source file only: after editing ``nav/earth.py``, whose ``radii`` they compile in,
delete the ``*.nbi`` / ``*.nbc`` files of ``model/__pycache__``).
"""
from __future__ import annotations

import math

import numba
import numpy as np
from numba import types as nt

from transfer_alignment.jit import kernel
from transfer_alignment.nav import earth

_jit = numba.njit(cache=True)
_radii = _jit(earth.radii)
_M = nt.float64[:, ::1]
_V = nt.float64[::1]
_F8 = nt.float64
_OM = earth.OMEGA_IE
_E2 = earth.E2


def floats3(v) -> tuple[float, float, float]:
    """The three components of a 3-vector ``v`` as floats (the kernels' scalar arguments)."""
    return float(v[0]), float(v[1]), float(v[2])


@kernel(_M(_F8, _F8, _F8, _F8, _F8, _F8, _F8, _F8, _M))
def paper_system_matrix(lat, h, ve, vn, vu, fe, fn, fu, C):
    """F (12x12) of ``error_model.system_matrix`` (velocity ENU m/s, specific force ENU
    m/s^2, ``C`` RFU body -> ENU)."""
    sl, cl = math.sin(lat), math.cos(lat)
    tl, secl = sl / cl, 1.0 / cl
    r_m, r_n = _radii(lat)
    rmh, rnh = r_m + h, r_n + h
    k = _E2 * sl * cl / (1.0 - _E2 * sl * sl)
    rho_m = 3.0 * k * r_m / rmh
    rho_n = k * r_n / rnh
    om = _OM
    w_e = -vn / rmh
    w_n = om * cl + ve / rnh
    w_u = om * sl + ve * tl / rnh
    den_e = vn * rho_m / rmh
    den_n = -ve * rho_n / rnh
    den_u = ve * (secl * secl - tl * rho_n) / rnh
    dcor_n = -2.0 * om * sl + den_n
    dcor_u = 2.0 * om * cl + den_u
    F = np.zeros((12, 12))
    F[0, 0] = -vn * rho_m / rmh
    F[0, 3] = 1.0 / rmh
    F[1, 0] = ve * secl * (tl - rho_n) / rnh
    F[1, 2] = secl / rnh
    F[2, 0] = vn * dcor_u - vu * dcor_n
    F[2, 2] = vn * tl / rnh - vu / rnh
    F[2, 3] = 2.0 * om * sl + ve * tl / rnh
    F[2, 5] = -fu
    F[2, 6] = fn
    F[3, 0] = -ve * dcor_u + vu * den_e
    F[3, 2] = -2.0 * w_u
    F[3, 3] = -vu / rmh
    F[3, 4] = fu
    F[3, 6] = -fe
    for i in range(2):
        for j in range(2):
            F[2 + i, 7 + j] = C[i, j]
    F[4, 0] = den_e
    F[4, 3] = -1.0 / rmh
    F[4, 5] = w_u
    F[4, 6] = -w_n
    F[5, 0] = -om * sl + den_n
    F[5, 2] = 1.0 / rnh
    F[5, 4] = -w_u
    F[5, 6] = w_e
    F[6, 0] = om * cl + den_u
    F[6, 2] = tl / rnh
    F[6, 4] = w_n
    F[6, 5] = -w_e
    for i in range(3):
        for j in range(3):
            F[4 + i, 9 + j] = -C[i, j]
    return F


@_jit
def _put_skew(F, r, c, x, y, z, sign):
    """F[r:r+3, c:c+3] += sign [(x, y, z) x]."""
    F[r, c + 1] += -sign * z
    F[r, c + 2] += sign * y
    F[r + 1, c] += sign * z
    F[r + 1, c + 2] += -sign * x
    F[r + 2, c] += -sign * y
    F[r + 2, c + 1] += sign * x


@kernel(_M(_F8, _F8, _F8, _F8, _F8, _F8, _F8, _F8, _M))
def full_system_matrix(lat, h, ve, vn, vu, fe, fn, fu, C):
    """F (12x12) of ``full_model.system_matrix`` (arguments as :func:`paper_system_matrix`):
    attitude rows 0-2, velocity 3-5, gyro drift 6-8, accelerometer bias 9-11."""
    r_m, r_n = _radii(lat)
    rmh, rnh = r_m + h, r_n + h
    ie_n, ie_u = _OM * math.cos(lat), _OM * math.sin(lat)
    en_e, en_n, en_u = -vn / rmh, ve / rnh, ve * math.tan(lat) / rnh
    a01, a10, a20 = -1.0 / rmh, 1.0 / rnh, math.tan(lat) / rnh
    F = np.zeros((12, 12))
    _put_skew(F, 0, 0, 0.0 + en_e, ie_n + en_n, ie_u + en_u, -1.0)
    F[0, 4] = a01
    F[1, 3] = a10
    F[2, 3] = a20
    _put_skew(F, 3, 0, fe, fn, fu, 1.0)
    # -[(2 w_ie + w_en) x] + [v x] A, A with entries (0, 1), (1, 0), (2, 0)
    _put_skew(F, 3, 3, 2.0 * 0.0 + en_e, 2.0 * ie_n + en_n, 2.0 * ie_u + en_u, -1.0)
    F[3, 3] += -vu * a10 + vn * a20
    F[4, 3] += -ve * a20
    F[5, 3] += ve * a10
    F[4, 4] += vu * a01
    F[5, 4] += -vn * a01
    for i in range(3):
        for j in range(3):
            F[i, 6 + j] = -C[i, j]
            F[3 + i, 9 + j] = C[i, j]
    return F


@kernel(nt.Tuple((_M, _M))(_M, _M, _M, _F8))
def taylor(F, G, Qc, T):
    """``error_model.discretise(F, G, Qc, T, "taylor")``: Phi = I + F T + (F T)^2 / 2,
    Qd = (Phi G Qc G^T Phi^T + G Qc G^T) T / 2, symmetric."""
    n, k = G.shape
    GQ = np.zeros((n, k))
    for i in range(n):
        for a in range(k):
            g = G[i, a]
            if g != 0.0:
                for b in range(k):
                    GQ[i, b] += g * Qc[a, b]
    GQG = np.empty((n, n))
    for i in range(n):
        for j in range(i + 1):
            s = 0.0
            for b in range(k):
                s += GQ[i, b] * G[j, b]
            GQG[i, j] = s
            GQG[j, i] = s
    FT = F * T
    Phi = np.zeros((n, n))
    for i in range(n):
        for m in range(n):
            a = FT[i, m]
            if a != 0.0:
                for j in range(n):
                    Phi[i, j] += a * FT[m, j]
    for i in range(n):
        for j in range(n):
            Phi[i, j] = (1.0 if i == j else 0.0) + FT[i, j] + 0.5 * Phi[i, j]
    A = np.zeros((n, n))             # Phi GQG
    for i in range(n):
        for m in range(n):
            a = Phi[i, m]
            if a != 0.0:
                for j in range(n):
                    A[i, j] += a * GQG[m, j]
    Qd = np.empty((n, n))
    h = 0.5 * T
    for i in range(n):
        for j in range(i + 1):
            s = 0.0
            for m in range(n):
                s += A[i, m] * Phi[j, m]
            v = h * (s + GQG[i, j])
            Qd[i, j] = v
            Qd[j, i] = v
    return Phi, Qd


@_jit
def _lower_gamma(n, x):
    """Regularised lower incomplete gamma P(n, x) = 1 - e^-x sum_{k<n} x^k / k! for a
    positive integer n, without cancellation for small x."""
    if x < 2.0:
        term = math.exp(-x)
        for k in range(1, n + 1):
            term *= x / k
        s, k = 0.0, n
        while term > 1e-17 * s:
            s += term
            k += 1
            term *= x / k
        return s
    term, s = 1.0, 1.0
    for k in range(1, n):
        term *= x / k
        s += term
    return 1.0 - math.exp(-x) * s


@kernel(nt.Tuple((_M, _M))(_V, _V, _F8))
def flexure(beta, psd, T):
    """Phi, Qd (6x6: three angles, then three rates) over T (s) of the per-axis flexure
    ``theta'' + 2 beta theta' + beta^2 theta = w``, E[w w] = ``psd`` delta: with
    a = 2 beta and I_k = int_0^T s^k e^(-a s) ds = k! P(k + 1, a T) / a^(k + 1),
    Phi = e^(-beta T) [[1 + beta T, T], [-beta^2 T, 1 - beta T]] and
    Qd = psd [[I_2, I_1 - beta I_2], [., I_0 - 2 beta I_1 + beta^2 I_2]]."""
    Phi = np.zeros((6, 6))
    Qd = np.zeros((6, 6))
    for i in range(3):
        b, q = beta[i], psd[i]
        e = math.exp(-b * T)
        Phi[i, i] = e * (1.0 + b * T)
        Phi[i, 3 + i] = e * T
        Phi[3 + i, i] = -e * b * b * T
        Phi[3 + i, 3 + i] = e * (1.0 - b * T)
        a = 2.0 * b
        x = a * T
        i0 = _lower_gamma(1, x) / a
        i1 = _lower_gamma(2, x) / (a * a)
        i2 = 2.0 * _lower_gamma(3, x) / (a * a * a)
        Qd[i, i] = q * i2
        Qd[i, 3 + i] = Qd[3 + i, i] = q * (i1 - b * i2)
        Qd[3 + i, 3 + i] = q * (i0 - 2.0 * b * i1 + b * b * i2)
    return Phi, Qd


@kernel(nt.void(nt.boolean, _F8, _F8, _V, _V, _M, _M, nt.intp, _V, _V, nt.intp, _F8, _F8,
                _M, _M, _M, _M))
def scaled_discrete_model(full, lat, h, v, f, C, Qc, flex, beta, psd, delay, delay_psd, T,
                          S_phi, S_qd, Phi, Qd):
    """Phi and Qd (n x n) of ``augmented.discretise`` over T (s) of the model of
    ``augmented.system_matrix`` and ``augmented.noise``, in the filter's units
    (``Phi * S_phi``, ``Qd * S_qd``), written into ``Phi`` and ``Qd``: the core of
    :func:`full_system_matrix` (``full``) or :func:`paper_system_matrix` at ``lat``, ``h``,
    ``v``, ``f``, ``C`` with G of ``noise_input_matrix(C)`` and the sensor PSD ``Qc`` (6x6)
    by :func:`taylor`; the flexure (angles from state ``flex``, rates after them; -1: none) by
    :func:`flexure` with ``beta`` and the rate noises' ``psd``; the delay state ``delay`` (-1:
    none) a random walk of PSD ``delay_psd``; the other extra states constants."""
    if full:
        F = full_system_matrix(lat, h, v[0], v[1], v[2], f[0], f[1], f[2], C)
    else:
        F = paper_system_matrix(lat, h, v[0], v[1], v[2], f[0], f[1], f[2], C)
    G = np.zeros((12, 6))
    rv, nv, ra = (3, 3, 0) if full else (2, 2, 4)
    for i in range(3):
        for j in range(3):
            if i < nv:
                G[rv + i, j] = C[i, j]
            G[ra + i, 3 + j] = -C[i, j]
    Phi12, Qd12 = taylor(F, G, Qc, T)
    n = Phi.shape[0]
    for i in range(n):
        for j in range(n):
            Phi[i, j] = 0.0
            Qd[i, j] = 0.0
        if i >= 12:
            Phi[i, i] = 1.0
    for i in range(12):
        for j in range(12):
            Phi[i, j] = Phi12[i, j]
            Qd[i, j] = Qd12[i, j]
    if flex >= 0:
        Phi_f, Qd_f = flexure(beta, psd, T)
        for i in range(6):
            for j in range(6):
                Phi[flex + i, flex + j] = Phi_f[i, j]
                Qd[flex + i, flex + j] = Qd_f[i, j]
    if delay >= 0:
        Qd[delay, delay] = delay_psd * T
    for i in range(n):
        for j in range(n):
            Phi[i, j] *= S_phi[i, j]
            Qd[i, j] *= S_qd[i, j]


@kernel(nt.Tuple((_M, _M))(nt.boolean, nt.boolean, _M, _M, _V, _V, _V, nt.intp, nt.intp,
                           nt.intp, nt.intp, _V))
def measurement_matrix(full, euler, C_ref, C_master, w_master, v_dot, omega, mount, flex,
                       delay, lever, S):
    """(H, H / S) of ``augmented.measurement_matrix`` on the core's H of
    ``augmented.core_measurement_matrix`` at ``C_ref`` (the attitude Jacobian of
    ``error_model.attitude_jacobian``, ``euler`` or dcm), n = ``S.size`` states: the first state
    of each extra block ``mount``, ``flex`` (angles), ``delay``, ``lever`` (-1: absent) and what
    its columns need (``C_master``, ``w_master`` for the lever arm; ``v_dot``, ``omega`` for the
    delay); ``S`` the filter units per SI unit of each state."""
    n = S.shape[0]
    nv = 3 if full else 2
    m = nv + 3
    rv, ra = (3, 0) if full else (2, 4)         # velocity and attitude state columns
    H1 = np.zeros((3, 3))
    if euler:
        t11, t12, t13 = C_ref[0, 0], C_ref[0, 1], C_ref[0, 2]
        t21, t22, t23 = C_ref[1, 0], C_ref[1, 1], C_ref[1, 2]
        t31, t32, t33 = C_ref[2, 0], C_ref[2, 1], C_ref[2, 2]
        cy2 = t12 * t12 + t22 * t22
        cr2 = t31 * t31 + t33 * t33
        cy = math.sqrt(cy2)
        H1[0, 0], H1[0, 1], H1[0, 2] = t12 * t32 / cy2, t22 * t32 / cy2, -1.0
        H1[1, 0], H1[1, 1] = -t22 / cy, t12 / cy
        H1[2, 0], H1[2, 1] = (t21 * t33 - t31 * t23) / cr2, (t31 * t13 - t11 * t33) / cr2
    else:
        for i in range(3):
            H1[i, i] = 1.0
    H = np.zeros((m, n))
    for i in range(nv):
        H[i, rv + i] = 1.0
    for i in range(3):
        for j in range(3):
            H[nv + i, ra + j] = H1[i, j]
    for b in (mount, flex):
        if b >= 0:
            for i in range(3):
                for j in range(3):
                    s = 0.0
                    for k in range(3):
                        s += H1[i, k] * C_ref[k, j]
                    H[nv + i, b + j] = -s
    if delay >= 0:
        for i in range(nv):
            H[i, delay] = v_dot[i]
        for i in range(3):
            H[nv + i, delay] = -(H1[i, 0] * omega[0] + H1[i, 1] * omega[1]
                                 + H1[i, 2] * omega[2])
    if lever >= 0:
        wx, wy, wz = w_master[0], w_master[1], w_master[2]
        for i in range(nv):                     # C_master [w x]
            c0, c1, c2 = C_master[i, 0], C_master[i, 1], C_master[i, 2]
            H[i, lever] = c1 * wz - c2 * wy
            H[i, lever + 1] = -c0 * wz + c2 * wx
            H[i, lever + 2] = c0 * wy - c1 * wx
    Hs = np.empty((m, n))
    for i in range(m):
        for j in range(n):
            Hs[i, j] = H[i, j] / S[j]
    return H, Hs
