"""The flight simulator against independent oracles: the project's strapdown on error-free
samples, closed forms at rest, the coordinated-turn relation, sample statistics against the
theory of the error processes, finite differences for the lever arm, and the scenario schema."""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from transfer_alignment.nav import attitude as att
from transfer_alignment.nav import earth
from transfer_alignment.nav.strapdown import Strapdown
from transfer_alignment.sim import environment as env
from transfer_alignment.sim import error_free, load_scenario, paper_groups, simulate
from transfer_alignment.sim import trajectory as traj
from transfer_alignment.sim.imu import DEG_H, DEG_SQRT_H, MG, UG

DEG = math.pi / 180.0


# --- helpers ---------------------------------------------------------------------------------
def _dcm_flu(q):
    return Rotation.from_quat(q).as_matrix()


def _angle_between(C_a, C_b):
    """Rotation angles (rad) of C_a^T C_b for stacks of DCMs."""
    return Rotation.from_matrix(np.swapaxes(C_a, 1, 2) @ C_b).magnitude()


def _euler_rfu(q_flu):
    """pitch, roll, yaw (rad) of FLU-body quaternions, attitude.py convention, vectorised."""
    C = _dcm_flu(q_flu) @ att.P_FLU_RFU
    return (np.arcsin(C[:, 2, 1]), np.arctan2(-C[:, 2, 0], C[:, 2, 2]),
            np.arctan2(-C[:, 0, 1], C[:, 1, 1]))


def _position_errors(lat, lon, h, lat_ref, lon_ref, h_ref):
    return np.array([earth.position_error_enu(*a) for a in zip(lat, lon, h, lat_ref, lon_ref,
                                                                h_ref)])


def _run_strapdown(t, gyro_flu, accel_flu, q_flu0, v0, lat0, lon0, h0, vertical):
    ins = Strapdown(t[0], att.dcm_rfu_from_flu(_dcm_flu(q_flu0)), v0, lat0, lon0, h0,
                    vertical=vertical)
    return ins.run(t[1:], att.flu_to_rfu(gyro_flu[1:]), att.flu_to_rfu(accel_flu[1:]))


def _short(**changes) -> dict:
    sc = load_scenario("short")
    for path, value in changes.items():
        node = sc
        keys = path.split("__")
        for k in keys[:-1]:
            node = node[k]
        node[keys[-1]] = value
    return sc


@pytest.fixture(scope="module")
def ideal_paper_flight():
    """An 834 s paper flight with error-free sensors (master navigation by the strapdown)."""
    return simulate(error_free("paper"), group=1)


# --- 1. exactness: the project's strapdown reproduces the truth ------------------------------
def test_strapdown_on_error_free_slave_reproduces_truth_after_834_s(ideal_paper_flight):
    f = ideal_paper_flight
    tr = f.truth
    assert f.slave.t[-1] == pytest.approx(834.0)
    out = _run_strapdown(f.slave.t, f.slave.gyro_flu, f.slave.accel_flu, tr.q_flu_enu[0],
                         tr.v_enu[0], tr.lat[0], tr.lon[0], tr.h[0], "free")
    k = np.arange(0, len(out.t), 100)
    dp = _position_errors(out.lat[k], out.lon[k], out.h[k], tr.lat[k + 1], tr.lon[k + 1],
                          tr.h[k + 1])
    assert np.linalg.norm(dp, axis=1).max() < 2.0          # the brief's bound; ~1e-3 m seen
    assert np.abs(out.v_enu - tr.v_enu[1:]).max() < 1e-3   # m/s
    C_ins = Rotation.from_quat(out.q_xyzw[k]).as_matrix() @ att.P_RFU_FLU
    assert _angle_between(_dcm_flu(tr.q_flu_enu[k + 1]), C_ins).max() < 1e-7   # rad


