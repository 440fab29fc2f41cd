"""The complex dynamic environment: the unmodelled effects that make a nominal Kalman filter
diverge (MODEL.md, "The paper's experiment").

- ``markov_first_order``: first-order Gauss-Markov gyro drift, per axis;
- ``Flexure``: wing flexure, a second-order Gauss-Markov angle per axis;
- ``VibrationBursts``: bursts of angular vibration of the slave;
- ``SlaveMount``: the slave body's attitude relative to the master body,
  ``C_rel = C_mount exp([theta_f x]) exp([theta_v x])`` (slave body -> master body), and its
  rate, which the slave gyros sense (the flexure and the vibration are true angular motion).

Scale-factor errors are in imu.py, the master latency in scenario.py. Body axes RFU, rad, s.
"""
from __future__ import annotations

import math

import numpy as np


# --- rotation vectors, vectorised --------------------------------------------------------------
def skew_stack(v) -> np.ndarray:
    """[v x] for each row of v (N, 3) -> (N, 3, 3)."""
    v = np.asarray(v, dtype=float)
    z = np.zeros(v.shape[:-1])
    x, y, w = v[..., 0], v[..., 1], v[..., 2]
    return np.stack([np.stack([z, -w, y], -1), np.stack([w, z, -x], -1),
                     np.stack([-y, x, z], -1)], axis=-2)


def _rotation_coefficients(phi):
    """sin(a)/a, (1 - cos a)/a^2, (a - sin a)/a^3 of a = |phi|, with series for small a."""
    a2 = np.einsum("ni,ni->n", phi, phi)
    a = np.sqrt(a2)
    small = a < 1e-4
    As = np.where(small, 1.0, a)
    c1 = np.where(small, 1.0 - a2 / 6.0, np.sin(As) / As)
    c2 = np.where(small, 0.5 - a2 / 24.0, (1.0 - np.cos(As)) / As ** 2)
    c3 = np.where(small, 1.0 / 6.0 - a2 / 120.0, (As - np.sin(As)) / As ** 3)
    return c1, c2, c3


def _outer_minus_norm(phi):
    """[phi x]^2 = phi phi^T - |phi|^2 I, (N, 3, 3)."""
    P = phi[:, :, None] * phi[:, None, :]
    return P - np.einsum("ni,ni->n", phi, phi)[:, None, None] * np.eye(3)


def rotvec_exp(phi) -> np.ndarray:
    """exp([phi x]) (N, 3, 3) of rotation vectors phi (N, 3), rad (Rodrigues)."""
    phi = np.asarray(phi, dtype=float)
    c1, c2, _ = _rotation_coefficients(phi)
    return (np.eye(3) + c1[:, None, None] * skew_stack(phi)
            + c2[:, None, None] * _outer_minus_norm(phi))


def right_jacobian(phi) -> np.ndarray:
    """J_r(phi) (N, 3, 3): for C = exp([phi x]), C^T dC/dt = [(J_r(phi) dphi/dt) x]."""
    phi = np.asarray(phi, dtype=float)
    _, c2, c3 = _rotation_coefficients(phi)
    return (np.eye(3) - c2[:, None, None] * skew_stack(phi)
            + c3[:, None, None] * _outer_minus_norm(phi))


# --- first-order Gauss-Markov drift ------------------------------------------------------------
def markov_first_order(n: int, dt: float, sigma, tau, rng) -> np.ndarray:
    """n samples (n, 3) of b' = -b / tau + w per axis, stationary with standard deviation
    ``sigma`` (3,) and correlation time ``tau`` (3,) s, on a regular grid of ``dt`` s:
    ``b_k = exp(-dt / tau) b_{k-1} + sigma sqrt(1 - exp(-2 dt / tau)) n_k`` (exact), the first
    sample drawn from the stationary distribution."""
    from scipy.signal import lfilter  # here: scipy.signal is a second of start-up (align-bag)

    sigma = np.broadcast_to(np.asarray(sigma, dtype=float), (3,))
    tau = np.broadcast_to(np.asarray(tau, dtype=float), (3,))
    out = np.zeros((n, 3))
    for i in range(3):
        if sigma[i] == 0.0 or n == 0:
            continue
        a = math.exp(-dt / tau[i])
        w = rng.standard_normal(n) * sigma[i] * math.sqrt(1.0 - a * a)
        w[0] = rng.standard_normal() * sigma[i]
        out[:, i] = lfilter([1.0], [1.0, -a], w)
    return out


