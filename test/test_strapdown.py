"""Strapdown mechanization against closed forms: stationary Earth-rate sensing, Schuler
oscillation, analytic trajectories whose exact IMU rate samples are computed by quadrature."""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.spatial.transform import Rotation

from transfer_alignment.nav import earth
from transfer_alignment.nav.attitude import dcm_from_euler, misalignment
from transfer_alignment.nav.strapdown import Strapdown, nav_rates

LAT0, LON0, H0 = math.radians(32.0), math.radians(119.0), 1000.0
ARCSEC = math.radians(1.0 / 3600.0)
_radii = np.vectorize(earth.radii)
_gravity = np.vectorize(earth.gravity)


# --- analytic trajectories and their exact IMU samples ----------------------------------------
class Motion:
    """Analytic attitude (pitch, roll, yaw with time derivatives) and ENU velocity/acceleration;
    position is the integral of the velocity on WGS-84 (solved to 1e-13)."""

    def __init__(self, euler, euler_rate, vel, acc, t_end):
        self.euler, self.euler_rate, self.vel, self.acc = euler, euler_rate, vel, acc
        sol = solve_ivp(self._pos_rate, (0.0, t_end), [LAT0, LON0, H0], method="DOP853",
                        rtol=1e-13, atol=[1e-15, 1e-15, 1e-9], dense_output=True)
        self.pos = sol.sol

    def _pos_rate(self, t, p):
        v = self.vel(np.atleast_1d(t))[0]
        r_m, r_n = earth.radii(p[0])
        return [v[1] / (r_m + p[2]), v[0] / ((r_n + p[2]) * math.cos(p[0])), v[2]]

    def rotation(self, t):
        pitch, roll, yaw = self.euler(t)
        return Rotation.from_euler("ZXY", np.stack([yaw, pitch, roll], axis=-1))

    def imu(self, t):
        """Body angular rate omega_ib^b and specific force f^b (RFU) at times t (M,)."""
        pitch, roll, yaw = self.euler(t)
        dpitch, droll, dyaw = self.euler_rate(t)
        ry = Rotation.from_euler("y", roll[:, None])
        rx = Rotation.from_euler("x", pitch[:, None])
        z = np.zeros_like(t)
        w_nb = (ry.inv().apply(rx.inv().apply(np.stack([z, z, dyaw], -1)))
                + ry.inv().apply(np.stack([dpitch, z, z], -1)) + np.stack([z, droll, z], -1))
        lat, _, h = self.pos(t)
        v, a = self.vel(t), self.acc(t)
        r_m, r_n = _radii(lat)
        w_ie = earth.OMEGA_IE * np.stack([z, np.cos(lat), np.sin(lat)], -1)
        w_en = np.stack([-v[:, 1] / (r_m + h), v[:, 0] / (r_n + h),
                         v[:, 0] * np.tan(lat) / (r_n + h)], -1)
        g_up = np.stack([z, z, _gravity(lat, h)], -1)
        C = self.rotation(t)
        gyro = w_nb + C.inv().apply(w_ie + w_en)
        accel = C.inv().apply(a + np.cross(2.0 * w_ie + w_en, v) + g_up)
        return gyro, accel

    def samples(self, stamps):
        """Exact rate samples: averages over (t_{k-1}, t_k] by 4-point Gauss-Legendre."""
        x, wq = np.polynomial.legendre.leggauss(4)
        t0, t1 = stamps[:-1], stamps[1:]
        nodes = (0.5 * (t0 + t1)[:, None] + 0.5 * (t1 - t0)[:, None] * x).ravel()
        gyro, accel = self.imu(nodes)
        n = len(t0)
        return ((gyro.reshape(n, 4, 3) * wq[None, :, None]).sum(1) / 2.0,
                (accel.reshape(n, 4, 3) * wq[None, :, None]).sum(1) / 2.0)

    def ins(self, t0=0.0, vertical="hold"):
        lat, lon, h = self.pos(t0)
        return Strapdown(t0, self.rotation(np.array([t0])).as_matrix()[0],
                         self.vel(np.array([t0]))[0], lat, lon, h, vertical=vertical)

    def errors(self, traj):
        """Max over the run of horizontal position error (m), velocity error (m/s) and
        attitude error (rad)."""
        lat, lon, h = self.pos(traj.t)
        r_m, r_n = _radii(lat)
        dpos = np.hypot((traj.lat - lat) * (r_m + h), (traj.lon - lon) * (r_n + h) * np.cos(lat))
        dvel = np.linalg.norm(traj.v_enu - self.vel(traj.t), axis=1)
        datt = (Rotation.from_quat(traj.q_xyzw) * self.rotation(traj.t).inv()).magnitude()
        return dpos.max(), dvel.max(), datt.max()


