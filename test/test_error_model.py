"""The 12-state error model against independent oracles: finite differences of the nonlinear
navigation equations (F, G), of the measured attitude residual (H), and direct integrals of the
continuous-time system (discretisation)."""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import quad_vec
from scipy.linalg import expm
from scipy.spatial.transform import Rotation

from transfer_alignment.model import error_model as em
from transfer_alignment.nav import earth
from transfer_alignment.nav.attitude import dcm_from_euler, euler_from_dcm, skew
from transfer_alignment.nav.strapdown import nav_rates

# Central-difference steps per state: dlat, dlon (rad), dV (m/s), phi (rad), accel bias
# (m/s^2), gyro drift (rad/s).
STEPS = np.array([1e-5, 1e-5, 1e-2, 1e-2, 1e-5, 1e-5, 1e-5, 1e-3, 1e-3, 1e-5, 1e-5, 1e-5])
ROW_BLOCKS = {"position": slice(0, 2), "velocity": slice(2, 4), "attitude": slice(4, 7)}
COL_BLOCKS = {"position": slice(0, 2), "velocity": slice(2, 4), "attitude": slice(4, 7),
              "accel bias": slice(7, 9), "gyro drift": slice(9, 12)}


def vee(S):
    """Axial vector of the skew-symmetric part of a 3x3 matrix."""
    return 0.5 * np.array([S[2, 1] - S[1, 2], S[0, 2] - S[2, 0], S[1, 0] - S[0, 1]])


def random_truth(rng, v_up_max=20.0):
    """A navigation state and sensor inputs away from the poles (RFU body, ENU)."""
    C = Rotation.random(random_state=rng).as_matrix()
    lat = math.radians(rng.uniform(-75.0, 75.0))
    h = rng.uniform(-100.0, 12000.0)
    v = np.array([rng.uniform(-300, 300), rng.uniform(-300, 300), rng.uniform(-v_up_max, v_up_max)])
    gyro = rng.normal(0.0, 0.5, 3)
    accel = rng.normal(0.0, 8.0, 3) + C.T @ np.array([0.0, 0.0, 9.8])
    return C, v, lat, h, gyro, accel


def error_rate(truth, x, sensor_error=np.zeros(6)):
    """d/dt of the 12-state error of a navigator perturbed by x (and by an extra accel/gyro
    error ``sensor_error``, body), from the nonlinear rates of the truth and of the perturbed
    navigator.  Perturbation: lat + dlat, lon + dlon, v + [dVE, dVN, 0],
    C' = expm(-[phi x]) C, accel + [bax, bay, 0], gyro + eps; h and V_U unperturbed."""
    C, v, lat, h, gyro, accel = truth
    C0_dot, v0_dot, lat0_dot, lon0_dot, _ = nav_rates(C, v, lat, h, gyro, accel)
    C1 = expm(-skew(x[4:7])) @ C
    accel1 = accel + np.array([x[7], x[8], 0.0]) + sensor_error[0:3]
    gyro1 = gyro + x[9:12] + sensor_error[3:6]
    C1_dot, v1_dot, lat1_dot, lon1_dot, _ = nav_rates(
        C1, v + np.array([x[2], x[3], 0.0]), lat + x[0], h, gyro1, accel1)
    # E = C' C^T = expm(-[phi x]); E_dot E^T = -[omega x] with omega = phi_dot + O(phi phi_dot),
    # a term even in x that the central difference cancels.
    E = C1 @ C.T
    E_dot = C1_dot @ C.T + C1 @ C0_dot.T
    phi_dot = -vee(E_dot @ E.T)
    rate = np.zeros(12)
    rate[0] = lat1_dot - lat0_dot
    rate[1] = lon1_dot - lon0_dot
    rate[2:4] = (v1_dot - v0_dot)[:2]
    rate[4:7] = phi_dot
    return rate


