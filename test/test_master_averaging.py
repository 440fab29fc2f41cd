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
        z, n = loop.averaged_residual()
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


def _random_loop(rng, model: str, attitude: str, lever: bool):
    """A loop of ``model`` with a random mounting (and lever arm) and random held master
    samples around a random attitude: (loop, held samples' master rates)."""
    p = P.validate({"model": model, "attitude_measurement": attitude,
                    "lever_arm_m": rng.normal(0.0, 3.0, 3).tolist() if lever else [0.0] * 3,
                    "mounting_rpy_deg": rng.normal(0.0, 2.0, 3).tolist()})
    q0 = Rotation.random(random_state=rng)
    m0 = MasterNavSample(0.0, q0.as_quat(), rng.normal(0.0, 50.0, 3), LAT, LON, H)
    loop = ErrorStateLoop(p, ImuSample(0.0, (0.0, 0.0, 0.0), (0.0, 0.0, 9.8)), m0)
    rates = {}
    for k in range(int(rng.integers(1, 9))):
        t = 0.02 * (k + 1)
        qm = (Rotation.from_rotvec(rng.normal(0.0, 0.05, 3)) * q0).as_quat()
        m = MasterNavSample(t, qm, rng.normal(0.0, 50.0, 3), LAT, LON, H)
        qs = (Rotation.from_rotvec(rng.normal(0.0, 0.02, 3)) * Rotation.random(
            random_state=rng)).as_quat() if k == 0 else (Rotation.from_rotvec(
                rng.normal(0.0, 0.01, 3)) * q0).as_quat()
        loop.average.hold(m, qs, rng.normal(0.0, 50.0, 3))
        rates[t] = None if rng.random() < 0.3 else (rng.normal(0.0, 0.3, 3), np.zeros(3))
    loop._gyro_at = rates.get
    return loop


def _rate(loop, m):
    """The master rate at a held sample's stamp, the slave's where there is none."""
    rate = loop._gyro_at(m.t)
    return loop._slave_rate_master_flu() if rate is None else rate[0]


@pytest.mark.parametrize("model", ["paper12", "mount15", "full15", "full21"])
@pytest.mark.parametrize("attitude", ["euler", "dcm"])
def test_the_compiled_mean_residual_is_the_mean_of_the_numpy_residuals(model, attitude):
    """model/residuals.py against ErrorStateLoop.residual (core_measurement at the reference
    over the lever arm and mounting), random problems: mountings, lever arms, attitudes (one
    far from the reference: the Euler wrap), master rates given or the slave's."""
    rng = np.random.default_rng(11)
    for trial in range(40):
        loop = _random_loop(rng, model, attitude, lever=trial % 2 == 0)
        z, n = loop.averaged_residual()
        held = loop.average.held
        assert n == len(held)
        want = sum(loop.residual(m, q, v, _rate(loop, m)) for m, q, v in held) / n
        np.testing.assert_allclose(z, want, rtol=1e-12, atol=1e-12)


def test_the_compiled_master_reference_is_the_numpy_one():
    """model/residuals.master_reference against dcm_from_quat, dcm_rfu_from_flu of C_m C_mount
    and align/reference.slave_point, with and without a lever arm; a quaternion without
    direction raises as dcm_from_quat does."""
    from transfer_alignment.align.reference import mounting_dcm_flu, slave_point
    from transfer_alignment.model.residuals import master_reference
    from transfer_alignment.nav import attitude as att

    rng = np.random.default_rng(6)
    for trial in range(20):
        q = Rotation.random(random_state=rng).as_quat() * rng.uniform(0.5, 2.0)
        m = MasterNavSample(0.0, q, rng.normal(0.0, 50.0, 3), rng.uniform(-1.3, 1.3), LON,
                            rng.uniform(0.0, 9e3))
        C_mount = mounting_dcm_flu(rng.normal(0.0, 2.0, 3))
        r = rng.normal(0.0, 3.0, 3) if trial % 2 else np.zeros(3)
        w = rng.normal(0.0, 0.3, 3)
        C_m = att.dcm_from_quat(q)
        want = (C_m, att.dcm_rfu_from_flu(C_m @ C_mount), *slave_point(m, C_m, w, r))
        got = master_reference(m, w, C_mount, r)
        for a, b in zip(got, want):
            np.testing.assert_allclose(a, b, rtol=1e-14, atol=1e-14)
        assert (got[3], got[4], got[5]) == (m.lat, m.lon, m.h) or r.any()
    with pytest.raises(ValueError, match="no direction"):
        master_reference(m._replace(q_flu_enu=np.zeros(4)), w, C_mount, r)