def coordinated_turn(speed=50.0, bank=math.radians(-30.0), t_end=120.0):
    """Level turn at constant height and speed; yaw rate g tan|bank| / V (left turn, left wing
    down: negative roll in the RFU convention)."""
    r = 9.8 * math.tan(-bank) / speed
    yaw = lambda t: 0.3 + r * t  # noqa: E731
    return Motion(lambda t: (0.0 * t, bank + 0.0 * t, yaw(t)),
                  lambda t: (0.0 * t, 0.0 * t, r + 0.0 * t),
                  lambda t: speed * np.stack([-np.sin(yaw(t)), np.cos(yaw(t)), 0.0 * t], -1),
                  lambda t: speed * r * np.stack([-np.cos(yaw(t)), -np.sin(yaw(t)), 0.0 * t], -1),
                  t_end)


def wobbling_flight(t_end=60.0, climb=0.0):
    """Straight flight (level unless ``climb`` m/s) with a 1.5 Hz conical wobble (pitch/roll in
    quadrature, 2 deg), a slow yaw sweep and a 0.7 Hz lateral velocity oscillation: exercises
    coning and sculling."""
    a, w = math.radians(2.0), 2.0 * math.pi * 1.5
    y0, y1, wy = 0.2, 0.3, 2.0 * math.pi / 40.0
    b, wv = 2.0, 2.0 * math.pi * 0.7
    return Motion(
        lambda t: (a * np.sin(w * t), a * np.cos(w * t), y0 + y1 * np.sin(wy * t)),
        lambda t: (a * w * np.cos(w * t), -a * w * np.sin(w * t), y1 * wy * np.cos(wy * t)),
        lambda t: np.stack([b * np.sin(wv * t), 60.0 + 0.0 * t, climb + 0.0 * t], -1),
        lambda t: np.stack([b * wv * np.cos(wv * t), 0.0 * t, 0.0 * t], -1),
        t_end)


def regular_stamps(rate_hz, t_end):
    return np.arange(round(t_end * rate_hz) + 1) / rate_hz


# --- continuous equations --------------------------------------------------------------------
def test_nav_rates_reproduce_analytic_trajectory_derivatives():
    motion = wobbling_flight(t_end=5.0, climb=3.0)
    t = np.array([1.234])
    gyro, accel = motion.imu(t)
    lat, lon, h = motion.pos(t)
    C = motion.rotation(t).as_matrix()[0]
    C_dot, v_dot, lat_dot, lon_dot, h_dot = nav_rates(C, motion.vel(t)[0], lat[0], h[0],
                                                      gyro[0], accel[0])
    e = 1e-3  # five-point central differences
    C_fd = sum(k * motion.rotation(t + j * e).as_matrix()[0]
               for j, k in ((-2, 1), (-1, -8), (1, 8), (2, -1))) / (12 * e)
    p_fd = sum(k * motion.pos(t + j * e)[:, 0]
               for j, k in ((-2, 1), (-1, -8), (1, 8), (2, -1))) / (12 * e)
    np.testing.assert_allclose(C_dot, C_fd, atol=1e-8)
    np.testing.assert_allclose(v_dot, motion.acc(t)[0], atol=1e-10)
    # rtol 1e-5: differences of lon ~ 2 rad lose ~1e-6 to rounding; R_N for R_M (0.5 %) or
    # dropping h (1.6e-4) would show.
    np.testing.assert_allclose([lat_dot, lon_dot, h_dot], p_fd, rtol=1e-5, atol=1e-14)


