"""The paper's adaptive compensation H-infinity filter, MODEL.md Section 4 (Eqs. 43-52).

Each update, with prior (x, P), measurement z = H x + v, cov(v) = R and L = diag(l_weights)
(see :mod:`.hinf` for L and the H-infinity recursion):

0. Noise adaptation (``noise_adaptation='sage_husa'``, an extension beyond the paper): R is
   replaced by the bounded Sage-Husa estimate R_hat >= R of :mod:`.noise_adaptation` from the
   prior innovation, and R_hat is the R of every step below.  'none' (the class default) is the
   paper.
1. Innovation Delta = z - H x (Eq. 49) and adaptation coefficient
   phi = zeta / (N Delta^T W Delta) (Eq. 52), N = n the state dimension.
   [interpretation] the OCR shows zeta over a term with N and Delta^T Delta.  W
   (``innovation_weight``): None for R^-1, which whitens mixed measurement units and equals
   the paper's I for normalised measurements; 'identity' for the literal Delta^T Delta (in the
   measurement's units: SI in the aligner); 'innovation' for S^-1, S = H P H^T + R the
   innovation covariance, so that Delta^T W Delta is the normalised innovation square, chi^2
   with m degrees of freedom (mean m) when the filter is consistent and larger when the
   innovations outgrow what the filter expects; it is read up to g^2 m (g = ``noise_gate``):
   beyond that the innovation is a fault for the aligner's divergence check, and Eq. 51 with
   phi -> 0 would take xi to the edge of (33), where the posterior's widest direction grows
   by 1 / (1 - (1 + phi)^-2) without bound.  Only this last reading compares the
   innovation with what it should be: with R^-1 the prior's share H P H^T (large early in the
   alignment) counts as disturbance, with I the units decide.  Delta^T W Delta = 0 gives
   phi = inf (xi at its upper bound).  For a consistent filter phi is of the order
   zeta / (N m).
2. Robustness factor xi = (1 + phi) sqrt(lambda_max(L^T L (P^-1 + H^T R^-1 H)^-1)) (Eq. 51),
   computed as lambda_max(L Y L^T) with Y the Kalman posterior of P (same spectrum), then
   clipped to [xi_min, xi_max].  Since phi > 0, (51) satisfies (50) and so (43) (Theorem 2);
   clipping at xi_min only raises xi and keeps (43), clipping at xi_max can break it.
3. Positivity check (43): M = P^-1 + H^T R^-1 H - xi^-2 L^T L > 0, tested by the Cholesky
   factorisation of the equivalent xi^2 I - L Y L^T (see :mod:`.hinf`).
4. If (43) fails: G = |diag(M)| (Eq. 44, a diagonal matrix), P_z = (G + xi^-2 L^T L -
   H^T R^-1 H)^-1 (Eqs. 45-46), P_cp = sigma P_z + C_P with C_P = xi^-p P_z (Eqs. 47-48).
   [interpretation] the OCR lost the exponent of xi in Eq. 48; the text says a small xi must
   compensate more, so p > 0, default p = 2 (``compensation_exponent``).  P_cp replaces P for
   this step: it gives the gain and the H-infinity posterior.
5. Gain, state update and H-infinity posterior as in :mod:`.hinf` with the matrix in use.

Order of steps 2 and 3 (``order``):

- 'adapt_first' (default): adapt xi from P, then check (43) with the new xi.  Compensation then
  happens only when the xi_max bound (or rounding) breaks (43).
- 'check_first': check (43) with the previous xi (``xi0`` at the first update), compensate with
  it if needed, then adapt xi from the matrix in use (P or P_cp) for the H-infinity step.

Fallbacks (never a silently non-positive-definite P), counted in ``counts['fallbacks']``:

- 'kalman_prior': P or P_z^-1 or P_cp is not positive definite (Cholesky fails); the step is a
  Kalman step with the prior P, without the H-infinity term.
- 'hinf_term_dropped': (33) still fails for the matrix in use with the xi in use (P_cp can
  fail it: for sigma + xi^-p > 1 it is larger than P_z); P_post = its Kalman posterior.

With 'adapt_first', an update where (43) holds (the usual case) is one compiled call
(:func:`.kernels.adaptive_step`); any other takes the steps one by one.

The paper writes H^T H and I for the measurement weighting (whitened noise); here R is general
and H^T R^-1 H is used throughout.

Scale of xi.  Eq. 51 is homogeneous in L: scaling L by c scales xi by c and leaves xi^-2 L^T L,
and so every estimate, unchanged.  The bounds xi_min and xi_max are not: a xi_min above
sqrt(lambda_max(L Y L^T)) (e.g. 0.5 beside velocity standard deviations of 0.05 m/s with L = I
on SI states) holds xi where the H-infinity term is negligible, whatever the innovation.
"""
from __future__ import annotations