def test_compiled_strapdown_equals_the_reference_on_the_834_s_flight(ideal_paper_flight):
    """The compiled strapdown, stepped sample by sample as the aligner does, against the
    pure-Python reference mechanization (test/reference_strapdown.py) over the whole flight."""
    from reference_strapdown import ReferenceStrapdown

    f = ideal_paper_flight
    tr = f.truth
    args = (f.slave.t[0], att.dcm_rfu_from_flu(_dcm_flu(tr.q_flu_enu[0])), tr.v_enu[0],
            tr.lat[0], tr.lon[0], tr.h[0])
    ref = ReferenceStrapdown(*args, vertical="free").run(
        f.slave.t[1:], att.flu_to_rfu(f.slave.gyro_flu[1:]), att.flu_to_rfu(f.slave.accel_flu[1:]))
    ins = Strapdown(*args, vertical="free")
    step = ins.step
    for tk, wk, fk in zip(f.slave.t[1:].tolist(), att.flu_to_rfu(f.slave.gyro_flu[1:]).tolist(),
                          att.flu_to_rfu(f.slave.accel_flu[1:]).tolist()):
        step(tk, wk, fk)
    np.testing.assert_allclose(ins.q, ref.q_xyzw[-1], rtol=0.0, atol=1e-13)
    np.testing.assert_allclose(ins.v_enu, ref.v_enu[-1], rtol=0.0, atol=1e-10)   # m/s
    np.testing.assert_allclose([ins.lat, ins.lon], [ref.lat[-1], ref.lon[-1]], rtol=0.0,
                               atol=1e-14)                                       # rad
    assert ins.h == pytest.approx(ref.h[-1], abs=1e-8)                           # m


def test_master_strapdown_solution_on_error_free_imu_follows_truth(ideal_paper_flight):
    m, tm = ideal_paper_flight.master, ideal_paper_flight.truth.master
    np.testing.assert_array_equal(m.t, tm.t)
    dp = _position_errors(m.lat, m.lon, m.h, tm.lat, tm.lon, tm.h)
    assert np.linalg.norm(dp, axis=1).max() < 2.0
    assert _angle_between(_dcm_flu(tm.q_flu_enu), _dcm_flu(m.q_flu_enu)).max() < 1e-7


def test_jittered_stamps_and_environment_motion_stay_exact():
    """Irregular stamps, wing flexure and vibration bursts (true angular motion of the slave):
    error-free samples still integrate to the truth."""
    sc = error_free("short")
    sc["rates"]["stamp_jitter_s"] = 1e-3
    sc["complex"]["enabled"] = True
    for block in (sc["complex"]["slave"], sc["complex"]["master"]):
        block.update(gyro_markov_sigma_deg_h=0.0, gyro_scale_ppm=0.0, accel_scale_ppm=0.0)
    sc["complex"]["vibration"]["rate_per_s"] = 0.2
    f = simulate(sc, group=2)
    tr = f.truth
    assert np.ptp(np.diff(f.slave.t)) > 1e-3                       # stamps really jitter
    assert np.abs(tr.vibration_flu).max() > 0.01 * DEG
    assert np.abs(tr.flexure_flu).max() > 0.01 * DEG
    out = _run_strapdown(f.slave.t, f.slave.gyro_flu, f.slave.accel_flu, tr.q_flu_enu[0],
                         tr.v_enu[0], tr.lat[0], tr.lon[0], tr.h[0], "free")
    k = np.arange(0, len(out.t), 50)
    dp = _position_errors(out.lat[k], out.lon[k], out.h[k], tr.lat[k + 1], tr.lon[k + 1],
                          tr.h[k + 1])
    assert np.abs(dp).max() < 0.01                     # m (~1e-3 seen)
    C_ins = Rotation.from_quat(out.q_xyzw[k]).as_matrix() @ att.P_RFU_FLU
    # rad: the strapdown's two-sample coning on the flexure rate, whose slope jumps at the
    # jittered stamps, leaves ~1e-7 rad (1e-10 with regular stamps).
    assert _angle_between(_dcm_flu(tr.q_flu_enu[k + 1]), C_ins).max() < 1e-6


