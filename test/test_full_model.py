"""The full navigation-error core (model/full_model.py, ``model`` full15 / full21) against
independent oracles: finite differences of the nonlinear navigation equations with the vertical
channel free (F, G) and of the measured residual with the vertical velocity matched (H)."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.linalg import expm
from test_error_model import random_attitude, random_truth, vee

from transfer_alignment.model import augmented as aug
from transfer_alignment.model import error_model as em
from transfer_alignment.model import full_model as fm
from transfer_alignment.nav import earth
from transfer_alignment.nav.attitude import skew
from transfer_alignment.nav.strapdown import nav_rates

# Central-difference steps: phi (rad), dV (m/s), gyro drift (rad/s), accel bias (m/s^2).
STEPS = np.array([1e-5] * 3 + [1e-2] * 3 + [1e-5] * 3 + [1e-3] * 3)
BLOCKS = {"attitude": fm.ATTITUDE, "velocity": fm.VELOCITY, "gyro drift": fm.GYRO,
          "accel bias": fm.ACCEL}


def error_rate(truth, x, sensor_error=np.zeros(6)):
    """d/dt of the full-core error of a navigator perturbed by x = [phi, dV, eps, nabla] (and
    by a sensor error [accel, gyro], body) from the nonlinear rates: C' = expm(-[phi x]) C,
    v + dV (all three components), gyro + eps, accel + nabla; latitude and height exact."""
    C, v, lat, h, gyro, accel = truth
    C0_dot, v0_dot, *_ = nav_rates(C, v, lat, h, gyro, accel)
    C1 = expm(-skew(x[0:3])) @ C
    C1_dot, v1_dot, *_ = nav_rates(C1, v + x[3:6], lat, h, gyro + x[6:9] + sensor_error[3:6],
                                   accel + x[9:12] + sensor_error[0:3])
    E = C1 @ C.T
    rate = np.zeros(12)
    rate[0:3] = -vee((C1_dot @ C.T + C1 @ C0_dot.T) @ E.T)
    rate[3:6] = v1_dot - v0_dot
    return rate


def numeric_F(truth):
    J = np.zeros((12, 12))
    for j, step in enumerate(STEPS):
        dx = np.zeros(12)
        dx[j] = step
        J[:, j] = (error_rate(truth, dx) - error_rate(truth, -dx)) / (2.0 * step)
    return J


def model_F(truth):
    C, v, lat, h, _, accel = truth
    return fm.system_matrix(lat, h, v, C @ accel, C)


@pytest.mark.parametrize("seed", range(8))
def test_system_matrix_is_the_linearised_navigation_equations(seed):
    """Block by block, the structural zeros included (a zero block of F must be a zero of the
    nonlinear equations), and entry by entry where the entry is not negligible in its row."""
    truth = random_truth(np.random.default_rng(1000 + seed), v_up_max=50.0)
    F, J = model_F(truth), numeric_F(truth)
    assert np.all(F[6:] == 0.0)   # random-constant biases
    for rname, r in list(BLOCKS.items())[:2]:
        for cname, c in BLOCKS.items():
            fb, jb = F[r, c], J[r, c]
            if np.all(fb == 0.0):
                assert np.linalg.norm(jb) <= 1e-10 * np.linalg.norm(J[r]), (rname, cname, jb)
            else:
                err = np.linalg.norm(fb - jb) / np.linalg.norm(jb)
                assert err <= 1e-5, f"{rname} / {cname}: rel err {err:.2e}\n{fb}\n{jb}"
    big = np.abs(J) > 1e-6 * np.abs(J).max(axis=1, keepdims=True)
    assert np.all(np.abs(F - J)[big] <= 1e-5 * np.abs(J)[big])


def test_vertical_channel_terms_are_there():
    """What the paper's core leaves out: dV_U couples into dV_E (Coriolis and transport, with
    V_U), the z accelerometer bias drives dV_U, and dV_E, dV_N drive dV_U through the Coriolis
    and transport rates."""
    C, v, lat, h, gyro, accel = random_truth(np.random.default_rng(7), v_up_max=50.0)
    truth = (C, v, lat, h, gyro, accel)
    F, J = model_F(truth), numeric_F(truth)
    r_m, r_n = earth.radii(lat)
    w_n = earth.OMEGA_IE * np.cos(lat) + v[0] / (r_n + h)
    assert F[3, 5] == pytest.approx(-2.0 * earth.OMEGA_IE * np.cos(lat) - v[0] / (r_n + h),
                                    rel=1e-12)
    assert abs(F[3, 5]) > 0.5 * w_n and J[3, 5] == pytest.approx(F[3, 5], rel=1e-5)
    np.testing.assert_allclose(F[5, 9:12], C[2], rtol=1e-12)
    assert abs(F[5, 3]) > 1e-5 and J[5, 3] == pytest.approx(F[5, 3], rel=1e-5)
    # The paper's core, on the states both have, is the same linearisation (V_U kept in both).
    P = em.system_matrix(lat, h, v, C @ accel, C)
    paper_of_full = [4, 5, 6, 2, 3]          # phi, dV_E, dV_N in the paper's order
    full_idx = [0, 1, 2, 3, 4]
    sub = np.ix_(full_idx, full_idx)
    np.testing.assert_allclose(F[sub], P[np.ix_(paper_of_full, paper_of_full)], rtol=1e-12,
                               atol=1e-18)


@pytest.mark.parametrize("seed", range(4))
def test_noise_input_is_the_sensitivity_to_sensor_noise(seed):
    truth = random_truth(np.random.default_rng(1300 + seed))
    G = fm.noise_input_matrix(truth[0])
    assert G.shape == (12, em.N_NOISE)
    J = np.zeros((12, 6))
    for j, step in enumerate([1e-3] * 3 + [1e-5] * 3):
        e = np.zeros(6)
        e[j] = step
        J[:, j] = (error_rate(truth, np.zeros(12), e)
                   - error_rate(truth, np.zeros(12), -e)) / (2.0 * step)
    np.testing.assert_allclose(G, J, rtol=1e-6, atol=1e-9)
    assert np.abs(G[5, 0:3]).max() > 0.1      # the vertical velocity feels the accel noise


@pytest.mark.parametrize("attitude", em.ATTITUDE_MODES)
def test_measurement_is_H_times_error_state_with_the_vertical_velocity(attitude):
    rng = np.random.default_rng(1600)
    C_ref = random_attitude(rng, max_pitch_deg=30.0)
    v_ref = np.array([120.0, -40.0, 3.0])
    x = np.zeros(12)
    x[0:3] = np.radians([0.02, -0.03, 0.1])
    x[3:6] = [0.3, -0.2, 0.7]
    x[6:] = rng.normal(size=6)                # biases are not observed directly
    C_s = expm(-skew(x[0:3])) @ C_ref
    z, H = fm.measurement(C_s, v_ref + x[3:6], C_ref, v_ref, attitude)
    assert H.shape == (fm.N_MEAS, fm.N_STATES) == (6, 12)
    np.testing.assert_allclose(z[:3], x[3:6], rtol=0, atol=1e-12)
    np.testing.assert_allclose(z, H @ x, rtol=0, atol=np.abs(x[0:3]).max() ** 2)
    # The attitude rows are those of the paper's core, on phi.
    z12, H12 = em.measurement(C_s, v_ref + x[3:6], C_ref, v_ref, attitude)
    np.testing.assert_array_equal(z[3:], z12[2:])
    np.testing.assert_array_equal(H[3:, 0:3], H12[2:, 4:7])


def test_full_layouts_and_their_core():
    """full15 / full21: the full core then the paper's extra blocks; position states absent,
    three velocity and accelerometer-bias states, six measurements, scales and initial stds
    taken from the paper states' (dV_U as dV_N, z bias as y bias)."""
    lay = aug.layout("full15", estimate_delay=True, estimate_lever_arm=True)
    assert lay.names == fm.STATE_NAMES + ("muX", "muY", "muZ", "tau", "drX", "drY", "drZ")
    assert lay.position is None and lay.n_meas == 6 and lay.vertical == "free"
    assert aug.layout("full21").n == 21 and aug.layout("full21").names[12:15] == (
        "muX", "muY", "muZ")
    assert aug.layout("paper12").vertical == "hold"
    v12 = np.arange(12.0)
    core = aug.core_from_paper(lay, v12)
    np.testing.assert_array_equal(core, [4, 5, 6, 2, 3, 3, 9, 10, 11, 7, 8, 8])
    np.testing.assert_array_equal(aug.core_from_paper(aug.layout(), v12), v12)
    np.testing.assert_array_equal(lay.vec3(np.arange(19.0), "velocity"), [3, 4, 5])
    np.testing.assert_array_equal(aug.layout().vec3(np.arange(12.0), "accel_bias"), [7, 8, 0])
    np.testing.assert_array_equal(np.diag(aug.measurement_noise(lay, 2.0, 3.0)),
                                  [4, 4, 4, 9, 9, 9])
    np.testing.assert_array_equal(np.diag(aug.measurement_noise(aug.layout(), 2.0, 3.0)),
                                  [4, 4, 9, 9, 9])