# --- 1. stationary INS with perfect data -----------------------------------------------------
@pytest.mark.parametrize("yaw_deg, vertical", [(0.0, "hold"), (60.0, "hold"), (-135.0, "hold"),
                                               (60.0, "free")])
def test_stationary_ins_with_perfect_sensors_stays_put(yaw_deg, vertical):
    C = dcm_from_euler(0.0, 0.0, math.radians(yaw_deg))
    gyro = C.T @ earth.earth_rate_enu(LAT0)
    accel = C.T @ np.array([0.0, 0.0, earth.gravity(LAT0, H0)])
    n = 600 * 200
    ins = Strapdown(0.0, C, np.zeros(3), LAT0, LON0, H0, vertical=vertical)
    traj = ins.run(np.arange(1, n + 1) / 200.0, np.tile(gyro, (n, 1)), np.tile(accel, (n, 1)))
    r_m, r_n = earth.radii(LAT0)
    north = np.abs(traj.lat - LAT0) * r_m
    east = np.abs(traj.lon - LON0) * r_n * math.cos(LAT0)
    assert max(north.max(), east.max(), np.abs(traj.h - H0).max()) < 1.0
    att = Rotation.from_quat(traj.q_xyzw) * Rotation.from_matrix(C).inv()
    assert att.magnitude().max() < ARCSEC


# --- 2. Schuler oscillation ------------------------------------------------------------------
def _stationary_north_velocity_error(yaw, gyro_error_b, accel_error_b, rate_hz, t_end):
    C = dcm_from_euler(0.0, 0.0, yaw)
    gyro = C.T @ earth.earth_rate_enu(LAT0) + gyro_error_b
    accel = C.T @ np.array([0.0, 0.0, earth.gravity(LAT0, H0)]) + accel_error_b
    t = regular_stamps(rate_hz, t_end)[1:]
    ins = Strapdown(0.0, C, np.zeros(3), LAT0, LON0, H0, vertical="hold")
    traj = ins.run(t, np.tile(gyro, (len(t), 1)), np.tile(accel, (len(t), 1)))
    return t, traj.v_enu[:, 1]


def _schuler_rate():
    """omega_s = sqrt(g / (R_M + h)) of the north channel (period about 84.4 min)."""
    return math.sqrt(earth.gravity(LAT0, H0) / (earth.radii(LAT0)[0] + H0))


# The single-axis Schuler solutions below leave out the Earth-rate couplings (Foucault
# rotation, phi_U <-> phi_E through omega_ie cos L); over one Schuler period at 32 N these
# change dV_N by about 1.3 % (accelerometer bias) and 2.4 % (east gyro drift) of its peak, hence
# the 5 % tolerance on one full period.


def test_north_accelerometer_bias_follows_schuler_oscillation():
    # dV_N'' = -w_s^2 dV_N, dV_N(0) = 0, dV_N'(0) = b  =>  dV_N = b / w_s sin(w_s t).
    b = 100e-6 * 9.80665
    yaw = math.radians(40.0)
    C = dcm_from_euler(0.0, 0.0, yaw)
    w_s = _schuler_rate()
    t, dvn = _stationary_north_velocity_error(yaw, np.zeros(3), C.T @ [0.0, b, 0.0], 20.0,
                                              2 * math.pi / w_s)
    expected = b / w_s * np.sin(w_s * t)
    assert np.abs(dvn - expected).max() < 0.05 * b / w_s


def test_east_gyro_drift_follows_schuler_oscillation():
    # dV_N' = g phi_E, phi_E' = -dV_N / R - eps  =>  dV_N'' + w_s^2 dV_N = -g eps,
    # dV_N(0) = dV_N'(0) = 0  =>  dV_N = -(g eps / w_s^2) (1 - cos(w_s t)) = -R eps (1 - cos).
    eps = math.radians(0.01) / 3600.0
    yaw = math.radians(-70.0)
    C = dcm_from_euler(0.0, 0.0, yaw)
    w_s = _schuler_rate()
    t, dvn = _stationary_north_velocity_error(yaw, C.T @ [eps, 0.0, 0.0], np.zeros(3), 20.0,
                                              2 * math.pi / w_s)
    r_eps = earth.gravity(LAT0, H0) * eps / w_s ** 2
    expected = -r_eps * (1.0 - np.cos(w_s * t))
    assert np.abs(dvn - expected).max() < 0.05 * 2.0 * r_eps