# --- 2. at rest: gravity up and Earth rate ----------------------------------------------------
def test_imu_at_rest_senses_gravity_up_and_earth_rate():
    sc = error_free("paper")
    sc.update(duration_s=10.0, align_duration_s=5.0, master_nav="truth")
    sc["trajectory"].update(kind="segments", initial_yaw_deg=30.0,
                            segments=[{"duration_s": 10.0, "speed_m_s": 0.0}])
    sc["trajectory"]["pitch"].update(trim_deg=5.0, swing_deg=0.0)
    f = simulate(sc)
    lat, h = f.truth.lat[0], f.truth.h[0]
    # Closed form of the master: C = Rz(yaw) Rx(pitch) Ry(roll), w = C^T w_ie, f = C^T [0, 0, g].
    C_m = att.dcm_flu_from_rfu(att.dcm_from_euler(5.0 * DEG, 0.0, 30.0 * DEG))
    ml = f.truth.master.lat[0]
    np.testing.assert_allclose(f.master.gyro_flu, np.tile(C_m.T @ earth.earth_rate_enu(ml),
                                                          (len(f.master.t), 1)), atol=1e-13)
    np.testing.assert_allclose(f.master.accel_flu, np.tile(
        C_m.T @ [0.0, 0.0, earth.gravity(ml, f.truth.master.h[0])], (len(f.master.t), 1)),
        atol=1e-9)
    # The slave, at rest too, on its lever arm: its own gravity, its own attitude.
    C_s = _dcm_flu(f.truth.q_flu_enu[0])
    np.testing.assert_allclose(f.slave.gyro_flu, np.tile(C_s.T @ earth.earth_rate_enu(lat),
                                                         (len(f.slave.t), 1)), atol=1e-13)
    np.testing.assert_allclose(f.slave.accel_flu, np.tile(
        C_s.T @ [0.0, 0.0, earth.gravity(lat, h)], (len(f.slave.t), 1)), atol=1e-9)
    assert np.abs(f.truth.v_enu).max() < 1e-12


# --- 3. the flight: coordinated turns, ranges, groups ----------------------------------------
def test_random_flight_turns_are_coordinated_within_the_paper_ranges(ideal_paper_flight):
    tm = ideal_paper_flight.truth.master
    pitch, roll, yaw = _euler_rfu(tm.q_flu_enu)
    yaw = np.unwrap(yaw)
    dt = np.diff(tm.t)[0]
    yaw_rate = (yaw[2:] - yaw[:-2]) / (2.0 * dt)
    V = np.linalg.norm(tm.v_enu, axis=1)[1:-1]
    g = np.array([earth.gravity(a, b) for a, b in zip(tm.lat[1:-1], tm.h[1:-1])])
    # Heading rate (clockwise) = g tan(bank) / V, i.e. yaw rate = -g tan(roll) / V.
    np.testing.assert_allclose(yaw_rate, -g * np.tan(roll[1:-1]) / V, atol=5e-5)
    assert 40.0 <= V.min() and V.max() <= 70.0
    assert np.degrees(np.abs(roll)).max() <= 30.0 + 1e-9
    roll_rate = np.gradient(roll, dt)
    steady_turn = (np.abs(roll_rate) < 1e-4) & (np.abs(roll) > 1.0 * DEG)
    assert steady_turn.sum() > 1000 and (roll[steady_turn] > 0).any() and (roll[steady_turn] < 0).any()
    assert np.degrees(np.abs(roll[steady_turn])).min() >= 20.0 - 1e-9
    # Level flight at constant height; the pitch is an attitude swing around a trim.
    assert np.abs(tm.v_enu[:, 2]).max() == 0.0 and np.ptp(tm.h) == 0.0
    assert 0.5 * DEG < np.ptp(pitch) < 8.0 * DEG
    # The heading really swings (several turns).
    assert np.ptp(yaw) > math.pi