def numeric_F(truth):
    J = np.zeros((12, 12))
    for j in range(12):
        dx = np.zeros(12)
        dx[j] = STEPS[j]
        J[:, j] = (error_rate(truth, dx) - error_rate(truth, -dx)) / (2.0 * STEPS[j])
    return J


def model_F(truth):
    C, v, lat, h, _, accel = truth
    return em.system_matrix(lat, h, v, C @ accel, C)


def assert_blocks_match(F, J, rtol):
    assert np.all(F[7:] == 0.0)   # random-constant biases
    for rname, r in ROW_BLOCKS.items():
        for cname, c in COL_BLOCKS.items():
            fb, jb = F[r, c], J[r, c]
            scale = np.linalg.norm(jb)
            if np.all(fb == 0.0):
                # Structural zero of the model: the nonlinear rates must not depend on it.
                assert scale <= 1e-10 * np.linalg.norm(J[r]), (rname, cname, jb)
            else:
                err = np.linalg.norm(fb - jb) / scale
                assert err <= rtol, f"{rname} rows / {cname} columns: rel err {err:.2e}\n{fb}\n{jb}"


def paper_F(lat, h, v_enu, f_enu, C):
    """MODEL.md's table of Eqs. 11-14 transcribed as printed (no V_U, constant radii)."""
    r_m, r_n = earth.radii(lat)
    RM, RN = r_m + h, r_n + h
    ve, vn = v_enu[0], v_enu[1]
    fe, fn, fu = f_enu
    w = earth.OMEGA_IE
    tL, sL, sinL, cosL = math.tan(lat), 1.0 / math.cos(lat), math.sin(lat), math.cos(lat)
    F1 = np.array([
        [0, 0, 0, 1 / RM, 0, 0, 0],
        [ve * tL * sL / RN, 0, sL / RN, 0, 0, 0, 0],
        [2 * w * cosL * vn + ve * vn * sL**2 / RN, 0, vn * tL / RN, 2 * w * sinL + ve * tL / RN,
         0, -fu, fn],
        [-(2 * w * cosL * ve + ve**2 * sL**2 / RN), 0, -2 * (w * sinL + ve * tL / RN), 0,
         fu, 0, -fe],
        [0, 0, 0, -1 / RM, 0, w * sinL + ve * tL / RN, -(w * cosL + ve / RN)],
        [-w * sinL, 0, 1 / RN, 0, -(w * sinL + ve * tL / RN), 0, -vn / RM],
        [w * cosL + ve * sL**2 / RN, 0, tL / RN, 0, w * cosL + ve / RN, vn / RM, 0],
    ])
    F = np.zeros((12, 12))
    F[:7, :7] = F1
    F[2:4, 7:9] = C[0:2, 0:2]
    F[4:7, 9:12] = -C
    return F


# ---------------------------------------------------------------- system matrix F

@pytest.mark.parametrize("seed", range(8))
def test_system_matrix_is_the_linearised_navigation_equations(seed):
    truth = random_truth(np.random.default_rng(seed))
    assert_blocks_match(model_F(truth), numeric_F(truth), rtol=1e-5)


@pytest.mark.parametrize("seed", range(4))
def test_system_matrix_entries_match_finite_differences(seed):
    """Entry by entry, so that a small term cannot hide behind a large one in its block."""
    truth = random_truth(np.random.default_rng(100 + seed))
    F, J = model_F(truth), numeric_F(truth)
    big = np.abs(J) > 1e-6 * np.abs(J).max(axis=1, keepdims=True)
    assert np.all(np.abs(F - J)[big] <= 1e-5 * np.abs(J)[big])


