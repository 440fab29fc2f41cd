"""Innovation-based adaptation of the measurement noise R: a Sage-Husa estimator with a fading
factor, on the diagonal of R, bounded for use beside the adaptive H-infinity filter.

Each update, before the gain is formed, with prior P, the filter's nominal R_0 (the ``R`` passed
to ``update``) and the prior innovation Delta = z - H x (MODEL.md Eq. 49), per measurement
channel i:

1. Gate (outliers): e_i^2 = min(Delta_i^2, g^2 (H P H^T + R_hat)_ii), g = ``gate``; one bad
   sample moves the estimate by a bounded amount.
2. Sample: r_i = e_i^2 - (H P H^T)_ii, whose mean is the noise variance when the prior is
   right (E[Delta Delta^T] = H P H^T + R).
3. Fading memory: rbar_i <- (1 - d_k) rbar_i + d_k r_i with d_k = (1 - b) / (1 - b^(k+1)),
   b = exp(-1 / memory) (``memory`` in updates; the first update weighs 1, later ones tend to
   1 - b), and rbar_i is kept in [0, c R_0,ii], c = ``ceiling``.
4. Coloured noise (``colour``): the lag-one correlation rho_i of the gated innovations, with
   the same fading memory, clipped to [0, rho_max], inflates the variance to the long-run
   (white-equivalent) variance of a first-order autoregressive sequence,
   rbar_i (1 + rho_i) / (1 - rho_i).  A filter that takes correlated samples as independent
   counts each one's information as new; wing flexure with a correlation time near 1 s seen at
   10 Hz is such noise.
5. R_hat = R_0 + diag(max(v_i - R_0,ii, 0)), v_i the variance of 3 or 4: never below the nominal
   R_0 (a floor in the matrix sense, so R_hat is symmetric positive definite whenever R_0 is);
   its diagonal is at most c (1 + rho_max) / (1 - rho_max) = 19 c times that of R_0.

The off-diagonal of R_0 is kept.  Sage and Husa (1969) give the unbiased innovation form of
step 2; the floor, the gate and the ceiling are what make it safe to run unattended.
"""
from __future__ import annotations

import math

import numpy as np

from . import kernels
from .base import contiguous, require_positive

#: Largest lag-one correlation used by the coloured-noise inflation (factor at most 19).
RHO_MAX = 0.9


class SageHusaR:
    """Diagonal Sage-Husa estimate of R (module docstring): ``memory`` > 0 updates, ``gate`` > 0
    (innovation standard deviations), ``ceiling`` >= 1 (multiple of the nominal variance),
    ``colour`` (bool)."""

    def __init__(self, memory: float = 100.0, gate: float = 5.0, ceiling: float = 1e4,
                 colour: bool = False):
        self.memory = require_positive("noise_memory", memory)
        self.gate = require_positive("noise_gate", gate)
        self.ceiling = require_positive("noise_ceiling", ceiling)
        if self.ceiling < 1.0:
            raise ValueError(f"noise_ceiling must be >= 1, got {ceiling!r}")
        self.colour = bool(colour)
        self.reset()

    def reset(self) -> None:
        """Forget everything learnt (the next update weighs 1)."""
        self.k = 0
        self.r = None           # rbar (m,)
        self.c0 = None          # faded mean of e_i^2
        self.c1 = None          # faded mean of e_i(k) e_i(k-1), from the second update on
        self._c1 = self._e_prev = None
        self.R = None           # the last R_hat

    def adapt(self, innovation: np.ndarray, HPHt: np.ndarray, R0: np.ndarray) -> np.ndarray:
        """Steps 1-5 for one update: prior ``innovation`` (m,), ``HPHt`` = H P H^T (m, m) and
        the nominal ``R0`` (m, m); returns R_hat (m, m), a new array (compiled:
        :func:`.kernels.sage_husa`).  The size of the measurement must not change between
        updates (ValueError)."""
        R0 = contiguous(R0)
        m = R0.shape[0]
        if self.r is None:
            self.r, self.c0, self._c1, self._e_prev = (np.empty(m) for _ in range(4))
        elif self.r.size != m:
            raise ValueError(f"noise adaptation: measurement size changed from {self.r.size} "
                             f"to {m}")
        b = math.exp(-1.0 / self.memory)
        self.k += 1
        R = np.empty((m, m))
        kernels.sage_husa(contiguous(innovation), contiguous(HPHt), R0, self.k,
                          (1.0 - b) / (1.0 - b ** self.k), self.gate, self.ceiling,
                          self.colour, RHO_MAX, self.r, self.c0, self._c1, self._e_prev, R)
        if self.k >= 2:
            self.c1 = self._c1
        self.R = R
        return R