def test_seven_groups_differ_and_are_reproducible_by_seed():
    sc = _short(master_nav="truth")
    flights = list(paper_groups(sc, n=7))
    assert [f.group for f in flights] == list(range(1, 8))
    ends = np.array([[f.truth.lat[-1], f.truth.lon[-1]] for f in flights])
    assert len(np.unique(ends.round(9), axis=0)) == 7
    assert len({tuple(f.truth.gyro_bias_flu) for f in flights}) > 1
    again = simulate(sc, group=4)
    np.testing.assert_array_equal(again.slave.gyro_flu, flights[3].slave.gyro_flu)
    np.testing.assert_array_equal(again.truth.q_flu_enu, flights[3].truth.q_flu_enu)
    other_seed = simulate(sc, seed=sc["seed"] + 1, group=4)
    assert not np.allclose(other_seed.truth.lat, again.truth.lat)


def test_complex_switch_keeps_trajectory_and_constant_biases():
    nominal = simulate(_short(master_nav="truth"), group=3)
    cx = _short(master_nav="truth")
    cx["complex"]["enabled"] = True
    rough = simulate(cx, group=3)
    np.testing.assert_array_equal(nominal.truth.master.q_flu_enu, rough.truth.master.q_flu_enu)
    np.testing.assert_array_equal(nominal.truth.gyro_bias_flu, rough.truth.gyro_bias_flu)
    assert rough.master.latency_s == cx["complex"]["master_latency_s"] > 0.0


# --- 4. sensor errors against their theory ---------------------------------------------------
def test_slave_constant_errors_appear_in_flu_axes_and_white_noise_matches_density():
    gyro_bias, accel_bias = [1.0, -2.0, 3.0], [0.1, -0.2, 0.3]
    sc = _short(master_nav="truth")
    sc["imu"]["slave"].update(sampling="fixed", gyro_bias_deg_h=gyro_bias,
                              accel_bias_mg=accel_bias)
    sc["rates"]["stamp_jitter_s"] = 1e-3
    f = simulate(sc, group=5)
    clean = simulate(error_free(sc), group=5)    # same trajectory and stamps, no errors
    np.testing.assert_array_equal(clean.slave.t, f.slave.t)
    dt = np.diff(np.concatenate([[f.slave.t[0] - 0.005], f.slave.t]))[:, None]
    e_g = f.slave.gyro_flu - clean.slave.gyro_flu
    e_a = f.slave.accel_flu - clean.slave.accel_flu
    arw = sc["imu"]["slave"]["gyro_arw_deg_sqrt_h"] * DEG_SQRT_H
    vrw = sc["imu"]["slave"]["accel_vrw_ug_sqrt_hz"] * UG
    n = len(dt)
    # Mean = configured constant (FLU), within 4 standard errors of the white noise.
    np.testing.assert_allclose(e_g.mean(0), np.array(gyro_bias) * DEG_H,
                               atol=4 * arw / math.sqrt(0.005 * n))
    np.testing.assert_allclose(e_a.mean(0), np.array(accel_bias) * MG,
                               atol=4 * vrw / math.sqrt(0.005 * n))
    np.testing.assert_allclose(f.truth.gyro_bias_flu, np.array(gyro_bias) * DEG_H)
    # Noise: per-sample std = density / sqrt(dt_k); relative sampling error 1/sqrt(2n) = 0.5 %.
    np.testing.assert_allclose(((e_g - e_g.mean(0)) * np.sqrt(dt)).std(0), arw, rtol=0.03)
    np.testing.assert_allclose(((e_a - e_a.mean(0)) * np.sqrt(dt)).std(0), vrw, rtol=0.03)
    # Successive samples are uncorrelated (white), 4 sigma = 4 / sqrt(n).
    w = (e_g - e_g.mean(0)) * np.sqrt(dt)
    rho = (w[1:] * w[:-1]).mean(0) / w.var(0)
    assert np.abs(rho).max() < 4.0 / math.sqrt(n)


def test_paper_default_constants_have_the_paper_magnitudes():
    f = simulate(_short(master_nav="truth"), group=6)
    np.testing.assert_allclose(np.abs(f.truth.gyro_bias_flu), 1.2 * DEG_H)
    np.testing.assert_allclose(np.abs(f.truth.accel_bias_flu), 0.1 * MG)
    np.testing.assert_allclose(np.abs(f.truth.master_errors.gyro_bias), 0.02 * DEG_H)
    np.testing.assert_allclose(np.abs(f.truth.master_errors.accel_bias), 0.05 * MG)