@pytest.mark.parametrize("seed", range(4))
def test_paper_table_is_the_linearisation_for_level_flight_and_constant_radii(seed, monkeypatch):
    """The table of Eqs. 11-14 (as MODEL.md prints it) is the Jacobian when V_U = 0 and
    R_M, R_N do not vary with latitude, and system_matrix reduces to it there."""
    rng = np.random.default_rng(200 + seed)
    C, v, lat, h, gyro, accel = random_truth(rng)
    v[2] = 0.0
    truth = (C, v, lat, h, gyro, accel)
    radii_at_truth = earth.radii(lat)
    P = paper_F(lat, h, v, C @ accel, C)
    F = model_F(truth)
    monkeypatch.setattr(earth, "radii", lambda _lat: radii_at_truth)
    assert_blocks_match(P, numeric_F(truth), rtol=1e-5)
    # What system_matrix adds to the table is the dR/dL terms only, O(e^2) of their entries.
    assert np.abs(F - P).max() <= 3.0 * earth.E2 * np.abs(P[:7, :2]).max()


def test_vertical_velocity_terms_are_kept():
    """With the real nav equations the V_U Coriolis terms are present (the paper drops them)."""
    C, v, lat, h, gyro, accel = random_truth(np.random.default_rng(7))
    v[2] = 50.0
    truth = (C, v, lat, h, gyro, accel)
    J = numeric_F(truth)
    v0 = v.copy()
    v0[2] = 0.0
    F_level = em.system_matrix(lat, h, v0, C @ accel, C)
    F = model_F(truth)
    r_m, r_n = earth.radii(lat)
    assert F[3, 3] == pytest.approx(-50.0 / (r_m + h), rel=1e-12)
    assert abs(J[3, 3] - F[3, 3]) <= 1e-5 * abs(F[3, 3])
    assert abs(J[2, 2] - F_level[2, 2]) > 0.5 * 50.0 / (r_n + h)


# ---------------------------------------------------------------- noise input G

@pytest.mark.parametrize("seed", range(4))
def test_noise_input_is_the_sensitivity_to_sensor_noise(seed):
    """G columns are d(error rate)/d(accel noise, gyro noise) of the nonlinear equations."""
    truth = random_truth(np.random.default_rng(300 + seed))
    G = em.noise_input_matrix(truth[0])
    assert G.shape == (em.N_STATES, em.N_NOISE)
    J = np.zeros((12, 6))
    zero = np.zeros(12)
    for j, step in enumerate([1e-3] * 3 + [1e-5] * 3):
        e = np.zeros(6)
        e[j] = step
        J[:, j] = (error_rate(truth, zero, e) - error_rate(truth, zero, -e)) / (2.0 * step)
    np.testing.assert_allclose(G, J, rtol=1e-6, atol=1e-9)
    # A positive gyro noise on a level, north-pointing body axis x (east) tilts phi_E negative.
    G_level = em.noise_input_matrix(np.eye(3))
    assert G_level[4, 3] == -1.0 and G_level[2, 0] == 1.0


# ---------------------------------------------------------------- measurement H

def random_attitude(rng, max_pitch_deg=80.0):
    return dcm_from_euler(math.radians(rng.uniform(-max_pitch_deg, max_pitch_deg)),
                          rng.uniform(-math.pi, math.pi), rng.uniform(-math.pi, math.pi))


def numeric_H1(C_master, attitude, step=1e-6):
    J = np.zeros((3, 3))
    for j in range(3):
        d = np.zeros(3)
        d[j] = step
        zp = em.attitude_residual(expm(-skew(d)) @ C_master, C_master, attitude)
        zm = em.attitude_residual(expm(skew(d)) @ C_master, C_master, attitude)
        J[:, j] = (zp - zm) / (2.0 * step)
    return J


@pytest.mark.parametrize("attitude", em.ATTITUDE_MODES)
@pytest.mark.parametrize("seed", range(6))
def test_attitude_jacobian_matches_finite_differences(attitude, seed):
    C = random_attitude(np.random.default_rng(400 + seed))
    H1 = em.attitude_jacobian(C, attitude)
    J = numeric_H1(C, attitude)
    assert np.linalg.norm(H1 - J) <= 1e-5 * np.linalg.norm(J)