# --- wing flexure ------------------------------------------------------------------------------
class Flexure:
    """Flexure angles theta (RFU, rad), per axis the second-order Gauss-Markov process

        theta'' + 2 beta theta' + beta^2 theta = w,   E[w(t) w(s)] = 4 beta^3 sigma^2 delta(t - s),

    stationary with variance sigma^2, rate variance beta^2 sigma^2 and autocorrelation
    ``sigma^2 (1 + beta |tau|) exp(-beta |tau|)``.

    The state [theta, theta'] is realised exactly on a regular grid of ``dt`` s
    (``Phi = exp(-beta dt) [[1 + beta dt, dt], [-beta^2 dt, 1 - beta dt]]``,
    ``Q_d = P_inf - Phi P_inf Phi^T``), stationary from its first point, and knot ``k`` carries
    the state of grid point ``k``. Between knots the path is the cubic Hermite interpolant of the
    angles and rates: the rate is continuous, the angle's exact derivative, and quadratic between
    knots. Pass the IMU stamps as knots so every sample interval sees one smooth piece (with
    jittered stamps each knot carries the state of its nominal time, a time warp of the jitter).
    """

    def __init__(self, sigma_rad, beta_rad_s, knots, rng, dt: float | None = None):
        self.knots = np.asarray(knots, dtype=float)
        if len(self.knots) < 2 or np.any(np.diff(self.knots) <= 0.0):
            raise ValueError("flexure knots must be at least two increasing times")
        self.dt = float(np.median(np.diff(self.knots))) if dt is None else float(dt)
        self.sigma = np.broadcast_to(np.asarray(sigma_rad, dtype=float), (3,)).copy()
        self.beta = np.broadcast_to(np.asarray(beta_rad_s, dtype=float), (3,)).copy()
        n = len(self.knots)
        self.theta = np.zeros((n, 3))
        self.rate = np.zeros((n, 3))
        for i in range(3):
            if self.sigma[i] > 0.0:
                self.theta[:, i], self.rate[:, i] = self._realise(self.sigma[i], self.beta[i],
                                                                  self.dt, n, rng)

    @staticmethod
    def transition(beta: float, dt: float) -> np.ndarray:
        """Phi = expm(F dt), F = [[0, 1], [-beta^2, -2 beta]] (a double pole at -beta)."""
        e = math.exp(-beta * dt)
        return e * np.array([[1.0 + beta * dt, dt], [-beta * beta * dt, 1.0 - beta * dt]])

    @classmethod
    def _realise(cls, sigma, beta, dt, n, rng):
        from scipy.signal import lfilter  # here: see markov_first_order

        Phi = cls.transition(beta, dt)
        P = np.diag([sigma ** 2, (beta * sigma) ** 2])
        Q = P - Phi @ P @ Phi.T
        w = rng.standard_normal((n, 2)) @ np.linalg.cholesky(Q).T
        w[0] = rng.standard_normal(2) @ np.linalg.cholesky(P).T
        # x_k = Phi x_{k-1} + w_k as two-input IIR filters: (I - Phi z^-1)^-1 = adj / det.
        a = [1.0, -np.trace(Phi), np.linalg.det(Phi)]
        theta = lfilter([1.0, -Phi[1, 1]], a, w[:, 0]) + lfilter([0.0, Phi[0, 1]], a, w[:, 1])
        rate = lfilter([0.0, Phi[1, 0]], a, w[:, 0]) + lfilter([1.0, -Phi[0, 0]], a, w[:, 1])
        return theta, rate

    def __call__(self, t):
        """Angles (N, 3) rad and rates (N, 3) rad/s at times ``t`` (N,) s within the knots."""
        t = np.asarray(t, dtype=float)
        k = self.knots
        i = np.clip(np.searchsorted(k, t, side="right") - 1, 0, len(k) - 2)
        h = (k[i + 1] - k[i])[:, None]
        u = ((t - k[i])[:, None]) / h
        y0, y1 = self.theta[i], self.theta[i + 1]
        m0, m1 = self.rate[i] * h, self.rate[i + 1] * h
        u2, u3 = u * u, u * u * u
        theta = ((2 * u3 - 3 * u2 + 1) * y0 + (u3 - 2 * u2 + u) * m0 + (3 * u2 - 2 * u3) * y1
                 + (u3 - u2) * m1)
        rate = ((6 * u2 - 6 * u) * y0 + (3 * u2 - 4 * u + 1) * m0 + (6 * u - 6 * u2) * y1
                + (3 * u2 - 2 * u) * m1) / h
        return theta, rate


