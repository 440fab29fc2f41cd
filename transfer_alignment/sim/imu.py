"""IMU outputs: stamps, exact rate samples of the true motion and the sensor error model.

An IMU outputs either rate samples (``mean``) or instantaneous samples (``instantaneous``, the
true rate and specific force at the stamp, with the same errors), :data:`OUTPUTS`, the
scenario's ``imu.<slave|master>.output``. A rate sample at stamp ``t_k`` is the average over
``(t_{k-1}, t_k]`` (the aligner's ``*_imu_sampling: mean``): the
true body rate and specific force of trajectory.py are integrated over each interval by
4-point Gauss-Legendre quadrature (exact for polynomials of degree 7; the motion is smooth at
the 5 ms scale) and divided by the interval, so a strapdown fed with error-free samples
reproduces the true motion up to its own algorithm error.

Sensor errors (per IMU, per body axis, FLU at the interface): constant gyro drift and
accelerometer bias, white noise given as densities (angle and velocity random walk), and, in
the complex environment, scale-factor errors and a first-order Markov gyro drift:

    gyro  = (1 + k_g) w + b_g + m_g(t_k) + n_g,   n_g ~ N(0, ARW^2 / dt_k)
    accel = (1 + k_a) f + b_a + n_a,              n_a ~ N(0, VRW^2 / dt_k)

with ``m_g`` realised on the nominal sample grid (markov_first_order).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from transfer_alignment.sim.environment import markov_first_order

#: Units: deg/h, mg, micro-g, deg/sqrt(h) to SI.
DEG_H = math.pi / 180.0 / 3600.0
MG = 9.80665e-3
UG = 9.80665e-6
DEG_SQRT_H = math.pi / 180.0 / 60.0
PPM = 1e-6

_GL_X, _GL_W = np.polynomial.legendre.leggauss(4)
#: What an IMU sample at a stamp is: the mean over the interval ending there, or the value there.
OUTPUTS = ("mean", "instantaneous")


def make_stamps(n: int, dt: float, jitter_s: float, rng) -> np.ndarray:
    """n stamps ``k dt + e_k`` (s) from 0, with Gaussian jitter of standard deviation
    ``jitter_s`` clipped to +-dt/4 (so the stamps stay increasing); ``e_0 = 0``."""
    t = np.arange(n) * dt
    if jitter_s > 0.0 and n > 1:
        e = np.clip(rng.standard_normal(n) * jitter_s, -0.25 * dt, 0.25 * dt)
        e[0] = 0.0
        t = t + e
    return t


def rate_samples(truth: Callable, t, t_prev0: float, chunk: int = 20000):
    """Exact rate samples at stamps ``t`` (N,): the averages of ``truth(times) -> (w (M, 3),
    f (M, 3))`` over ``(t_{k-1}, t_k]`` with ``t_{-1} = t_prev0``. Returns (gyro, accel) (N, 3)."""
    t = np.asarray(t, dtype=float)
    prev = np.concatenate([[t_prev0], t[:-1]])
    gyro, accel = np.empty((len(t), 3)), np.empty((len(t), 3))
    for a in range(0, len(t), chunk):
        t0, t1 = prev[a:a + chunk], t[a:a + chunk]
        nodes = (0.5 * (t0 + t1))[:, None] + (0.5 * (t1 - t0))[:, None] * _GL_X
        w, f = truth(nodes.ravel())
        m = len(t1)
        gyro[a:a + m] = 0.5 * np.einsum("nqi,q->ni", w.reshape(m, 4, 3), _GL_W)
        accel[a:a + m] = 0.5 * np.einsum("nqi,q->ni", f.reshape(m, 4, 3), _GL_W)
    return gyro, accel


def average_groups(t, t_prev0: float, samples, ratio: int):
    """Rate samples over groups of ``ratio`` consecutive intervals (N divisible by ratio): the
    interval-weighted mean, i.e. the rate sample a slower IMU would give at every ratio-th
    stamp."""
    t = np.asarray(t, dtype=float)
    dt = np.diff(np.concatenate([[t_prev0], t]))
    n = len(t) // ratio
    w = dt[:n * ratio].reshape(n, ratio)
    s = np.asarray(samples)[:n * ratio].reshape(n, ratio, -1)
    return np.einsum("nr,nri->ni", w, s) / w.sum(axis=1)[:, None]


@dataclass
class SensorErrors:
    """One IMU's errors, FLU axes, SI units: constant ``gyro_bias`` (rad/s) and ``accel_bias``
    (m/s^2), scale-factor errors ``gyro_scale``, ``accel_scale`` (dimensionless), white-noise
    densities ``gyro_arw`` (rad/s/sqrt(Hz)) and ``accel_vrw`` (m/s^2/sqrt(Hz)), first-order Markov
    gyro drift ``markov_sigma`` (rad/s) with correlation time ``markov_tau`` (s), per axis."""

    gyro_bias: np.ndarray
    accel_bias: np.ndarray
    gyro_scale: np.ndarray
    accel_scale: np.ndarray
    gyro_arw: float
    accel_vrw: float
    markov_sigma: np.ndarray
    markov_tau: np.ndarray

    @property
    def has_markov(self) -> bool:
        return bool(np.any(self.markov_sigma > 0.0))

    def apply(self, t, t_prev0: float, dt_nominal: float, gyro_flu, accel_flu, rng_noise,
              rng_markov):
        """Corrupt error-free samples (N, 3) at stamps ``t`` (N,). Returns (gyro, accel, markov
        drift (N, 3) rad/s or None)."""
        t = np.asarray(t, dtype=float)
        dt = np.diff(np.concatenate([[t_prev0], t]))[:, None]
        n = len(t)
        gyro = (1.0 + self.gyro_scale) * gyro_flu + self.gyro_bias
        accel = (1.0 + self.accel_scale) * accel_flu + self.accel_bias
        gyro = gyro + rng_noise.standard_normal((n, 3)) * (self.gyro_arw / np.sqrt(dt))
        accel = accel + rng_noise.standard_normal((n, 3)) * (self.accel_vrw / np.sqrt(dt))
        markov = None
        if self.has_markov:
            markov = markov_first_order(n, dt_nominal, self.markov_sigma, self.markov_tau,
                                        rng_markov)
            gyro = gyro + markov
        return gyro, accel, markov


def draw_vector(value, sampling: str, rng) -> np.ndarray:
    """A per-axis error (3,) from a scenario value (scalar or 3-list): ``fixed`` uses it as given
    (a scalar on all axes), ``random_sign`` keeps the magnitudes and draws each axis' sign,
    ``gaussian`` draws each axis from N(0, value^2)."""
    v = np.broadcast_to(np.asarray(value, dtype=float), (3,)).copy()
    if sampling == "random_sign":
        return v * np.where(rng.uniform(size=3) < 0.5, -1.0, 1.0)
    if sampling == "gaussian":
        return v * rng.standard_normal(3)
    if sampling == "fixed":
        return v
    raise ValueError(f"unknown error sampling {sampling!r}")


def draw_errors(imu_cfg: dict, complex_cfg: dict | None, rng) -> SensorErrors:
    """Sensor errors of one IMU from its validated scenario block (and its block of the complex
    environment, None when that is switched off); the draws always happen in the same order, so
    switching the environment on does not change the constant biases."""
    s = imu_cfg["sampling"]
    gyro_bias = draw_vector(imu_cfg["gyro_bias_deg_h"], s, rng) * DEG_H
    accel_bias = draw_vector(imu_cfg["accel_bias_mg"], s, rng) * MG
    c = complex_cfg or {}
    gyro_scale = draw_vector(c.get("gyro_scale_ppm", 0.0), s, rng) * PPM
    accel_scale = draw_vector(c.get("accel_scale_ppm", 0.0), s, rng) * PPM
    return SensorErrors(gyro_bias, accel_bias, gyro_scale, accel_scale,
                        imu_cfg["gyro_arw_deg_sqrt_h"] * DEG_SQRT_H,
                        imu_cfg["accel_vrw_ug_sqrt_hz"] * UG,
                        np.broadcast_to(np.asarray(c.get("gyro_markov_sigma_deg_h", 0.0),
                                                   float), (3,)) * DEG_H,
                        np.broadcast_to(np.asarray(c.get("gyro_markov_tau_s", 1.0), float),
                                        (3,)).copy())