def test_markov_drift_has_its_stationary_std_and_correlation_time():
    rng = np.random.default_rng(7)
    sigma, tau, dt, n = np.array([1e-5, 2e-5, 5e-6]), np.array([50.0, 100.0, 20.0]), 1.0, 201
    runs = np.stack([env.markov_first_order(n, dt, sigma, tau, rng) for _ in range(3000)])
    # Stationary from the first sample: variance sigma^2 at every time (std error 2.6 %).
    for k in (0, n - 1):
        np.testing.assert_allclose(runs[:, k].std(0), sigma, rtol=0.06)
    # Correlation after tau is 1/e, after 2 tau 1/e^2 (std error ~0.016).
    for lag_tau in (1.0, 2.0):
        lag = np.round(lag_tau * tau / dt).astype(int)
        rho = [np.corrcoef(runs[:, 0, i], runs[:, lag[i], i])[0, 1] for i in range(3)]
        np.testing.assert_allclose(rho, math.exp(-lag_tau), atol=0.05)


def test_markov_drift_enters_the_slave_gyros():
    sc = _short(master_nav="truth")
    sc["complex"]["enabled"] = True
    sc["complex"]["slave"].update(gyro_scale_ppm=0.0, accel_scale_ppm=0.0)
    sc["complex"]["flexure"]["sigma_deg"] = [0.0, 0.0, 0.0]
    sc["complex"]["vibration"]["rate_per_s"] = 0.0
    sc["imu"]["slave"]["gyro_arw_deg_sqrt_h"] = 0.0
    f = simulate(sc, group=1)
    clean = simulate(error_free(sc), group=1)
    resid = f.slave.gyro_flu - clean.slave.gyro_flu - f.truth.gyro_bias_flu
    np.testing.assert_allclose(resid, f.truth.gyro_markov_flu, atol=1e-15)
    assert np.abs(f.truth.gyro_markov_flu).max() > 0.1 * DEG_H


def test_flexure_second_order_markov_matches_theory():
    rng = np.random.default_rng(11)
    sigma, beta = np.array([2e-3, 1e-3, 5e-4]), np.array([1.0, 2.0, 0.5])
    t = np.array([0.0, 2.0, 4.0, 4.0025, 6.0])   # 4.0025: between grid points (Hermite)
    a, r = [], []
    for _ in range(1500):
        fl = env.Flexure(sigma, beta, np.arange(1201) * 0.005, rng)
        th, rate = fl(t)
        a.append(th)
        r.append(rate)
    a, r = np.array(a), np.array(r)
    # Variance sigma^2, rate variance (beta sigma)^2 (std error of a std ~1.8 %).
    np.testing.assert_allclose(a.std(0), np.tile(sigma, (len(t), 1)), rtol=0.08)
    np.testing.assert_allclose(r[:, [0, 1, 2, 4]].std(0),
                               np.tile(beta * sigma, (4, 1)), rtol=0.08)
    # Autocorrelation (1 + beta tau) exp(-beta tau).
    for j, lag in ((1, 2.0), (2, 4.0)):
        rho = [np.corrcoef(a[:, 0, i], a[:, j, i])[0, 1] for i in range(3)]
        np.testing.assert_allclose(rho, (1 + beta * lag) * np.exp(-beta * lag), atol=0.08)


