"""``master_averaging``: the residual of a filter epoch as the mean over every master sample
within it (align/averaging.py), its noise the master's over their number."""
import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from transfer_alignment.align import params as P
from transfer_alignment.align.averaging import MasterAverage
from transfer_alignment.align.loop import ErrorStateLoop, measurement_noise
from transfer_alignment.align.sync import MasterBuffer
from transfer_alignment.align.types import ImuSample, MasterNavSample
from transfer_alignment.model import augmented as aug
from transfer_alignment.nav import earth

DEG = math.pi / 180
LAT, LON, H = 0.6, 0.2, 500.0


def test_the_slave_between_two_stamps_is_the_constant_rate_rotation_and_linear_velocity():
    """At a constant body rate the attitude between two stamps is the rotation by the rate
    times the elapsed time (scipy), the velocity under a constant acceleration linear."""
    q0 = Rotation.from_euler("ZYX", [40.0, 5.0, -20.0], degrees=True)
    w, dt = np.array([0.3, -0.2, 0.5]), 0.005           # rad/s (body), s
    a, v0 = np.array([1.0, -2.0, 0.3]), np.array([50.0, 10.0, -1.0])
    q1 = q0 * Rotation.from_rotvec(w * dt)
    avg = MasterAverage(10.0, q0.as_quat(), v0)
    for u in (0.0, 0.3, 0.5, 0.9, 1.0):
        q, v = avg.slave_at(10.0 + u * dt, 10.0 + dt, q1.as_quat(), v0 + a * dt)
        exact = q0 * Rotation.from_rotvec(w * u * dt)
        # slerp normalises the linear blend at such small angles: O(angle^3), 1e-10 rad here.
        assert (Rotation.from_quat(q).inv() * exact).magnitude() < 1e-9
        np.testing.assert_allclose(v, v0 + a * u * dt, atol=1e-12)


def test_the_mean_of_n_residuals_takes_the_master_covariance_over_n():
    p = P.validate({"installation_velocity_noise_m_s": 0.03,
                    "installation_attitude_noise_deg": 0.002})
    L = aug.layout("full15", False, False)
    V, A = np.diag([1e-4, 2e-4, 3e-4]), np.diag([1e-8, 2e-8, 3e-8])
    lever = np.diag([4e-6, 5e-6, 6e-6])
    m = MasterNavSample(0.0, np.array([0.0, 0.0, 0.0, 1.0]), np.zeros(3), LAT, LON, H, A, V)
    R, src = measurement_noise(p, L, m, np.eye(3), lever, n_mean=5)
    assert src == "messages"
    iv, ia = 0.03, 0.002 * DEG
    np.testing.assert_allclose(R[L.meas_velocity, L.meas_velocity],
                               (V + lever) / 5 + iv**2 * np.eye(3))
    np.testing.assert_allclose(R[L.meas_attitude, L.meas_attitude], A / 5 + ia**2 * np.eye(3))


def _at_rest(offset_s: float, epochs: int, sv: float, sa_rad: float, seed: int = 3):
    """The means of a loop's epoch residuals (full15, dcm residual) for a slave at rest with
    exact samples at 200 Hz, and a 50 Hz master (stamps ``offset_s`` after slave stamps) of
    truth plus white noise: ``sv`` m/s per velocity axis, ``sa_rad`` per ENU rotation axis;
    (means, count per epoch)."""
    rng = np.random.default_rng(seed)
    g = earth.gravity(LAT, H)
    w_ie = earth.earth_rate_enu(LAT)                    # ENU = the body axes here
    q_flu_enu = np.array([0.0, 0.0, 0.0, 1.0])          # FLU axes along E, N, U
    gyro, accel = tuple(w_ie), (0.0, 0.0, g)
    p = P.validate({"model": "full15", "attitude_measurement": "dcm", "master_averaging": True})
    truth = MasterNavSample(0.0, q_flu_enu, np.zeros(3), LAT, LON, H)
    loop = ErrorStateLoop(p, ImuSample(0.0, gyro, accel), truth)
    buf = MasterBuffer(max_gap_s=1.0)             # holds 10 s: fed as the flight goes
    k = 0

    def master_until(t_end):
        nonlocal k
        while k * 0.02 + offset_s <= t_end:
            rot = Rotation.from_rotvec(rng.normal(0.0, sa_rad, 3))       # about ENU
            q = (rot * Rotation.from_quat(q_flu_enu)).as_quat()
            buf.add(MasterNavSample(k * 0.02 + offset_s, q, rng.normal(0.0, sv, 3), LAT, LON, H))
            k += 1

    means, counts = [], []
    t = 0.0
    for e in range(epochs):
        for i in range(20):
            t = (20 * e + i + 1) * 0.005
            master_until(t + 0.02)
            loop.step(ImuSample(t, gyro, accel))
            loop.observe_master(buf, lambda t_m: None)
        z, n = loop.averaged_residual(None)
        means.append(z)
        counts.append(n)
        loop.average.restart(t, loop.sins.q, loop.sins.v_enu)
    return np.array(means), counts


@pytest.mark.parametrize("offset_s", [0.0, 0.0025])
def test_the_epoch_mean_over_white_master_noise_has_the_variance_over_n_by_monte_carlo(offset_s):
    """Monte Carlo through the loop: the slave at rest, exact; the master truth plus white
    noise at 50 Hz; 10 Hz epochs: five samples per epoch, the mean's variance the sample
    variance over five (the 2.5 ms offset: the slave read between its stamps)."""
    sv, sa = 0.01, 0.005 * DEG
    means, counts = _at_rest(offset_s, 400, sv, sa)
    assert set(counts) == {5}
    L = aug.layout("full15", False, False)
    var_v = means[:, L.meas_velocity].var(axis=0)
    var_a = means[:, L.meas_attitude].var(axis=0)
    # 400 draws per axis: the variance to about 7 % (1 sigma); a single sample's is 5x.
    np.testing.assert_allclose(var_v, sv**2 / 5, rtol=0.25)
    np.testing.assert_allclose(var_a, sa**2 / 5, rtol=0.25)
    # Without the noise the means are the slave's own error: none.
    quiet, _ = _at_rest(offset_s, 20, 0.0, 0.0)
    assert np.abs(quiet).max() < 1e-9