# --- angular vibration bursts ------------------------------------------------------------------
class VibrationBursts:
    """Bursts of angular vibration of the slave body (RFU, rad). Bursts start as a Poisson process
    of ``rate_per_s`` on ``[0, t_end]``; each has an amplitude ``A`` (rad), frequency ``f`` (Hz)
    and duration ``d`` (s) drawn uniformly from their ranges, a random phase and a rotation axis
    ``u`` uniform on the sphere, and rotates the slave by
    ``theta(t) = u A sin^2(pi (t - t0) / d) sin(2 pi f (t - t0) + phase)`` for t0 <= t <= t0 + d
    (a Hann envelope: angle and rate continuous)."""

    def __init__(self, rate_per_s: float, amplitude_rad, frequency_hz, duration_s,
                 t_end: float, rng):
        starts = []
        t = 0.0
        while rate_per_s > 0.0:
            t += rng.exponential(1.0 / rate_per_s)
            if t > t_end:
                break
            starts.append(t)
        n = len(starts)

        def draw(lo_hi):
            lo, hi = lo_hi
            return rng.uniform(lo, hi, n) if hi > lo else np.full(n, float(lo))

        self.t0 = np.array(starts)
        self.amplitude = draw(amplitude_rad)
        self.omega = 2.0 * np.pi * draw(frequency_hz)
        self.duration = draw(duration_s)
        self.phase = rng.uniform(0.0, 2.0 * np.pi, n)
        axis = rng.standard_normal((n, 3))
        self.axis = axis / np.linalg.norm(axis, axis=1, keepdims=True) if n else axis

    def __call__(self, t):
        """Angles (N, 3) rad and rates (N, 3) rad/s at times ``t`` (N,) s."""
        t = np.asarray(t, dtype=float)
        order = np.argsort(t, kind="stable")
        ts = t[order]
        theta = np.zeros((len(t), 3))
        rate = np.zeros((len(t), 3))
        for t0, A, w, d, ph, u in zip(self.t0, self.amplitude, self.omega, self.duration,
                                       self.phase, self.axis):
            idx = order[np.searchsorted(ts, t0, "left"):np.searchsorted(ts, t0 + d, "right")]
            if not len(idx):
                continue
            s = t[idx] - t0
            k = math.pi / d
            env, denv = np.sin(k * s) ** 2, k * np.sin(2.0 * k * s)
            osc, dosc = np.sin(w * s + ph), w * np.cos(w * s + ph)
            theta[idx] += np.outer(A * env * osc, u)
            rate[idx] += np.outer(A * (denv * osc + env * dosc), u)
        return theta, rate


# --- the slave's attitude relative to the master ---------------------------------------------
class SlaveMount:
    """``C_rel(t) = C_mount exp([theta_f x]) exp([theta_v x])`` (slave body -> master body, RFU)
    with flexure ``theta_f`` and vibration ``theta_v`` (either None: absent), and its rate in slave
    axes ``w_rel = exp([theta_v x])^T J_r(theta_f) theta_f' + J_r(theta_v) theta_v'``."""

    def __init__(self, C_mount, flexure: Flexure | None = None,
                 vibration: VibrationBursts | None = None):
        self.C_mount = np.asarray(C_mount, dtype=float)
        self.flexure, self.vibration = flexure, vibration

    def angles(self, t):
        """(flexure angles, vibration angles), each (N, 3) rad or None."""
        return (None if self.flexure is None else self.flexure(t)[0],
                None if self.vibration is None else self.vibration(t)[0])

    def __call__(self, t):
        t = np.asarray(t, dtype=float)
        C = np.broadcast_to(self.C_mount, (len(t), 3, 3))
        w = np.zeros((len(t), 3))
        for process in (self.flexure, self.vibration):
            if process is None:
                continue
            theta, rate = process(t)
            m = np.flatnonzero(np.any(theta != 0.0, axis=1) | np.any(rate != 0.0, axis=1))
            if len(m) == len(t):
                E = rotvec_exp(theta)
                C = C @ E
                w = np.einsum("nji,nj->ni", E, w) + np.einsum("nij,nj->ni",
                                                              right_jacobian(theta), rate)
            elif len(m):
                E = rotvec_exp(theta[m])
                C = C.copy()
                C[m] = C[m] @ E
                w[m] = np.einsum("nji,nj->ni", E, w[m]) + np.einsum(
                    "nij,nj->ni", right_jacobian(theta[m]), rate[m])
        return C, w