def test_flexure_and_vibration_rates_are_derivatives_of_their_angles():
    rng = np.random.default_rng(3)
    fl = env.Flexure([1e-3, 2e-3, 1e-3], [1.0, 3.0, 2.0],
                     np.cumsum(rng.uniform(0.004, 0.006, 1000)), rng)
    vb = env.VibrationBursts(2.0, [1e-3, 2e-3], [5.0, 15.0], [0.5, 1.5], 5.0, rng)
    t = np.linspace(0.3, 4.7, 777)
    h = 1e-6
    for proc in (fl, vb):
        fd = (proc(t + h)[0] - proc(t - h)[0]) / (2 * h)
        np.testing.assert_allclose(proc(t)[1], fd, atol=1e-7)
    # The relative attitude's rate: C^T dC/dt by finite differences.
    mount = env.SlaveMount(att.dcm_from_rotvec([0.01, -0.02, 0.03]), fl, vb)
    C, w = mount(t)
    dC = (mount(t + h)[0] - mount(t - h)[0]) / (2 * h)
    W = np.swapaxes(C, 1, 2) @ dC
    np.testing.assert_allclose(np.stack([W[:, 2, 1], W[:, 0, 2], W[:, 1, 0]], -1), w,
                               atol=1e-7)


# --- 5. lever arm and mounting ---------------------------------------------------------------
def test_slave_velocity_is_master_velocity_plus_lever_arm_rate(ideal_paper_flight):
    f = ideal_paper_flight
    tm, ts = f.truth.master, f.truth
    # Every master stamp is a slave stamp (no jitter): 200 Hz / 50 Hz.
    j = np.arange(1, len(tm.t) - 1)
    k = np.searchsorted(ts.t, tm.t[j] - 1e-9)
    assert np.abs(ts.t[k] - tm.t[j]).max() < 1e-9
    # omega_eb^b of the master by central differences of its attitude, plus transport rate.
    C = _dcm_flu(tm.q_flu_enu)
    dt = tm.t[j + 1] - tm.t[j - 1]
    dR = Rotation.from_matrix(np.swapaxes(C[j - 1], 1, 2) @ C[j + 1]).as_rotvec()
    # body rate relative to ENU, FLU axes (the mid-rotation of C_{j-1} -> C_{j+1})
    w_nb = dR / dt[:, None]
    w_en = np.array([earth.transport_rate_enu(a, b, v) for a, b, v in zip(tm.lat[j], tm.h[j],
                                                                           tm.v_enu[j])])
    w_eb = w_nb + np.einsum("nji,nj->ni", C[j], w_en)
    r = np.asarray(f.truth.lever_arm_m)
    expected = tm.v_enu[j] + np.einsum("nij,nj->ni", C[j], np.cross(w_eb, r))
    lever_term = np.einsum("nij,nj->ni", C[j], np.cross(w_eb, r))
    assert np.abs(lever_term).max() > 0.5                      # the check has teeth
    np.testing.assert_allclose(ts.v_enu[k], expected, atol=2e-3)
    # Position: slave = master + C_m r.
    d = np.array([earth.local_enu(ts.lat[i], ts.lon[i], ts.h[i], (tm.lat[jj], tm.lon[jj],
                                                                  tm.h[jj]))
                  for i, jj in zip(k[::200], j[::200])])
    np.testing.assert_allclose(d, np.einsum("nij,j->ni", C[j[::200]], r), atol=1e-3)


def test_slave_attitude_is_master_attitude_times_mounting(ideal_paper_flight):
    f = ideal_paper_flight
    tm, ts = f.truth.master, f.truth
    roll, pitch, yaw = ts.mounting_rpy_rad
    C_mount = Rotation.from_euler("ZYX", [yaw, pitch, roll]).as_matrix()
    np.testing.assert_allclose(C_mount, ts.C_mount_flu, atol=1e-15)
    k = np.arange(0, len(ts.t), 4)[:len(tm.t)]
    # The two local ENU frames differ by the lever arm over the Earth radius (~1e-6 rad).
    ang = _angle_between(_dcm_flu(tm.q_flu_enu) @ C_mount, _dcm_flu(ts.q_flu_enu[k]))
    assert ang.max() < 5e-6
    assert _angle_between(_dcm_flu(tm.q_flu_enu), _dcm_flu(ts.q_flu_enu[k])).min() > 5e-3