# --- 3. closed-form trajectory ---------------------------------------------------------------
def test_coordinated_turn_integrates_back_to_its_truth():
    motion = coordinated_turn()
    stamps = regular_stamps(200.0, 120.0)
    gyro, accel = motion.samples(stamps)
    traj = motion.ins().run(stamps[1:], gyro, accel)
    dpos, dvel, datt = motion.errors(traj)
    # Reached: 1e-11 rad, 1e-8 m/s, 2.4e-5 m. The position residual is the trapezoidal rule's
    # T^3/12 da/dt per step (7e-9 m, rotating with the turn so it stays bounded).
    assert dpos < 1e-3 and dvel < 1e-6 and datt < 0.001 * ARCSEC


# --- 4. variable steps -----------------------------------------------------------------------
def test_jittered_stamps_give_the_regular_solution():
    motion = wobbling_flight()
    regular = regular_stamps(200.0, 60.0)
    rng = np.random.default_rng(1)
    jittered = regular + rng.uniform(-0.1, 0.1, regular.size) / 200.0
    jittered[0] = 0.0
    for stamps in (regular, jittered):
        gyro, accel = motion.samples(stamps)
        dpos, dvel, datt = motion.errors(motion.ins().run(stamps[1:], gyro, accel))
        # Regular: 5e-5 m, 6.5e-7 m/s, 0.014 arcsec; jittered: 6e-5 m, 9.3e-7 m/s, 0.015 arcsec.
        # The equal-step 1/12 coning/sculling coefficients on jittered steps give 7e-6 m/s and
        # 0.5 arcsec.
        assert dpos < 1e-3 and dvel < 2e-6 and datt < 0.03 * ARCSEC


def test_coning_compensation_makes_attitude_error_fourth_order_in_dt():
    # A 2 deg conical wobble at 1.5 Hz: uncompensated coning gives an O(T^2) attitude drift
    # (26 arcsec at 200 Hz); the one-previous-sample correction leaves O(T^4).
    motion = wobbling_flight()
    errors = []
    for rate_hz in (100.0, 200.0):
        stamps = regular_stamps(rate_hz, 60.0)
        gyro, accel = motion.samples(stamps)
        errors.append(motion.errors(motion.ins().run(stamps[1:], gyro, accel))[2])
    assert errors[1] < 0.05 * ARCSEC
    assert errors[0] / errors[1] > 10.0


@pytest.mark.parametrize("dt", [0.0, -0.005, float("nan")])
def test_non_increasing_stamp_raises(dt):
    ins = Strapdown(1.0, np.eye(3), np.zeros(3), LAT0, LON0, H0)
    with pytest.raises(ValueError):
        ins.step(1.0 + dt, [0.0, 0.0, 0.0], [0.0, 0.0, 9.8])
    assert ins.t == 1.0


# --- 5. corrections --------------------------------------------------------------------------
def test_correct_attitude_removes_the_misalignment():
    C_true = dcm_from_euler(0.1, -0.2, 2.5)
    C_computed = Rotation.from_rotvec([0.03, -0.05, 0.2]).as_matrix() @ C_true
    ins = Strapdown(0.0, C_computed, np.zeros(3), LAT0, LON0, H0)
    ins.correct_attitude(misalignment(ins.C_b_n, C_true))
    np.testing.assert_allclose(ins.C_b_n, C_true, atol=1e-12)
    np.testing.assert_allclose(ins.euler, [0.1, -0.2, 2.5], atol=1e-12)
    # Small-angle definition of MODEL.md: C' = (I - [phi x]) C, phi_U positive -> yaw decreases.
    ins = Strapdown(0.0, C_true, np.zeros(3), LAT0, LON0, H0)
    ins.correct_attitude([0.0, 0.0, -1e-4])
    assert ins.euler[2] == pytest.approx(2.5 - 1e-4, abs=1e-10)