def test_attitude_jacobian_at_yaw_wrap_point():
    """At yaw = pi the Euler differences must be wrapped, or the derivative jumps by 2 pi."""
    C = dcm_from_euler(0.3, -0.4, math.pi)
    J = numeric_H1(C, "euler")
    assert np.linalg.norm(em.attitude_jacobian(C, "euler") - J) <= 1e-5 * np.linalg.norm(J)


@pytest.mark.parametrize("seed", range(6))
def test_euler_and_dcm_attitude_measurements_agree_to_first_order(seed):
    rng = np.random.default_rng(500 + seed)
    C_m = random_attitude(rng)
    for size in (1e-4, 1e-3):
        phi = rng.normal(size=3)
        phi *= size / np.linalg.norm(phi)
        C_s = expm(-skew(phi)) @ C_m
        z_dcm = em.attitude_residual(C_s, C_m, "dcm")
        z_euler = em.attitude_residual(C_s, C_m, "euler")
        np.testing.assert_allclose(z_dcm, phi, rtol=0, atol=1e-14)
        err = np.linalg.norm(z_euler - em.attitude_jacobian(C_m, "euler") @ z_dcm)
        assert err <= 50.0 * size**2   # second order (the Jacobian is O(1/cos 80 deg))


def test_euler_residual_is_slave_minus_master_yaw_pitch_roll_wrapped():
    C_m = dcm_from_euler(math.radians(5.0), math.radians(-3.0), math.radians(179.9))
    C_s = dcm_from_euler(math.radians(5.5), math.radians(-2.0), math.radians(-179.9))
    z = em.attitude_residual(C_s, C_m, "euler")
    np.testing.assert_allclose(np.degrees(z), [0.2, 0.5, 1.0], atol=1e-9)


def test_dcm_attitude_measurement_has_no_euler_singularity():
    C_m = dcm_from_euler(math.radians(89.9999), 0.7, -2.0)
    phi = np.array([3e-3, -2e-3, 1e-3])
    C_s = expm(-skew(phi)) @ C_m
    np.testing.assert_allclose(em.attitude_residual(C_s, C_m, "dcm"), phi, rtol=1e-12)
    np.testing.assert_array_equal(em.attitude_jacobian(C_m, "dcm"), np.eye(3))
    assert np.abs(em.attitude_jacobian(C_m, "euler")).max() > 1e4   # Euler blows up here


@pytest.mark.parametrize("attitude", em.ATTITUDE_MODES)
def test_measurement_is_H_times_error_state(attitude):
    rng = np.random.default_rng(600)
    C_m = random_attitude(rng, max_pitch_deg=30.0)
    v_m = np.array([120.0, -40.0, 3.0])
    x = np.zeros(12)
    x[0:2] = [1e-6, -2e-6]                     # position errors are not observed
    x[2:4] = [0.3, -0.2]
    x[4:7] = np.radians([0.02, -0.03, 0.1])
    x[7:] = rng.normal(size=5)                 # biases are not observed directly
    C_s = expm(-skew(x[4:7])) @ C_m
    v_s = v_m + np.array([x[2], x[3], 0.7])    # a vertical error is not measured
    z, H = em.measurement(C_s, v_s, C_m, v_m, attitude)
    assert H.shape == (em.N_MEAS, em.N_STATES)
    np.testing.assert_allclose(z[:2], x[2:4], rtol=0, atol=1e-12)
    np.testing.assert_allclose(z[2:], (H @ x)[2:], rtol=0, atol=np.abs(x[4:7]).max() ** 2)
    np.testing.assert_allclose((H @ x)[:2], x[2:4], rtol=0, atol=1e-15)
    # The Euler order of the residual is yaw, pitch, roll: compare with euler_from_dcm directly.
    if attitude == "euler":
        d = euler_from_dcm(C_s) - euler_from_dcm(C_m)
        np.testing.assert_allclose(z[2:], [d[2], d[0], d[1]], atol=1e-12)


def test_unknown_attitude_mode_is_rejected():
    with pytest.raises(ValueError, match="attitude"):
        em.attitude_residual(np.eye(3), np.eye(3), "quaternion")