def test_complex_slave_attitude_includes_flexure_and_vibration():
    sc = _short(master_nav="truth")
    sc["complex"]["enabled"] = True
    sc["complex"]["vibration"]["rate_per_s"] = 0.2
    f = simulate(sc, group=2)
    tm, ts = f.truth.master, f.truth
    k = np.arange(0, len(ts.t), 4)[:len(tm.t)]
    C_rel = (ts.C_mount_flu @ Rotation.from_rotvec(ts.flexure_flu[k]).as_matrix()
             @ Rotation.from_rotvec(ts.vibration_flu[k]).as_matrix())
    ang = _angle_between(_dcm_flu(tm.q_flu_enu) @ C_rel, _dcm_flu(ts.q_flu_enu[k]))
    assert ang.max() < 5e-6


# --- the consumer's view ---------------------------------------------------------------------
def test_events_are_time_ordered_with_master_stamps_late_by_the_latency():
    sc = _short(master_nav="truth", duration_s=10.0, align_duration_s=5.0)
    sc["complex"]["enabled"] = True
    f = simulate(sc)
    ev = list(f.events())
    stamps = np.array([s for _, s, _ in ev])
    assert np.all(np.diff(stamps) >= 0.0)
    kinds = [k for k, _, _ in ev]
    assert kinds.count("slave_imu") == len(f.slave.t)
    assert kinds.count("master_nav") == kinds.count("master_imu") == len(f.master.t)
    nav = [(s, p) for k, s, p in ev if k == "master_nav"]
    np.testing.assert_allclose([s for s, _ in nav], f.master.t + 0.01, atol=1e-12)
    assert all(p.t == s for s, p in nav)


# --- vectorised helpers against nav/earth.py and attitude.py ---------------------------------
def test_vectorised_wgs84_and_rotations_match_the_scalar_reference():
    rng = np.random.default_rng(0)
    lat, lon, h = rng.uniform(-1.2, 1.2, 50), rng.uniform(-3, 3, 50), rng.uniform(-100, 9e3, 50)
    rm, rn = traj.radii(lat)
    np.testing.assert_allclose(np.array([earth.radii(a) for a in lat]), np.c_[rm, rn], rtol=1e-15)
    np.testing.assert_allclose(traj.gravity(lat, h), [earth.gravity(a, b) for a, b in
                                                       zip(lat, h)], rtol=1e-14)
    r = traj.geodetic_to_ecef(lat, lon, h)
    np.testing.assert_allclose(r, [earth.geodetic_to_ecef(*p) for p in zip(lat, lon, h)],
                               rtol=1e-14)
    la, lo, hh = traj.ecef_to_geodetic(r, lat + 1e-3)
    np.testing.assert_allclose(np.c_[la, lo, hh], np.c_[lat, lon, h], atol=1e-8)
    np.testing.assert_allclose(traj.enu_from_ecef(lat, lon),
                               [earth.ecef_to_enu_matrix(a, b) for a, b in zip(lat, lon)],
                               atol=1e-15)
    dm, dn = traj.radii_dlat(lat)
    rm2, rn2 = traj.radii(lat + 1e-6)
    rm1, rn1 = traj.radii(lat - 1e-6)
    np.testing.assert_allclose(np.c_[dm, dn], np.c_[rm2 - rm1, rn2 - rn1] / 2e-6, rtol=1e-6,
                               atol=1e-3)
    phi = rng.normal(0, 0.5, (20, 3))
    phi[0] = [1e-7, 0, 0]
    np.testing.assert_allclose(env.rotvec_exp(phi), [att.dcm_from_rotvec(p) for p in phi],
                               atol=1e-14)
    pitch, roll, yaw = rng.uniform(-1, 1, (3, 20))
    np.testing.assert_allclose(traj.dcm_from_euler(pitch, roll, yaw),
                               [att.dcm_from_euler(*e) for e in zip(pitch, roll, yaw)],
                               atol=1e-15)


