"""IMU sample timing (nav/sampling.py): the interval means of instantaneous samples, the rate at an
instant from either convention, and the strapdown fed both ways against closed-form coning and
sculling motions; the wrong reading is shown to cost the half-sample shift."""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from transfer_alignment.nav import earth
from transfer_alignment.nav.attitude import misalignment
from transfer_alignment.nav.sampling import IntervalMeans, value_at
from transfer_alignment.nav.strapdown import Strapdown
from transfer_alignment.sim.imu import rate_samples

LAT, H = math.radians(32.0), 100.0


def _stamps(rate_hz: float, t_end: float, jitter: float = 0.0, seed: int = 0) -> np.ndarray:
    dt = 1.0 / rate_hz
    t = np.arange(int(round(t_end * rate_hz)) + 1) * dt
    if jitter:
        t[1:] += np.random.default_rng(seed).uniform(-jitter, jitter, len(t) - 1) * dt
    return t


@pytest.mark.parametrize("jitter", [0.0, 0.3])
def test_interval_means_of_instantaneous_samples_are_exact_for_quadratics(jitter):
    t = _stamps(100.0, 0.5, jitter, seed=3)
    c = np.array([0.3, -1.2, 2.5])   # y = c0 + c1 t + c2 t^2 on every component

    def y(tt):
        return c[0] + c[1] * tt + c[2] * tt * tt

    def antiderivative(tt):
        return c[0] * tt + c[1] * tt ** 2 / 2 + c[2] * tt ** 3 / 3

    conv = IntervalMeans("instantaneous")
    conv.start(t[0], [y(t[0])] * 3, [y(t[0])] * 3)
    for k in range(1, len(t)):
        g, a = conv.mean(t[k], [y(t[k])] * 3, [2 * y(t[k])] * 3)
        exact = (antiderivative(t[k]) - antiderivative(t[k - 1])) / (t[k] - t[k - 1])
        if k == 1:   # the trapezoid: exact for the linear part only
            assert g[0] == pytest.approx(0.5 * (y(t[0]) + y(t[1])), rel=1e-12)
            continue
        np.testing.assert_allclose(g, [exact] * 3, rtol=1e-12)
        if k > 2:    # the accelerometer channels carry their own history (2 y after k = 1)
            np.testing.assert_allclose(a, [2 * exact] * 3, rtol=1e-12)


def test_mean_samples_pass_through_and_bad_modes_are_refused():
    conv = IntervalMeans("mean")
    conv.start(0.0, (1.0, 2.0, 3.0), (4.0, 5.0, 6.0))
    assert conv.mean(0.01, (7.0, 8.0, 9.0), (1.0, 1.0, 1.0)) == ((7.0, 8.0, 9.0), (1.0, 1.0, 1.0))
    with pytest.raises(ValueError, match="instantaneous"):
        IntervalMeans("average")


@pytest.mark.parametrize("mode", ["instantaneous", "mean"])
def test_value_at_reads_a_linear_rate_exactly_from_either_convention(mode):
    t = _stamps(50.0, 0.2, 0.2, seed=5)
    a, b = np.array([0.1, -0.2, 0.05]), np.array([0.5, 0.3, -0.7])
    if mode == "instantaneous":
        hist = [(tk, tuple(a + b * tk)) for tk in t]
    else:   # the mean of a linear rate over (t_{k-1}, t_k] is its value at the midpoint
        prev = np.concatenate([[t[0] - 0.02], t[:-1]])
        hist = [(tk, tuple(a + b * 0.5 * (tk + tp))) for tk, tp in zip(t, prev)]
    for query in (0.061, 0.1, t[-1] - 1e-4, t[-1]):
        value, slope = value_at(hist, query, mode)
        np.testing.assert_allclose(value, a + b * query, atol=1e-12)
        np.testing.assert_allclose(slope, b, atol=1e-9)
    value, _ = value_at(hist[:1], 0.0, mode)
    np.testing.assert_allclose(value, hist[0][1])
    # Without extrapolation, means beyond the latest midpoint read as the latest mean.
    value, slope = value_at(hist, t[-1], mode, extrapolate=False)
    if mode == "mean":
        assert value == hist[-1][1] and slope == (0.0, 0.0, 0.0)
    else:
        np.testing.assert_allclose(value, a + b * t[-1], atol=1e-12)


# --- closed-form motions -----------------------------------------------------------------
#: Coning: the rotation vector alpha (cos W t, sin W t, 0) in a fixed reference frame.
ALPHA, W_CONE = math.radians(1.0), 2 * math.pi * 2.0
#: Sculling: roll A sin(W t) about body x with a lateral velocity V sin(W t + phase) (ENU).
A_SCULL, W_SCULL, V_SCULL = math.radians(0.5), 2 * math.pi * 3.0, 0.05


def _coning(t):
    """C_b_ref (N, 3, 3), body rate (N, 3) rad/s (closed form: W sin a (-sin, cos, 0) +
    (0, 0, -W (1 - cos a))), velocity (N, 3) = 0 and its derivative."""
    t = np.atleast_1d(t)
    rv = ALPHA * np.stack([np.cos(W_CONE * t), np.sin(W_CONE * t), 0 * t], axis=1)
    w = np.stack([-W_CONE * math.sin(ALPHA) * np.sin(W_CONE * t),
                  W_CONE * math.sin(ALPHA) * np.cos(W_CONE * t),
                  np.full_like(t, -W_CONE * (1 - math.cos(ALPHA)))], axis=1)
    return Rotation.from_rotvec(rv).as_matrix(), w, np.zeros((len(t), 3)), np.zeros((len(t), 3))