# ---------------------------------------------------------------- discretisation

def realistic_system(seed=0):
    """F, G and Qc of a manoeuvring aircraft: 0.01 deg/sqrt(h) ARW, 50 ug/sqrt(Hz) VRW."""
    truth = random_truth(np.random.default_rng(seed))
    F = model_F(truth)
    G = em.noise_input_matrix(truth[0])
    Qc = np.diag([(50e-6 * 9.8) ** 2] * 3 + [(math.radians(0.01) / 60.0) ** 2] * 3)
    return F, G, Qc


def random_system(seed=0):
    rng = np.random.default_rng(seed)
    F = rng.normal(size=(12, 12)) / math.sqrt(12.0)
    G = rng.normal(size=(12, 6))
    A = rng.normal(size=(6, 6))
    return F, G, A @ A.T


def series_expm(A, terms=60):
    """exp(A) by its Taylor series (an oracle independent of scipy's Pade expm)."""
    out = np.eye(A.shape[0])
    term = np.eye(A.shape[0])
    for k in range(1, terms):
        term = term @ A / k
        out = out + term
    return out


def brute_force_Qd(F, G, Qc, T):
    GQG = G @ Qc @ G.T
    return quad_vec(lambda s: expm(F * s) @ GQG @ expm(F * s).T, 0.0, T, epsabs=0.0,
                    epsrel=1e-12)[0]


def normalised(A, Q_ref):
    """A scaled by the standard deviations of Q_ref, so every entry counts (a covariance's
    entries span many orders of magnitude)."""
    d = np.sqrt(np.diag(Q_ref))
    d[d == 0.0] = 1.0
    return A / np.outer(d, d)


@pytest.mark.parametrize("system, T", [(realistic_system, 1.0), (random_system, 0.7)])
def test_vanloan_transition_is_matrix_exponential(system, T):
    F, G, Qc = system()
    Phi, _ = em.discretise(F, G, Qc, T, "vanloan")
    np.testing.assert_allclose(Phi, series_expm(F * T), rtol=1e-11, atol=1e-12)


@pytest.mark.parametrize("system, T", [(realistic_system, 0.1), (random_system, 0.3)])
def test_vanloan_noise_is_the_integral_of_propagated_noise(system, T):
    F, G, Qc = system()
    _, Qd = em.discretise(F, G, Qc, T, "vanloan")
    Q_ref = brute_force_Qd(F, G, Qc, T)
    assert np.abs(normalised(Qd - Q_ref, Q_ref)).max() <= 1e-9


@pytest.mark.parametrize("method", ["taylor", "vanloan"])
@pytest.mark.parametrize("system", [realistic_system, random_system])
def test_discrete_noise_is_symmetric_positive_semidefinite(method, system):
    F, G, Qc = system()
    _, Qd = em.discretise(F, G, Qc, 0.1, method)
    np.testing.assert_array_equal(Qd, Qd.T)
    eig = np.linalg.eigvalsh(normalised(Qd, Qd))
    assert eig.min() >= -1e-9 * eig.max()


def test_taylor_agrees_with_vanloan_to_third_order():
    F, G, Qc = random_system(3)
    errs = []
    for T in (0.02, 0.01, 0.005):
        Phi_t, Qd_t = em.discretise(F, G, Qc, T, "taylor")
        Phi_v, Qd_v = em.discretise(F, G, Qc, T, "vanloan")
        errs.append((np.linalg.norm(Phi_t - Phi_v), np.linalg.norm(Qd_t - Qd_v)))
    errs = np.array(errs)
    order = np.log2(errs[:-1] / errs[1:])
    assert np.all(np.abs(order - 3.0) < 0.15), order