def test_blends_are_c2_smooth():
    b = traj.Blend([0.0, 10.0, 30.0], [0.0, 4.0, 6.0], [1.0, 3.0, -2.0])
    t = np.linspace(-5, 45, 5001)
    x, x1, x2 = b(t)
    h = 1e-5
    np.testing.assert_allclose(x1, (b(t + h)[0] - b(t - h)[0]) / (2 * h), atol=1e-6)
    np.testing.assert_allclose(x2, (b(t + h)[1] - b(t - h)[1]) / (2 * h), atol=1e-5)
    for edge in (10.0, 14.0, 30.0, 36.0):         # value, slope and curvature continuous
        lo, hi = b(np.array([edge - 1e-9])), b(np.array([edge + 1e-9]))
        np.testing.assert_allclose(np.ravel(lo), np.ravel(hi), atol=1e-6)
    assert b(np.array([50.0]))[0][0] == -2.0 and b(np.array([-1.0]))[0][0] == 1.0


# --- 6. scenario validation ------------------------------------------------------------------
@pytest.mark.parametrize("change, field", [
    ({"imu": {"slave": {"gyro_arw_deg_sqrt_h": -1.0}}}, r"imu\.slave\.gyro_arw_deg_sqrt_h"),
    ({"imu": {"slave": {"gyro_arw": 0.1}}}, r"imu\.slave\.gyro_arw'"),
    ({"rates": {"slave_imu_hz": "fast"}}, r"rates\.slave_imu_hz"),
    ({"trajectory": {"random": {"speed_m_s": [70.0, 40.0]}}}, r"trajectory\.random\.speed_m_s"),
    ({"trajectory": {"kind": "spiral"}}, r"trajectory\.kind"),
    ({"trajectory": {"kind": "segments", "segments": [{"duration_s": 5.0}]}},
     r"trajectory\.segments\[0\]\.speed_m_s"),
    ({"trajectory": {"kind": "segments", "segments": [{"duration_s": 5.0, "speed_m_s": 0.0,
                                                       "bank_deg": 10.0}]}},
     r"trajectory\.segments\[0\]\.bank_deg"),
    ({"lever_arm_m": [1.0, 2.0]}, r"lever_arm_m"),
    ({"rates": {"master_nav_hz": 30.0}}, r"rates\.master_nav_hz"),
    ({"align_duration_s": 900.0}, r"align_duration_s"),
    ({"complex": {"flexure": {"beta_rad_s": 0.0}}}, r"complex\.flexure\.beta_rad_s"),
    ({"complex": {"vibration": {"frequency_hz": [5.0, 80.0]}}}, r"complex\.vibration\.frequency_hz"),
    ({"complex": {"enabled": "yes"}}, r"complex\.enabled"),
    ({"imu": {"master": {"sampling": "uniform"}}}, r"imu\.master\.sampling"),
])
def test_bad_scenario_field_raises_value_error_naming_it(change, field):
    with pytest.raises(ValueError, match=field):
        load_scenario(change)


def test_shipped_scenarios_load_and_extend_the_paper(tmp_path):
    paper, rough, short = (load_scenario(n) for n in ("paper", "paper_complex", "short"))
    assert paper["place"] == {"lat_deg": 32.0, "lon_deg": 119.0, "height_m": 3000.0}
    assert paper["duration_s"] - paper["align_duration_s"] == 600.0
    assert not paper["complex"]["enabled"] and rough["complex"]["enabled"]
    assert {k: v for k, v in rough.items() if k not in ("complex", "name", "description")} == \
        {k: v for k, v in paper.items() if k not in ("complex", "name", "description")}
    assert 60.0 <= short["duration_s"] <= 120.0
    # A user file extending a shipped one by name, with a bad field deep inside.
    p = tmp_path / "mine.yaml"
    p.write_text("extends: short\nplace: {lat_deg: 95.0}\n")
    with pytest.raises(ValueError, match=r"place\.lat_deg"):
        load_scenario(str(p))
    assert load_scenario({"extends": "paper", "complex": {"enabled": True}}) == rough | {
        "name": "paper", "description": paper["description"]}
    with pytest.raises(FileNotFoundError, match="paper_complex"):
        load_scenario("no_such_scenario")