def test_setters_reset_and_copy():
    ins = Strapdown(0.0, np.eye(3), [1.0, 2.0, 0.5], LAT0, LON0, H0)
    np.testing.assert_allclose(ins.q, [0.0, 0.0, 0.0, 1.0])
    ins.set_velocity([3.0, -4.0, 0.25])
    ins.set_position(0.5, 2.0, 123.0)
    np.testing.assert_array_equal(ins.v_enu, [3.0, -4.0, 0.25])
    assert (ins.lat, ins.lon, ins.h) == (0.5, 2.0, 123.0)
    snapshot = ins.copy()
    ins.set_vertical(200.0, 0.0)
    g = earth.gravity(0.5, 200.0)
    for k in range(1, 11):
        ins.step(0.01 * k, earth.earth_rate_enu(0.5), [0.0, 0.0, g])
    assert ins.h == 200.0 and ins.v_enu[2] == 0.0  # held vertical channel
    assert snapshot.t == 0.0 and snapshot.h == 123.0 and snapshot.v_enu[2] == 0.25
    ins.reset(5.0, dcm_from_euler(0.0, 0.0, 1.0), np.zeros(3), LAT0, LON0, H0)
    assert ins.t == 5.0 and ins.euler[2] == pytest.approx(1.0)


def test_free_vertical_channel_follows_a_climb():
    motion = wobbling_flight(t_end=30.0, climb=5.0)
    stamps = regular_stamps(200.0, 30.0)
    gyro, accel = motion.samples(stamps)
    traj = motion.ins(vertical="free").run(stamps[1:], gyro, accel)
    dpos, dvel, datt = motion.errors(traj)
    assert dpos < 1e-3 and dvel < 2e-6 and datt < 0.03 * ARCSEC
    assert np.abs(traj.h - motion.pos(traj.t)[2]).max() < 1e-4


# --- 6. the compiled mechanization against the pure-Python reference -------------------------
def _assert_same_state(a, b):
    """Two strapdowns in the same state to rounding."""
    assert a.t == b.t
    np.testing.assert_allclose(a.q, b.q, rtol=0.0, atol=1e-14)
    np.testing.assert_allclose(a.v_enu, b.v_enu, rtol=1e-13, atol=1e-12)
    np.testing.assert_allclose([a.lat, a.lon, a.h], [b.lat, b.lon, b.h], rtol=1e-14,
                               atol=1e-12)


@pytest.mark.parametrize("vertical", ["hold", "free"])
def test_compiled_strapdown_follows_the_reference_through_the_aligner_calls(vertical):
    """Uneven stamps, feedback corrections, setters, copies and a reset between steps, as the
    aligner makes them: the compiled Strapdown equals the pure-Python reference to rounding."""
    from reference_strapdown import ReferenceStrapdown

    rng = np.random.default_rng(7)
    C = dcm_from_euler(0.05, -0.1, 2.0)
    args = (0.0, C, [40.0, -30.0, 1.0], LAT0, LON0, H0)
    new, ref = Strapdown(*args, vertical=vertical), ReferenceStrapdown(*args, vertical=vertical)
    t = 0.0
    for k in range(4000):
        t += 0.005 * (1.0 + 0.2 * rng.uniform(-1.0, 1.0)) * (3.0 if k % 997 == 0 else 1.0)
        w = (C.T @ earth.earth_rate_enu(LAT0) + rng.normal(0.0, 0.2, 3)).tolist()
        f = (C.T @ [0.0, 0.0, 9.8] + rng.normal(0.0, 2.0, 3)).tolist()
        new.step(t, w, f)
        ref.step(t, w, f)
        if k % 20 == 19:                      # a filter epoch with feedback
            phi, dv = rng.normal(0.0, 1e-3, 3), rng.normal(0.0, 0.1, 3)
            for ins in (new, ref):
                ins.correct_attitude(phi)
                ins.set_velocity(ins.v_enu - dv)
                ins.set_position(ins.lat - 1e-8, ins.lon + 1e-8, ins.h)
                ins.set_vertical(ins.h + 0.5, 0.1)
            _assert_same_state(new, ref)
        if k == 2500:
            snapshot = new.copy()
            for ins in (new, ref):
                ins.reset(t, C, [10.0, 5.0, 0.0], LAT0 + 0.01, LON0, H0)
    _assert_same_state(new, ref)
    assert snapshot.t < new.t and snapshot.lat != new.lat   # the copy is independent