def _sculling(t):
    """Roll A sin(W t) about body x, velocity V (sin(W t), 0.3 cos(W t), 0) ENU."""
    t = np.atleast_1d(t)
    roll = A_SCULL * np.sin(W_SCULL * t)
    C = Rotation.from_rotvec(np.stack([roll, 0 * t, 0 * t], axis=1)).as_matrix()
    w = np.stack([A_SCULL * W_SCULL * np.cos(W_SCULL * t), 0 * t, 0 * t], axis=1)
    s, c = np.sin(W_SCULL * t), np.cos(W_SCULL * t)
    v = V_SCULL * np.stack([s, 0.3 * c, 0 * t], axis=1)
    v_dot = V_SCULL * W_SCULL * np.stack([c, -0.3 * s, 0 * t], axis=1)
    return C, w, v, v_dot


def _truth(motion, t):
    """Nav attitude (C_b_n = exp(-[w_ie t x]) C_b_ref: the reference frame is inertial, so the
    body rate is omega_ib), body rate and specific force
    f_b = C^T (v_dot + 2 w_ie x v - g) at a fixed point (transport rate and position change
    below 1e-8 of the signals), ENU / RFU."""
    C_ref, w_b, v, v_dot = motion(t)
    w_ie = earth.earth_rate_enu(LAT)
    R = Rotation.from_rotvec(-np.outer(np.atleast_1d(t), w_ie)).as_matrix()
    C = R @ C_ref
    g = np.array([0.0, 0.0, -earth.gravity(LAT, H)])
    f = np.einsum("nji,nj->ni", C, v_dot + np.cross(2 * w_ie, v) - g)
    return C, v, w_b, f


def _run(motion, samples: str, reading: str, rate_hz=200.0, t_end=10.05):
    """Attitude error (rad) and velocity error (m/s) at t_end of the strapdown fed with the IMU
    sampled as ``samples`` and read as ``reading``; t_end is not a whole number of periods of
    either motion (where a time shift would not show in the attitude)."""
    t = _stamps(rate_hz, t_end)
    if samples == "mean":
        gyro, accel = rate_samples(lambda tt: _truth(motion, tt)[2:], t[1:], t[0])
    else:
        gyro, accel = _truth(motion, t[1:])[2:]
    C, v, w0, f0 = _truth(motion, t)
    sins = Strapdown(t[0], C[0], v[0], LAT, 0.0, H, vertical="hold")
    conv = IntervalMeans(reading)
    conv.start(t[0], w0[0], f0[0])
    for k in range(1, len(t)):
        sins.step(t[k], *conv.mean(t[k], gyro[k - 1], accel[k - 1]))
    return (float(np.abs(misalignment(sins.C_b_n, C[-1])).max()),
            float(np.abs(sins.v_enu[:2] - v[-1, :2]).max()))


@pytest.mark.parametrize("motion", [_coning, _sculling], ids=["coning", "sculling"])
def test_both_conventions_integrate_closed_form_motions_to_the_same_accuracy(motion):
    """Coning (1 deg half-angle, 2 Hz: 0.02 rad of coning drift over 10 s) and sculling (0.5 deg
    roll at 3 Hz with an in-phase lateral acceleration): each convention read as itself stays
    within the strapdown's own algorithm error; read as the other it is half a sample off."""
    att_m, vel_m = _run(motion, "mean", "mean")
    att_i, vel_i = _run(motion, "instantaneous", "instantaneous")
    att_wrong, vel_wrong = _run(motion, "instantaneous", "mean")
    att_wrong2, vel_wrong2 = _run(motion, "mean", "instantaneous")
    # Algorithm error below 2e-6 rad (0.4 arcsec, instantaneous: the quadratic's T^3 error;
    # means: the two-sample coning error) and 1e-4 m/s; the half-sample shift of a rate of
    # 0.22 rad/s (coning) or 0.08 rad/s (sculling) is about 5e-4 or 2e-4 rad at most.
    assert att_m < 2e-6 and att_i < 2e-6
    assert vel_m < 1e-4 and vel_i < 1e-4
    assert min(att_wrong, att_wrong2) > 50 * max(att_m, att_i)
    assert min(vel_wrong, vel_wrong2) > 100 * max(vel_m, vel_i)


def test_instantaneous_integration_converges_at_third_order():
    """Halving the interval cuts the instantaneous reading's coning error by about 8: the
    quadratic's T^3 error in the means (the trapezoid would give 4)."""
    e100 = _run(_coning, "instantaneous", "instantaneous", rate_hz=100.0)[0]
    e200 = _run(_coning, "instantaneous", "instantaneous", rate_hz=200.0)[0]
    assert e100 / e200 > 6.0


@pytest.mark.parametrize("mode", ["mean", "instantaneous"])
def test_a_row_is_the_stamp_with_the_means(mode):
    rng = np.random.default_rng(2)
    a, b = IntervalMeans(mode), IntervalMeans(mode)
    y = rng.normal(size=(6, 6))
    a.start(0.0, y[0, :3], y[0, 3:])
    b.start(0.0, y[0, :3], y[0, 3:])
    for k, t in enumerate([0.01, 0.021, 0.03, 0.042, 0.05], 1):
        g, acc = a.mean(t, tuple(y[k, :3]), tuple(y[k, 3:]))
        assert b.row(t, tuple(y[k, :3]), tuple(y[k, 3:])) == (t, *g, *acc)
        if mode == "mean":
            assert (g, acc) == (tuple(y[k, :3]), tuple(y[k, 3:]))