def test_taylor_is_accurate_for_the_filter_step():
    """At the 10 Hz filter step of a realistic model: Phi and the noise of the directly driven
    states (velocity, attitude) are as good as exact; the position variance, which noise reaches
    only through the velocity (exact q T^3 / 3R^2), gets the trapezoid's q T^3 / 2R^2."""
    F, G, Qc = realistic_system(4)
    Phi_t, Qd_t = em.discretise(F, G, Qc, 0.1, "taylor")
    Phi_v, Qd_v = em.discretise(F, G, Qc, 0.1, "vanloan")
    assert np.abs(Phi_t - Phi_v).max() <= 1e-6
    driven = slice(2, 7)
    assert np.abs(normalised(Qd_t - Qd_v, Qd_v)[driven, driven]).max() <= 1e-3
    np.testing.assert_allclose(np.diag(Qd_t)[:2] / np.diag(Qd_v)[:2], 1.5, rtol=1e-3)


def test_composed_half_steps_equal_one_full_step():
    F, G, Qc = random_system(5)
    half = em.discretise(F, G, Qc, 0.25, "vanloan")
    Phi, Qd = em.compose([half, half])
    Phi_full, Qd_full = em.discretise(F, G, Qc, 0.5, "vanloan")
    np.testing.assert_allclose(Phi, Phi_full, rtol=1e-12, atol=1e-13)
    np.testing.assert_allclose(Qd, Qd_full, rtol=1e-11, atol=1e-12)


def test_composed_taylor_substeps_converge_to_exact_at_second_order():
    F, G, Qc = random_system(6)
    Phi_v, Qd_v = em.discretise(F, G, Qc, 1.0, "vanloan")
    errs = []
    for n in (10, 20, 40):
        Phi, Qd = em.compose([em.discretise(F, G, Qc, 1.0 / n, "taylor")] * n)
        errs.append(np.linalg.norm(Phi - Phi_v) + np.linalg.norm(Qd - Qd_v))
    order = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all(np.abs(order - 2.0) < 0.15), order


def test_unknown_discretisation_method_is_rejected():
    F, G, Qc = random_system()
    with pytest.raises(ValueError, match="method"):
        em.discretise(F, G, Qc, 0.1, "euler")


@pytest.mark.parametrize("T", [0.005, 0.1, 1.0])
def test_flexure_closed_form_is_the_exact_discretisation(T):
    """The compiled closed form (model/kernels.py) of theta'' + 2 beta theta' + beta^2 theta = w
    per axis against the matrix exponential and the integral of the propagated noise, on both
    sides of its small-argument series (2 beta T < 2 and beyond)."""
    from transfer_alignment.model import kernels

    beta, psd = np.array([0.3, 1.0, 8.0]), np.array([2e-6, 1e-4, 3.0])
    Phi, Qd = kernels.flexure(beta, psd, T)
    F = np.zeros((6, 6))
    F[0:3, 3:6] = np.eye(3)
    F[3:6, 0:3] = np.diag(-beta ** 2)
    F[3:6, 3:6] = np.diag(-2.0 * beta)
    G = np.vstack([np.zeros((3, 3)), np.eye(3)])
    np.testing.assert_allclose(Phi, expm(F * T), rtol=1e-12, atol=1e-14)
    Q_ref = brute_force_Qd(F, G, np.diag(psd), T)
    assert np.abs(normalised(Qd - Q_ref, Q_ref)).max() <= 1e-11


def test_compiled_taylor_step_is_the_numpy_formula():
    """kernels.taylor against Phi = I + F T + (F T)^2 / 2, Qd = (Phi GQG Phi^T + GQG) T / 2."""
    F, G, Qc = realistic_system()
    T = 0.1
    Phi, Qd = em.discretise(F, G, Qc, T)
    FT = F * T
    Phi_ref = np.eye(12) + FT + 0.5 * FT @ FT
    GQG = G @ Qc @ G.T
    Qd_ref = 0.5 * T * (Phi_ref @ GQG @ Phi_ref.T + GQG)
    np.testing.assert_allclose(Phi, Phi_ref, rtol=1e-14, atol=1e-15)
    assert np.abs(normalised(Qd - Qd_ref, Qd_ref)).max() <= 1e-13
    assert np.array_equal(Qd, Qd.T)