def test_run_equals_step_by_step_and_stops_at_a_bad_stamp():
    rng = np.random.default_rng(3)
    t = 0.005 * np.arange(1, 501)
    w, f = rng.normal(0.0, 0.1, (500, 3)), rng.normal(0.0, 1.0, (500, 3)) + [0.0, 0.0, 9.8]
    a, b = (Strapdown(0.0, np.eye(3), [5.0, 5.0, 0.0], LAT0, LON0, H0) for _ in range(2))
    traj = a.run(t, w, f)
    for tk, wk, fk in zip(t, w, f):
        b.step(tk, wk, fk)
    _assert_same_state(a, b)
    np.testing.assert_array_equal(traj.q_xyzw[-1], b.q)
    assert traj.t.shape == (500,) and traj.v_enu.shape == (500, 3)
    bad = t.copy()
    bad[300] = bad[299]
    c = Strapdown(0.0, np.eye(3), [5.0, 5.0, 0.0], LAT0, LON0, H0)
    with pytest.raises(ValueError, match="sample 300"):
        c.run(bad, w, f)
    assert c.t == t[299]
    with pytest.raises(ValueError, match="as many stamps"):
        c.run(t[:10] + 10.0, w, f)


def test_feed_equals_compensated_steps_in_python():
    """``feed``: FLU -> RFU, minus the compensation, step, sum of the compensated specific
    force and latest rate, bit for bit as the per-sample Python it replaces."""
    rng = np.random.default_rng(4)
    t = 0.005 * np.arange(1, 201)
    w, f = rng.normal(0.0, 0.1, (200, 3)), rng.normal(0.0, 1.0, (200, 3)) + [0.0, 0.0, 9.8]
    gc, ac = rng.normal(0.0, 1e-4, 3).tolist(), rng.normal(0.0, 1e-3, 3).tolist()
    a, b = (Strapdown(0.0, np.eye(3), [5.0, 5.0, 0.0], LAT0, LON0, H0) for _ in range(2))
    rows = [(tk, *wk, *fk) for tk, wk, fk in zip(t.tolist(), w.tolist(), f.tolist())]
    nav = np.empty((200, 4)), np.empty((200, 3))
    sums, last = a.feed(rows, gc, ac, [1.0, 2.0, 3.0], nav)
    s = [1.0, 2.0, 3.0]
    for k, (tk, (gx, gy, gz), (fx, fy, fz)) in enumerate(zip(t.tolist(), w.tolist(),
                                                             f.tolist())):
        gyro = (-gy - gc[0], gx - gc[1], gz - gc[2])
        accel = (-fy - ac[0], fx - ac[1], fz - ac[2])
        b.step(tk, gyro, accel)
        for i in range(3):
            s[i] += accel[i]
        # nav_out: the attitude and velocity after each sample
        assert (nav[0][k] == b.q).all() and (nav[1][k] == b.v_enu).all()
    np.testing.assert_array_equal(np.r_[a.q, a.v_enu, a.lat, a.lon, a.h, a.t],
                                  np.r_[b.q, b.v_enu, b.lat, b.lon, b.h, b.t])
    assert sums == tuple(s) and last == gyro
    c = Strapdown(0.0, np.eye(3), [5.0, 5.0, 0.0], LAT0, LON0, H0)
    with pytest.raises(ValueError, match="sample 100"):
        c.feed(rows[:100] + rows[99:], gc, ac, [0.0, 0.0, 0.0])
    assert c.t == t[99]
    with pytest.raises(ValueError, match="nav_out"):
        c.feed(rows[100:], gc, ac, [0.0, 0.0, 0.0], (np.empty((99, 4)), np.empty((99, 3))))