def test_a_residual_the_kernel_cannot_form_goes_to_numpy():
    """A dcm residual beyond 172 deg (scipy's log map in numpy) and a quaternion without
    direction: the numpy residuals (which raise for the latter)."""
    rng = np.random.default_rng(2)
    loop = _random_loop(rng, "full15", "dcm", lever=True)
    m, q, v = loop.average.held[0]
    flipped = (Rotation.from_rotvec([0.0, 0.0, 3.1]) * Rotation.from_quat(q)).as_quat()
    loop.average.held[0] = (m, flipped, v)
    z, n = loop.averaged_residual()
    held = loop.average.held
    want = sum(loop.residual(m, q, v, _rate(loop, m)) for m, q, v in held) / n
    np.testing.assert_allclose(z, want, rtol=1e-12, atol=1e-12)
    loop.average.held[0] = (m, np.zeros(4), v)
    with pytest.raises(ValueError, match="no direction"):
        loop.averaged_residual()


def test_the_held_navigation_from_the_epoch_integration_is_that_of_sample_by_sample():
    """The slave navigation of the held samples taken from the epoch's one integration
    (Strapdown.feed nav_out) is bit for bit that of integrating every sample as it comes
    (reading ``sins`` after each step), also between the stamps (master 2 ms after them)."""
    p = P.validate({"model": "full21", "master_averaging": True})
    q0 = Rotation.from_euler("ZYX", [30.0, 2.0, -1.0], degrees=True)
    m0 = MasterNavSample(0.0, q0.as_quat(), np.array([40.0, 20.0, 0.0]), LAT, LON, H)
    rng = np.random.default_rng(8)
    imu = [ImuSample(0.005 * (i + 1), tuple(rng.normal(0.0, 0.1, 3)),
                     tuple(np.array([0.3, -0.2, 9.8]) + rng.normal(0.0, 0.5, 3)))
           for i in range(200)]
    loops = [ErrorStateLoop(p, ImuSample(0.0, (0.0, 0.0, 0.0), (0.0, 0.0, 9.8)), m0)
             for _ in range(2)]
    buf = MasterBuffer()
    for k in range(60):
        buf.add(MasterNavSample(0.002 + 0.02 * k, q0.as_quat(), np.array([40.0, 20.0, 0.0]),
                                LAT, LON, H))
    epochs = 0
    for s in imu:
        due = [lp.step(s) for lp in loops]
        loops[1].sins                        # integrated now: the held read at once
        for lp in loops:
            lp.observe_master(buf, lambda t: None)
        if due[0]:
            a, b = (lp.average.held for lp in loops)
            assert len(a) == len(b) > 0
            for (ma, qa, va), (mb, qb, vb) in zip(a, b):
                assert ma.t == mb.t and (qa == qb).all() and (va == vb).all()
            assert (loops[0].averaged_residual()[0]
                    == loops[1].averaged_residual()[0]).all()
            for lp in loops:
                lp.epoch(s.t, None, None)            # coasting; a new average
            epochs += 1
    assert epochs >= 9


def test_a_short_run_equals_the_per_candidate_numpy_residuals_to_rounding(monkeypatch):
    """The default bank on a short flight: the compiled mean residual and the master reads
    shared between the candidates against each candidate's own reads and numpy residuals."""
    from transfer_alignment.align.aligner import Aligner
    from transfer_alignment.align.bank import ModelBank
    from transfer_alignment.eval.run import flight_events, installation_params
    from transfer_alignment.sim import load_scenario, simulate

    flight = simulate(load_scenario({"extends": "short", "duration_s": 20.0,
                                     "align_duration_s": 15.0}), seed=5)
    p = installation_params(flight.truth)
    fast = Aligner(p).run(flight_events(flight))

    def numpy_mean(self, rate_at, slave_rate, C_mount_flu, lever_arm_m, nv, attitude,
                   residual):
        rates = [rate_at(m.t) for m, _, _ in self.held]
        return sum(residual(m, q, v, slave_rate() if r is None else r[0])
                   for (m, q, v), r in zip(self.held, rates)) / len(self.held)

    def own_reads(self, master, gyro_at):
        for lp in self.loops:
            lp.observe_master(master, gyro_at)

    monkeypatch.setattr(MasterAverage, "mean_residual", numpy_mean)
    monkeypatch.setattr(ModelBank, "observe_master", own_reads)
    slow = Aligner(p).run(flight_events(flight))
    assert len(fast) == len(slow) > 100
    assert any(o.model_weights for o in fast)
    for a, b in zip(fast, slow):
        assert (a.t, a.state, a.reason) == (b.t, b.state, b.reason)
        for f in ("phi_enu", "gyro_bias_flu", "accel_bias_flu", "phi_std", "innovation"):
            np.testing.assert_allclose(getattr(a, f), getattr(b, f), rtol=1e-8, atol=1e-15)
        np.testing.assert_allclose(a.nav.q_flu_enu, b.nav.q_flu_enu, rtol=0, atol=1e-12)
        np.testing.assert_allclose(a.nav.v_enu, b.nav.v_enu, rtol=0, atol=1e-9)
        np.testing.assert_allclose(list(a.model_weights.values()),
                                   list(b.model_weights.values()), rtol=1e-8, atol=1e-12)