import math

import numpy as np

from . import kernels
from .base import (Filter, StepDiagnostics, cholesky_lower, contiguous, require_positive,
                   tri_inv_lower)
from .hinf import XI_PAPER, hinf_posterior, ones_if_none, resolve_l_weights
from .kalman import kalman_step
from .noise_adaptation import SageHusaR

#: Values of ``order``.
ORDERS = ("adapt_first", "check_first")
#: Names accepted by ``innovation_weight`` besides None (R^-1) and a matrix.
INNOVATION_WEIGHTS = ("identity", "innovation")
#: Values of ``noise_adaptation``.
NOISE_ADAPTATIONS = ("none", "sage_husa")
#: ``kernels.adaptive_step``'s weight codes of the named innovation weights, its xi bounds.
_WEIGHT_CODES = {None: kernels.WEIGHT_R_INV, "identity": kernels.WEIGHT_IDENTITY,
                 "innovation": kernels.WEIGHT_INNOVATION}
_BOUNDS = ("", "min", "max")
_NO_MATRIX = np.zeros((1, 1))


class AdaptiveHInfFilter(Filter):
    """Adaptive compensation H-infinity filter (module docstring).

    ``zeta`` > 0: Eq. 52 constant; ``sigma`` > 0: gain of Eq. 47; ``xi_min`` <= ``xi_max``:
    bounds of xi (xi_max may be inf); ``xi0``: xi before the first update (default 1.89
    clipped to the bounds); ``innovation_weight``: W of Eq. 52, None for R^-1, 'identity',
    'innovation' (S^-1) or an (m, m) positive definite array; ``compensation_exponent`` p >= 0
    of Eq. 48; ``order``: 'adapt_first' or 'check_first'; ``hinf_weighting``: L, see
    :mod:`.hinf`; ``noise_adaptation``: 'none' or 'sage_husa', with ``noise_memory`` (updates),
    ``noise_gate``, ``noise_ceiling`` and ``noise_colour`` of
    :class:`.noise_adaptation.SageHusaR`.  Attribute ``R`` is the R of the last update.
    """

    name = "achinf"

    def __init__(self, x0, P0, zeta: float = 50.0, sigma: float = 1.0, xi_min: float = 0.5,
                 xi_max: float = 1e3, xi0: float | None = None, innovation_weight=None,
                 compensation_exponent: float = 2.0, order: str = "adapt_first",
                 hinf_weighting="identity", noise_adaptation: str = "none",
                 noise_memory: float = 100.0, noise_gate: float = 5.0,
                 noise_ceiling: float = 1e4, noise_colour: bool = False):
        self.zeta = require_positive("zeta", zeta)
        self.sigma = require_positive("sigma", sigma)
        self.xi_min = require_positive("xi_min", xi_min)
        self.xi_max = require_positive("xi_max", xi_max, allow_inf=True)
        if self.xi_min > self.xi_max:
            raise ValueError(f"xi_min ({xi_min}) must not exceed xi_max ({xi_max})")
        if xi0 is None:
            xi0 = min(max(XI_PAPER, self.xi_min), self.xi_max)
        self.xi0 = require_positive("xi0", xi0)
        if not self.xi_min <= self.xi0 <= self.xi_max:
            raise ValueError(f"xi0 ({xi0}) must lie in [xi_min, xi_max] = [{xi_min}, {xi_max}]")
        p = float(compensation_exponent)
        if not (math.isfinite(p) and p >= 0.0):
            raise ValueError(f"compensation_exponent must be finite and >= 0, got "
                             f"{compensation_exponent!r}")
        self.compensation_exponent = p
        if order not in ORDERS:
            raise ValueError(f"order must be one of {', '.join(ORDERS)}, got {order!r}")
        self.order = order
        self.innovation_weight = _check_innovation_weight(innovation_weight)
        self._weighting = hinf_weighting
        if noise_adaptation not in NOISE_ADAPTATIONS:
            raise ValueError(f"noise_adaptation must be one of {', '.join(NOISE_ADAPTATIONS)}, "
                             f"got {noise_adaptation!r}")
        self.noise_adaptation = noise_adaptation
        self._noise = SageHusaR(noise_memory, noise_gate, noise_ceiling, noise_colour)
        super().__init__(x0, P0)

    def reset(self, x0, P0) -> None:
        """Restart from (``x0``, ``P0``) with xi = xi0 and the noise estimate forgotten; L is
        re-derived for 'initial_std'."""
        super().reset(x0, P0)
        self.l_weights = resolve_l_weights(self._weighting, self.P)
        self.xi = self.xi0
        self._noise.reset()
        self.R = None

    def update(self, z, H, R) -> StepDiagnostics:
        """Steps 1-5 of the module docstring; P becomes the H-infinity posterior for
        ``predict``."""
        x, P, l_w = self.x, self.P, self.l_weights
        H, R = contiguous(H), contiguous(R)
        nu = z - H @ x
        if self.noise_adaptation == "sage_husa":
            if cholesky_lower(R) is None:
                raise np.linalg.LinAlgError("R is not positive definite")
            R = self._noise.adapt(nu, H @ P @ H.T, R)
        adapt_first = self.order == "adapt_first"
        if adapt_first:      # the usual case in one compiled call, unless (43) fails
            W = self.innovation_weight
            weight, W = ((kernels.WEIGHT_MATRIX, W) if isinstance(W, np.ndarray)
                         else (_WEIGHT_CODES[W], _NO_MATRIX))
            status, xo, Y, nis, phi, xi, bound, P_post = kernels.adaptive_step(
                contiguous(x), contiguous(P), contiguous(nu), H, R, ones_if_none(l_w, len(x)),
                weight, W, self.zeta, self._noise.gate ** 2 * len(nu), self.xi_min, self.xi_max)
            if status < 2:
                raise np.linalg.LinAlgError("H P H^T + R is not positive definite (check R)"
                                            if status else "R is not positive definite")
            if status == 2:
                self.x, self.P, self.xi, self.R = xo, P_post, xi, R
                return self._diagnostics(xi, phi, nu, nis, xi_bound_active=_BOUNDS[bound],
                                         P_used=P)
        cR = cholesky_lower(R)
        if cR is None:
            raise np.linalg.LinAlgError("R is not positive definite")
        self.R = R
        iR = tri_inv_lower(cR)                          # R^-1 = iR^T iR
        s = kalman_step(x, P, z, H, R)
        phi = self._phi(s.innovation, iR, s.nis)
        if adapt_first:
            xi, bound = self._adapt_xi(phi, s.Y)
            xi_check = xi
        else:
            xi_check = self.xi
        P_post = hinf_posterior(s.Y, xi_check, l_w)     # None: (43) fails
        failed = P_post is None
        compensated, fallback, P_used = False, "", P
        if failed:
            P_cp = self._compensate(P, H, iR, xi_check)
            if P_cp is None:
                fallback = "kalman_prior"
            else:
                compensated, P_used = True, P_cp
                s = kalman_step(x, P_cp, z, H, R)
        if not adapt_first:
            xi, bound = self._adapt_xi(phi, s.Y)
        if fallback:
            P_post = s.Y
        else:
            if compensated or not adapt_first:
                P_post = hinf_posterior(s.Y, xi, l_w)
            if P_post is None:
                fallback, P_post = "hinf_term_dropped", s.Y
        self.x, self.P, self.xi = s.x, P_post, xi
        return self._diagnostics(xi, phi, s.innovation, s.nis, failed, compensated, fallback,
                                 bound, P_used)

    def _phi(self, innovation: np.ndarray, iR: np.ndarray, nis: float) -> float:
        """Eq. 52: zeta / (N Delta^T W Delta), ``iR`` the inverse Cholesky factor of R,
        ``nis`` = Delta^T S^-1 Delta (read up to g^2 m, g = ``noise_gate``); inf when
        Delta^T W Delta = 0."""
        W = self.innovation_weight
        if W is None:
            u = iR @ innovation
            q = float(u @ u)
        elif not isinstance(W, str):
            q = float(innovation @ W @ innovation)
        elif W == "innovation":
            q = min(nis, self._noise.gate ** 2 * len(innovation))
        else:
            q = float(innovation @ innovation)
        return self.zeta / (self.n * q) if q > 0.0 else math.inf

    def _adapt_xi(self, phi: float, Y: np.ndarray) -> tuple[float, str]:
        """Eq. 51 with lambda_max(L Y L^T), clipped to [xi_min, xi_max]; returns (xi, bound)."""
        if math.isinf(phi):
            xi = math.inf
        else:
            lam = kernels.lambda_max(contiguous(Y), ones_if_none(self.l_weights, len(Y)))
            xi = (1.0 + phi) * math.sqrt(max(lam, 0.0))
        if xi < self.xi_min:
            return self.xi_min, "min"
        if xi > self.xi_max:
            return self.xi_max, "max"
        return xi, ""

    def _compensate(self, P: np.ndarray, H: np.ndarray, iR: np.ndarray,
                    xi: float) -> np.ndarray | None:
        """P_cp of Eqs. 44-48 for the prior ``P`` (``iR``: inverse Cholesky factor of R), or
        None if P, P_z^-1 or P_cp is not positive definite."""
        cP = cholesky_lower(P)
        if cP is None:
            return None
        Pinv_diag = np.square(tri_inv_lower(cP)).sum(axis=0)    # diag(P^-1), P^-1 = C^-T C^-1
        B = iR @ H
        HtRiH = B.T @ B                                         # H^T R^-1 H
        l_w = self.l_weights
        ll = (1.0 if l_w is None else np.square(l_w)) / (xi * xi)   # diag(xi^-2 L^T L)
        g = np.abs(Pinv_diag + np.diag(HtRiH) - ll)             # Eq. 44
        Pz_inv = -HtRiH
        Pz_inv.flat[::P.shape[0] + 1] += g + ll                 # Eqs. 45-46
        cz = cholesky_lower(Pz_inv)
        if cz is None:
            return None
        iz = tri_inv_lower(cz)
        P_cp = (self.sigma + xi ** -self.compensation_exponent) * (iz.T @ iz)   # Eqs. 47-48
        return P_cp if cholesky_lower(P_cp) is not None else None


def _check_innovation_weight(W):
    """None, 'identity', 'innovation', or a square symmetric positive definite matrix (as float
    array)."""
    if W is None or (isinstance(W, str) and W in INNOVATION_WEIGHTS):
        return W
    if isinstance(W, str):
        raise ValueError(f"innovation_weight must be None (R^-1), "
                         f"{', '.join(map(repr, INNOVATION_WEIGHTS))} or a matrix, got {W!r}")
    A = np.array(W, dtype=float)
    if A.ndim != 2 or A.shape[0] != A.shape[1] or not np.allclose(A, A.T) \
            or cholesky_lower(A) is None:
        raise ValueError("innovation_weight must be a symmetric positive definite matrix")
    return A
