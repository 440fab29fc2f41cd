"""The model options beyond the paper's 12 states (model/augmented.py): every new H column is the
finite-difference derivative of the measured residual against the simulator's true motion,
the flexure's discretisation is the exact second-order Gauss-Markov process, and on simulated
flights with the effect switched on (exact master, so the effect stands alone) each option
estimates what the simulator did where the paper's model is biased."""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from transfer_alignment.align.aligner import Aligner, slave_point
from transfer_alignment.align.types import AlignmentState
from transfer_alignment.align.sync import MasterAt
from transfer_alignment.eval import metrics, run
from transfer_alignment.model import augmented as aug
from transfer_alignment.model import error_model as em
from transfer_alignment.nav import attitude as att
from transfer_alignment.nav import earth
from transfer_alignment.nav.strapdown import nav_rates
from transfer_alignment.sim import environment as env
from transfer_alignment.sim import load_scenario, simulate
from transfer_alignment.sim import trajectory as traj

DEG = math.pi / 180
ARCMIN = DEG / 60
DEG_H = DEG / 3600
MG = 9.80665e-3
LAT0, LON0, H0 = math.radians(32.0), math.radians(119.0), 3000.0
MOUNT_RPY_DEG = [0.1, -0.2, 0.5]


# ---------------------------------------------------------------- true motion for the Jacobians

def _C_mount_flu(rpy_deg):
    r, p, y = np.radians(rpy_deg)
    return att.dcm_from_rotvec([0.0, 0.0, y]) @ att.dcm_from_rotvec([0.0, p, 0.0]) \
        @ att.dcm_from_rotvec([r, 0.0, 0.0])


def _rfu_matrix(C_flu):
    return att.P_RFU_FLU @ C_flu @ att.P_FLU_RFU


@pytest.fixture(scope="module")
def motion():
    """A level leg then a roll-in to a 25 deg banked turn with a speed change and a pitch
    swing, the slave 6 m from the master and mounted at MOUNT_RPY_DEG."""
    plan = traj.plan_from_segments(
        [{"duration_s": 20.0, "speed_m_s": 60.0, "bank_deg": 0.0, "transition_s": 1.0},
         {"duration_s": 30.0, "speed_m_s": 70.0, "bank_deg": 25.0, "transition_s": 6.0}],
        0.7, (0.03, [0.02], [0.5], [0.3]), LAT0, LON0, H0)
    return traj.TrueMotion(plan, 0.0, 50.0, att.flu_to_rfu([1.5, -6.0, 0.3]),
                           env.SlaveMount(_rfu_matrix(_C_mount_flu(MOUNT_RPY_DEG))))


def _master(motion, t):
    """The master at ``t`` as the aligner sees it: MasterAt, C (FLU -> ENU), rate (FLU)."""
    k = motion.master(np.array([t]))
    C_flu = att.dcm_flu_from_rfu(k.C_b_n[0])
    m = MasterAt(t, att.quat_from_dcm(C_flu), k.v_enu[0], float(k.lat[0]), float(k.lon[0]),
                 float(k.h[0]))
    return m, C_flu, att.rfu_to_flu(k.w_ib_b[0])


def _reference(motion, t, C_mount_flu, lever_arm_flu):
    """The aligner's reference for the slave at master time ``t``: C_ref (RFU -> ENU), v_ref."""
    m, C_flu, w_flu = _master(motion, t)
    v_ref = slave_point(m, C_flu, w_flu, np.asarray(lever_arm_flu, float))[0]
    return att.dcm_rfu_from_flu(C_flu @ C_mount_flu), v_ref


def _slave(motion, t):
    k = motion.slave(np.array([t]))
    return k.C_b_n[0], k.v_enu[0], k


def _central(f, n, step):
    """Central differences (m, n) of the vector function f at 0 with step ``step``."""
    cols = []
    for j in range(n):
        e = np.zeros(n)
        e[j] = step
        cols.append((f(e) - f(-e)) / (2.0 * step))
    return np.array(cols).T


def _model_H(motion, t, lay, attitude, C_mount_flu, lever_arm_flu):
    C_ref, v_ref = _reference(motion, t, C_mount_flu, lever_arm_flu)
    C_s, v_s, k = _slave(motion, t)
    _, H12 = aug.core_measurement(lay, C_s, v_s, C_ref, v_ref, attitude)
    m, C_m_flu, w_m_flu = _master(motion, t)
    v_dot = nav_rates(C_s, v_s, float(k.lat[0]), float(k.h[0]), k.w_ib_b[0], k.f_b[0])[1]
    omega = aug.nav_rate_of_body(C_m_flu, w_m_flu, m.lat, m.h, m.v_enu)
    return aug.measurement_matrix(lay, H12, C_ref, att.dcm_rfu_from_flu(C_m_flu),
                                  att.flu_to_rfu(w_m_flu), v_dot, omega)


def _rel_err(A, B):
    return np.linalg.norm(A - B) / np.linalg.norm(B)


T_TURN = 23.0   # rolling into the turn: roll rate, yaw acceleration and speed change at once


# ---------------------------------------------------------------- Jacobians

def test_layouts_put_the_paper_states_first_and_name_every_extra_state():
    assert aug.layout().n == 12 and aug.layout().names == em.STATE_NAMES
    assert aug.layout("mount15").n == 15 and aug.layout("flex21").n == 21
    full = aug.layout("flex21", estimate_delay=True, estimate_lever_arm=True)
    assert full.n == 25 and full.names[:12] == em.STATE_NAMES
    assert full.names[12:] == ("muX", "muY", "muZ", "thetaX", "thetaY", "thetaZ", "dthetaX",
                               "dthetaY", "dthetaZ", "tau", "drX", "drY", "drZ")
    assert full.units[12:] == ("arcmin",) * 6 + ("arcmin/s",) * 3 + ("ms",) + ("m",) * 3
    assert list(full.fed_back) == [True] * 15 + [False] * 6 + [True] * 4
    with pytest.raises(ValueError, match="model"):
        aug.layout("psins36")


@pytest.mark.parametrize("model", ["flex21", "full21"])
@pytest.mark.parametrize("attitude", em.ATTITUDE_MODES)
@pytest.mark.parametrize("t", [5.0, T_TURN, 40.0])
def test_mounting_and_flexure_columns_are_the_derivative_of_the_attitude_residual(
        motion, attitude, t, model):
    """The simulator's slave is the master times C_mount exp([theta x]): perturb its mounting
    (C_mount exp([mu x])) or its flexure, keep the aligner's nominal reference, difference the
    measured residual (the paper's core and the full one, whose velocity rows include V_U)."""
    lay = aug.layout(model)
    ra = lay.meas_attitude
    C_mount = _C_mount_flu(MOUNT_RPY_DEG)
    C_ref, _ = _reference(motion, t, C_mount, [1.5, -6.0, 0.3])
    H = _model_H(motion, t, lay, attitude, C_mount, [1.5, -6.0, 0.3])
    nominal = motion.relative

    def z_mount(mu_rfu):
        motion.relative = env.SlaveMount(nominal.C_mount @ att.dcm_from_rotvec(mu_rfu))
        return em.attitude_residual(_slave(motion, t)[0], C_ref, attitude)

    def z_flex(theta_rfu):
        motion.relative = env.SlaveMount(nominal.C_mount, flexure=lambda tt: (
            np.tile(theta_rfu, (len(tt), 1)), np.zeros((len(tt), 3))))
        return em.attitude_residual(_slave(motion, t)[0], C_ref, attitude)

    try:
        J_mount = _central(z_mount, 3, 1e-6)
        J_flex = _central(z_flex, 3, 1e-6)
    finally:
        motion.relative = nominal
    assert _rel_err(H[ra, lay.mounting], J_mount) < 1e-6
    assert _rel_err(H[ra, lay.flexure_angle], J_flex) < 1e-6
    # Neither moves the slave: no velocity columns; the flexure rate is not measured.
    assert np.all(H[lay.meas_velocity, 12:] == 0.0) and np.all(H[:, lay.flexure_rate] == 0.0)


@pytest.mark.parametrize("model", ["paper12", "full15"])
@pytest.mark.parametrize("attitude", em.ATTITUDE_MODES)
@pytest.mark.parametrize("t", [5.0, T_TURN, 40.0])
def test_delay_column_is_the_rate_of_the_reference(motion, attitude, t, model):
    """A master tau older than assumed: the aligner compares the slave at t with the reference
    at t - tau. The column, built from the slave's own navigation rates and the master's body
    rate, is the derivative of that residual along the simulated flight (full15: the vertical
    velocity row too)."""
    lay = aug.layout(model, estimate_delay=True)
    rv, ra = lay.meas_velocity, lay.meas_attitude
    C_mount, r = _C_mount_flu(MOUNT_RPY_DEG), [1.5, -6.0, 0.3]
    C_s, v_s, _ = _slave(motion, t)

    def z(tau):
        C_ref, v_ref = _reference(motion, t - tau[0], C_mount, r)
        return aug.core_measurement(lay, C_s, v_s, C_ref, v_ref, attitude)[0]

    J = _central(z, 1, 1e-3)[:, 0]
    H = _model_H(motion, t, lay, attitude, C_mount, r)[:, lay.delay.start]
    # The reference's lever-arm term uses the master's inertial rate, the true slave point its
    # rate over the Earth: their accelerations differ by d/dt C (w_ie x r), at most
    # 2 |w_nb| w_ie |r| (w_nb the body's rate over the nav frame).
    m, C_m_flu, w_m_flu = _master(motion, t)
    w_nb = np.linalg.norm(aug.nav_rate_of_body(C_m_flu, w_m_flu, m.lat, m.h, m.v_enu))
    tol = 2.0 * w_nb * earth.OMEGA_IE * np.linalg.norm(r)
    assert np.abs(H[rv] - J[rv]).max() < tol
    assert _rel_err(H[ra], J[ra]) < 1e-4
    if t == T_TURN:
        assert np.linalg.norm(J[rv]) > 1.0 and np.linalg.norm(J[ra]) > 0.05   # observable


@pytest.mark.parametrize("model", ["paper12", "full15"])
@pytest.mark.parametrize("t", [5.0, T_TURN, 40.0])
def test_lever_arm_columns_are_the_derivative_of_the_velocity_residual(motion, t, model):
    """Exactly the derivative of the aligner's own reference (v_m + C_m (w x r)); and within
    the Earth rate (which the reference's inertial w adds to the true w_eb) of the simulator's
    slave velocity for a perturbed true lever arm (full15: the vertical velocity row too)."""
    lay = aug.layout(model, estimate_lever_arm=True)
    rv, ra = lay.meas_velocity, lay.meas_attitude
    C_mount, r = _C_mount_flu(MOUNT_RPY_DEG), np.array([1.5, -6.0, 0.3])
    C_ref, v_ref = _reference(motion, t, C_mount, r)
    C_s, _, _ = _slave(motion, t)
    H = _model_H(motion, t, lay, "euler", C_mount, r)[:, lay.lever_arm]
    m, C_flu, w_flu = _master(motion, t)

    def z_model(dr_rfu):
        v_true = slave_point(m, C_flu, w_flu, r + att.rfu_to_flu(dr_rfu))[0]
        return aug.core_measurement(lay, C_s, v_true, C_ref, v_ref)[0]

    nominal = motion.lever_arm_rfu.copy()

    def z_sim(dr_rfu):
        motion.lever_arm_rfu = nominal + dr_rfu
        return aug.core_measurement(lay, C_s, _slave(motion, t)[1], C_ref, v_ref)[0]

    try:
        J_sim = _central(z_sim, 3, 1e-2)
    finally:
        motion.lever_arm_rfu = nominal
    J_model = _central(z_model, 3, 1e-2)
    np.testing.assert_allclose(H, J_model, rtol=0, atol=1e-12)
    assert np.abs(H[rv] - J_sim[rv]).max() < 2.0 * earth.OMEGA_IE
    assert np.all(H[ra] == 0.0) and np.all(J_sim[ra] == 0.0)
    if model == "full15" and t == T_TURN:   # the vertical velocity sees the lever arm
        assert np.abs(J_sim[2]).max() > 0.05


def _augmented_step(lay, T, sigma, beta, delay_rw):
    truth = (att.dcm_from_euler(0.1, -0.2, 1.0), np.array([50.0, -20.0, 0.0]), LAT0, H0)
    C, v, lat, h = truth
    f_enu = np.array([0.3, -1.0, 9.8])
    F = aug.system_matrix(lay, em.system_matrix(lat, h, v, f_enu, C), beta)
    Qc12 = np.diag([1e-8] * 3 + [1e-12] * 3)
    G, Qc = aug.noise(lay, em.noise_input_matrix(C), Qc12, sigma, beta, delay_rw)
    Phi, Qd = aug.discretise(lay, F, G, Qc, T)
    Phi12, Qd12 = em.discretise(F[:12, :12], em.noise_input_matrix(C), Qc12, T)
    return Phi, Qd, Phi12, Qd12


@pytest.mark.parametrize("T", [0.1, 0.5])
def test_flexure_discretisation_is_the_exact_second_order_markov_process(T):
    """Per axis, Phi is the simulator's closed-form transition of theta'' + 2 beta theta' +
    beta^2 theta = w, and Qd keeps the stationary covariance diag(sigma^2, beta^2 sigma^2)
    (P = Phi P Phi^T + Qd); the paper's 12 are discretised as before and nothing couples."""
    sigma, beta = np.radians([0.1, 0.05, 0.02]), np.array([1.0, 2.5, 8.0])
    lay = aug.layout("flex21", estimate_delay=True, estimate_lever_arm=True)
    Phi, Qd, Phi12, Qd12 = _augmented_step(lay, T, sigma, beta, 2e-4)
    np.testing.assert_array_equal(Phi[:12, :12], Phi12)
    np.testing.assert_array_equal(Qd[:12, :12], Qd12)
    assert np.all(Phi[:12, 12:] == 0) and np.all(Phi[12:, :12] == 0)
    assert np.all(Qd[:12, 12:] == 0) and np.all(Qd[12:, :12] == 0)
    a, r = lay.flexure_angle, lay.flexure_rate
    for i in range(3):
        idx = [a.start + i, r.start + i]
        Phi_i = Phi[np.ix_(idx, idx)]
        np.testing.assert_allclose(Phi_i, env.Flexure.transition(beta[i], T), rtol=1e-12,
                                   atol=1e-15)
        P_inf = np.diag([sigma[i] ** 2, (beta[i] * sigma[i]) ** 2])
        np.testing.assert_allclose(Qd[np.ix_(idx, idx)], P_inf - Phi_i @ P_inf @ Phi_i.T,
                                   rtol=1e-9, atol=1e-12 * P_inf.max())
    # Mounting and lever arm are constants; the delay is a random walk of 2e-4 s/sqrt(s).
    for s in (lay.mounting, lay.lever_arm):
        np.testing.assert_array_equal(Phi[s, s], np.eye(3))
        assert np.all(Qd[s, s] == 0)
    d = lay.delay.start
    assert Phi[d, d] == 1.0 and Qd[d, d] == pytest.approx(4e-8 * T, rel=1e-12)


@pytest.mark.parametrize("model", aug.MODELS)
@pytest.mark.parametrize("delay, lever", [(False, False), (True, False), (False, True),
                                          (True, True)])
def test_compiled_scaled_discretisation_is_the_numpy_chain(model, delay, lever):
    """aug.ScaledDiscretisation (one compiled call) against core_system_matrix, system_matrix,
    core_noise_input, noise and discretise scaled to filter units, at random states over two
    steps (its arrays reused), the flexure noise changed between them: equal to rounding."""
    rng = np.random.default_rng(len(model) + 2 * delay + 4 * lever)
    lay = aug.layout(model, delay, lever)
    S = np.exp(rng.uniform(-5.0, 15.0, lay.n))
    step = aug.ScaledDiscretisation(lay, S)
    sigma, beta = np.radians([0.1, 0.05, 0.02]), np.array([1.0, 2.5, 8.0])
    for k, T in enumerate((0.1, 0.37)):
        C = att.dcm_from_euler(*rng.uniform(-1.5, 1.5, 3))
        v, f = rng.normal(0.0, 50.0, 3), np.array([0.3, -1.0, 9.8]) + rng.normal(0.0, 1.0, 3)
        lat, h = rng.uniform(-1.2, 1.2), rng.uniform(0.0, 9000.0)
        Qc12 = np.diag(rng.uniform(1e-9, 1e-7, 6))
        Qc12[0, 1] = Qc12[1, 0] = 1e-10                # a slave covariance from its messages
        if k:
            sigma, beta = 2.0 * sigma, beta + 0.5
        F = aug.system_matrix(lay, aug.core_system_matrix(lay, lat, h, v, f, C), beta)
        G, Qc = aug.noise(lay, aug.core_noise_input(lay, C), Qc12, sigma, beta, 3e-4)
        Phi, Qd = aug.discretise(lay, F, G, Qc, T)
        Phi_s, Qd_s = step(lat, h, v, f, C, Qc12, sigma, beta, 3e-4, T)
        np.testing.assert_allclose(Phi_s, Phi * S[:, None] / S[None, :], rtol=1e-13, atol=0)
        np.testing.assert_allclose(Qd_s, Qd * S[:, None] * S[None, :], rtol=1e-13, atol=0)
        assert np.array_equal(Phi_s != 0.0, Phi != 0.0)


@pytest.mark.parametrize("model", aug.MODELS)
@pytest.mark.parametrize("attitude", em.ATTITUDE_MODES)
def test_compiled_scaled_measurement_matrix_is_the_numpy_one(model, attitude):
    """aug.scaled_measurement_matrix (one compiled call) against core_measurement_matrix and
    measurement_matrix, and divided by the scale, with delay and lever arm: equal to rounding;
    an unknown attitude mode is refused."""
    rng = np.random.default_rng(len(model))
    for delay, lever in ((False, False), (True, True), (True, False), (False, True)):
        lay = aug.layout(model, delay, lever)
        S = np.exp(rng.uniform(-5.0, 15.0, lay.n))
        C_ref, C_m = (att.dcm_from_euler(*rng.uniform(-1.2, 1.2, 3)) for _ in range(2))
        w, v_dot, omega = (rng.normal(0.0, 0.5, 3) for _ in range(3))
        H = aug.measurement_matrix(lay, aug.core_measurement_matrix(lay, C_ref, attitude),
                                   C_ref, C_m, w, v_dot, omega)
        Hk, Hs = aug.scaled_measurement_matrix(lay, S, C_ref, attitude, C_m, w, v_dot, omega)
        np.testing.assert_allclose(Hk, H, rtol=1e-13, atol=1e-15)
        np.testing.assert_allclose(Hs, H / S, rtol=1e-13, atol=1e-15 / S.min())
    with pytest.raises(ValueError, match="attitude"):
        aug.scaled_measurement_matrix(lay, S, C_ref, "quaternion")


@pytest.mark.parametrize("model", aug.MODELS)
def test_compiled_estimate_fields_are_the_numpy_ones(model):
    """model/estimates.estimate_fields (one compiled call) against estimate_fields_numpy for
    every model with delay and lever arm, random states and fed-back totals: equal to
    rounding, the same keys; a total misalignment near 180 deg takes the numpy path."""
    from transfer_alignment.align.reference import mounting_dcm_flu
    from transfer_alignment.model.estimates import estimate_fields, estimate_fields_numpy

    rng = np.random.default_rng(len(model))
    for delay, lever in ((False, False), (True, True), (True, False), (False, True)):
        lay = aug.layout(model, delay, lever)
        x, sd = rng.normal(0.0, 1e-2, lay.n), rng.normal(0.0, 1e-2, lay.n)
        args = (lay, x, sd, att.dcm_from_rotvec(rng.normal(0.0, 0.3, 3)),
                rng.normal(0.0, 1e-3, 3).tolist(), rng.normal(0.0, 1e-3, 3).tolist(),
                mounting_dcm_flu(rng.normal(0.0, 2.0, 3)),
                mounting_dcm_flu(rng.normal(0.0, 2.0, 3)), rng.normal(0.0, 3.0, 3), 0.02)
        got, want = estimate_fields(*args), estimate_fields_numpy(*args)
        assert got.keys() == want.keys() and got["extra"].keys() == want["extra"].keys()
        for key in set(got) - {"extra"}:
            np.testing.assert_allclose(got[key], want[key], rtol=1e-12, atol=1e-15)
        for key, (value, std) in want["extra"].items():
            np.testing.assert_allclose(got["extra"][key][0], value, rtol=1e-12, atol=1e-15)
            np.testing.assert_allclose(got["extra"][key][1], std, rtol=1e-12, atol=1e-15)
    near_pi = (lay, np.zeros(lay.n), sd, att.dcm_from_rotvec([0.0, 0.0, 3.1]), *args[4:])
    np.testing.assert_allclose(estimate_fields(*near_pi)["phi_enu"], [0.0, 0.0, 3.1],
                               rtol=1e-12)


def test_paper_model_discretisation_is_unchanged():
    Phi, Qd, Phi12, Qd12 = _augmented_step(aug.layout(), 0.1, np.zeros(3), np.ones(3), 0.0)
    np.testing.assert_array_equal(Phi, Phi12)
    np.testing.assert_array_equal(Qd, Qd12)


# ---------------------------------------------------------------- simulated flights

_QUIET = {"gyro_markov_sigma_deg_h": 0.0, "gyro_scale_ppm": 0.0, "accel_scale_ppm": 0.0}


def _flight(complex_effects=None):
    """The short flight with the exact master; ``complex_effects``: the complex environment
    with only these effects (others off)."""
    sc = load_scenario("short")
    sc["master_nav"] = "truth"
    if complex_effects:
        cx = sc["complex"]
        cx["enabled"] = True
        cx["master"].update(_QUIET)
        cx["slave"].update(_QUIET)
        cx["vibration"]["rate_per_s"] = 0.0
        cx["flexure"]["sigma_deg"] = [0.0, 0.0, 0.0]
        cx["master_latency_s"] = 0.0
        for key, value in complex_effects.items():
            cx[key] = {**cx[key], **value} if isinstance(value, dict) else value
    return simulate(sc, group=1)


def _align(flight, **params):
    """Outputs, errors and the index of the end of alignment; the installation known exactly
    and the paper's model (the reference every option is measured against) unless ``params``
    say otherwise."""
    p = {**run.installation_params(flight.truth), "model": "paper12", **params}
    outputs = run.align_flight(flight, run.load_params(None, p))
    errors = metrics.run_errors(outputs, flight.truth)
    return outputs, errors, errors.at(flight.slave.t[0] + flight.truth.align_duration_s)


@pytest.fixture(scope="module")
def rigid_flight():
    return _flight()


def _max(a, unit):
    return float(np.abs(a).max() / unit)


def test_mount15_estimates_an_unknown_mounting_where_the_paper_model_is_biased(rigid_flight):
    """The simulator mounts the slave at (0.1, -0.2, 0.5) deg; the aligner is told 0. The
    paper's model reads the mounting as misalignment and drift; mount15 separates them (the
    mounting is body-fixed, the misalignment nav-fixed and seen by velocity matching)."""
    flight = rigid_flight
    mu_true = att.rotvec_from_dcm(flight.truth.C_mount_flu)   # from the configured identity
    _, paper, k = _align(flight, mounting_rpy_deg=[0.0, 0.0, 0.0])
    out, mount, _ = _align(flight, mounting_rpy_deg=[0.0, 0.0, 0.0], model="mount15")
    assert _max(paper.attitude_enu[k], ARCMIN) > 10.0
    assert _max(paper.gyro_bias_flu[k], DEG_H) > 2.0
    mu, mu_sd = out[k].extra["mounting_rad_flu"]
    assert _max(mu - mu_true, ARCMIN) < 0.1 and np.all(np.abs(mu - mu_true) < 3 * mu_sd)
    assert _max(mount.attitude_enu[k], ARCMIN) < 0.1
    assert _max(mount.gyro_bias_flu[k], DEG_H) < 0.2
    assert _max(mount.accel_bias_flu[k, :2], MG) < 0.02
    # The mounting is fed back: the estimate holds through free-inertial navigation.
    np.testing.assert_array_equal(out[-1].extra["mounting_rad_flu"][0], mu)


@pytest.mark.parametrize("model", ["mount15", "full15"])
def test_mount15_open_loop_reaches_the_feedback_estimate(rigid_flight, model):
    # One master read per epoch: open loop the residual drifts within an epoch, and the mean
    # over its master samples lags it by half an epoch (align/averaging.py).
    out, e, k = _align(rigid_flight, mounting_rpy_deg=[0.0, 0.0, 0.0], model=model,
                       correction="open_loop", master_averaging=False)
    mu_true = att.rotvec_from_dcm(rigid_flight.truth.C_mount_flu)
    assert _max(out[k].extra["mounting_rad_flu"][0] - mu_true, ARCMIN) < 0.2
    assert _max(e.attitude_enu[k], ARCMIN) < 0.2


@pytest.mark.parametrize("model", ["flex21", "full21"])
def test_flex21_tracks_wing_flexure_that_the_paper_model_reads_as_attitude_error(model):
    """Flexure (0.1, 0.05, 0.02 deg, 1 rad/s) on, nothing else. Over the last 40 s of
    alignment the estimated slave-to-master rotation (mounting + flexure) follows the true
    flexure to 0.5 arcmin RMS, and the slave attitude error drops from the paper model's
    (which follows the flexure into phi) to a fifth. The split between the mounting and the
    flexure's slow part is hardly observable in 60 s: its error stays within the filter's std."""
    flight = _flight({"flexure": {"sigma_deg": [0.1, 0.05, 0.02]}})
    # The models alone: an adapted R absorbs part of the flexure in either model.  One master
    # read per epoch: the mean over an epoch's master samples lags the flexure by half an
    # epoch (0.04 s; 0.1 deg at 1 rad/s moves 0.24 arcmin in it; align/averaging.py).
    _, paper, k = _align(flight, noise_adaptation="none", master_averaging=False)
    out, flex, _ = _align(flight, model=model, noise_adaptation="none", master_averaging=False)
    t = np.array([o.t for o in out])
    window = (t - t[0] > 20.0) & (t <= out[k].t)
    truth = flight.truth.flexure_flu[np.searchsorted(flight.truth.t, t - 1e-9)]
    theta = np.array([o.extra["flexure_rad_flu"][0] for o in out])
    theta_sd = np.array([o.extra["flexure_rad_flu"][1] for o in out])
    mu = np.array([o.extra["mounting_rad_flu"][0] for o in out])

    def rms(a):
        return np.sqrt(np.mean(a[window] ** 2, axis=0)) / ARCMIN

    assert rms(truth)[0] > 3.0                                  # the effect is there
    assert np.all(rms(mu + theta - truth) < 0.5)
    # The flexure alone carries the mounting's share of its slow part (2 arcmin here, 0.5 on
    # the paper's 234 s): still below the attitude error of the paper's model.
    assert rms(theta - truth).max() < min(2.0, rms(paper.attitude_enu).max())
    assert np.all(rms(flex.attitude_enu) < 0.5)
    assert rms(flex.attitude_enu).max() < 0.2 * rms(paper.attitude_enu).max()
    assert np.mean(np.abs(theta - truth)[window] < 3 * theta_sd[window]) > 0.95
    assert _max(flex.gyro_bias_flu[k], DEG_H) < 0.6 * _max(paper.gyro_bias_flu[k], DEG_H)


@pytest.mark.parametrize("model", ["paper12", "full15"])
def test_delay_state_finds_an_unknown_master_latency(model):
    """The master's data are 50 ms older than their stamps; the aligner is told 0. Velocity
    and attitude matching in the turns see acceleration x delay and rate x delay."""
    flight = _flight({"master_latency_s": 0.05})
    _, paper, k = _align(flight, master_latency_s=0.0)
    out, delay, _ = _align(flight, master_latency_s=0.0, estimate_delay=True, model=model)
    latency, latency_sd = out[k].extra["master_latency_s"]
    assert abs(latency - 0.05) < 0.002 and abs(latency - 0.05) < 3 * latency_sd
    # Without the delay state: 0.68' with today's adaptive defaults (above 2' with the former
    # nominal R, zeta 50 and xi_min 0.5), against 0.1' with it.
    assert _max(paper.attitude_enu[k], ARCMIN) > 0.5
    assert _max(delay.attitude_enu[k], ARCMIN) < 0.1
    assert _max(delay.gyro_bias_flu[k], DEG_H) < 0.2
    assert _max(delay.accel_bias_flu[k, :2], MG) < 0.02


@pytest.mark.parametrize("model", ["paper12", "full15"])
def test_lever_arm_states_correct_a_roughly_known_lever_arm(rigid_flight, model):
    """The lever arm is given (0.7, -0.8, 0.5) m wrong: the paper's model takes the omega x dr
    velocity for accelerometer bias; the lever-arm states find the arm to 2 cm."""
    flight = rigid_flight
    wrong = (np.asarray(flight.truth.lever_arm_m) + [0.7, -0.8, 0.5]).tolist()
    _, paper, k = _align(flight, lever_arm_m=wrong)
    out, arm, _ = _align(flight, lever_arm_m=wrong, estimate_lever_arm=True, model=model)
    r, r_sd = out[k].extra["lever_arm_m"]
    err = r - flight.truth.lever_arm_m
    assert np.abs(err).max() < 0.02 and np.all(np.abs(err) < 3 * r_sd)
    assert _max(paper.accel_bias_flu[k, :2], MG) > 0.1
    assert _max(arm.accel_bias_flu[k, :2], MG) < 0.02
    assert _max(arm.gyro_bias_flu[k], DEG_H) < 0.2


@pytest.mark.parametrize("model", ["flex21", "full21"])
def test_all_options_together_on_a_flight_with_every_installation_effect(model):
    """flex21 + delay + lever arm against mounting, flexure, 30 ms latency and a lever arm
    wrong by (0.5, 0.5, -0.3) m at once, none of them known to the aligner."""
    flight = _flight({"flexure": {"sigma_deg": [0.05, 0.03, 0.01]}, "master_latency_s": 0.03})
    wrong = (np.asarray(flight.truth.lever_arm_m) + [0.5, 0.5, -0.3]).tolist()
    unknown = {"mounting_rpy_deg": [0.0, 0.0, 0.0], "lever_arm_m": wrong,
               "master_latency_s": 0.0}
    _, paper, k = _align(flight, **unknown)
    out, e, _ = _align(flight, model=model, estimate_delay=True, estimate_lever_arm=True,
                       **unknown)
    x = out[k].extra
    assert abs(x["master_latency_s"][0] - 0.03) < 0.003
    # The forward arm is the least observed in these 100 s (sigma 0.10 m): within 3 sigma
    # there, within 5 cm on the others.
    arm_err, arm_sd = x["lever_arm_m"][0] - flight.truth.lever_arm_m, x["lever_arm_m"][1]
    assert np.all(np.abs(arm_err) < 3 * arm_sd) and np.abs(arm_err[1:]).max() < 0.05
    assert _max(paper.attitude_enu[k], ARCMIN) > 10.0
    assert _max(e.attitude_enu[k], ARCMIN) < 0.5
    # Tilt and accelerometer bias share the flexure's unobservable slow part: 0.1 mg ~ 0.3'.
    assert _max(e.accel_bias_flu[k, :2], MG) < 0.1 < _max(paper.accel_bias_flu[k, :2], MG)
    assert _max(e.gyro_bias_flu[k], DEG_H) < 1.0


def test_delay_estimate_does_not_depend_on_how_the_streams_interleave(rigid_flight):
    """The fed-back delay moves the time at which the master is read; the slave samples still
    wait for the master data that time needs, so arrival order changes nothing."""
    events = list(run.flight_events(rigid_flight))[: 200 * 20 * 3]
    p = run.load_params(None, {**run.installation_params(rigid_flight.truth),
                               "estimate_delay": True, "master_latency_s": 0.0,
                               "model": "paper12"})
    late, masters = [], []
    for kind, s in events:       # every master message arrives 0.1 s late
        if kind == "slave_imu":
            while masters and masters[0][1].t <= s.t - 0.1:
                late.append(masters.pop(0))
            late.append((kind, s))
        else:
            masters.append((kind, s))
    late += masters
    a, b = Aligner(p).run(events), Aligner(p).run(late)
    assert len(a) == len(b) > 100
    for x, y in zip(a, b):
        assert x.t == y.t and x.extra["master_latency_s"] == y.extra["master_latency_s"]
        np.testing.assert_array_equal(x.phi_enu, y.phi_enu)


# ---------------------------------------------------------------- the full model (full15 / full21)

BANKED_MOUNT_RPY_DEG = [0.8, -0.6, 1.0]
BANKED_ACCEL_BIAS_MG = [0.1, -0.1, 0.2]


@pytest.fixture(scope="module")
def banked_flight():
    """The short flight (exact master, banked turns) with the slave mounted up to 1 deg per axis
    off and its accelerometer biases fixed at BANKED_ACCEL_BIAS_MG (0.2 mg on z)."""
    sc = load_scenario("short")
    sc["master_nav"] = "truth"
    sc["mounting_rpy_deg"] = BANKED_MOUNT_RPY_DEG
    sc["imu"]["slave"].update(sampling="fixed", accel_bias_mg=BANKED_ACCEL_BIAS_MG,
                              gyro_bias_deg_h=[1.2, -1.2, 1.2])
    return simulate(sc, group=1)


def test_full15_estimates_a_degree_of_mounting_and_the_z_accelerometer_bias(banked_flight):
    """Told a zero mounting, the paper's model reads the 1 deg mounting as misalignment and
    drift and has no z accelerometer bias at all; full15 finds the mounting to a small fraction
    of an arcmin and the z bias from the matched vertical velocity, which mount15 cannot."""
    flight = banked_flight
    roll = Rotation.from_quat(flight.truth.q_flu_enu).as_euler("ZYX")[:, 2]
    assert np.abs(roll).max() > 20.0 * DEG                    # banked turns
    mu_true = att.rotvec_from_dcm(flight.truth.C_mount_flu)
    assert _max(mu_true, DEG) > 0.9
    unknown = {"mounting_rpy_deg": [0.0, 0.0, 0.0]}
    o_paper, paper, k = _align(flight, **unknown)
    o_mount, _, _ = _align(flight, model="mount15", **unknown)
    out, full, _ = _align(flight, model="full15", **unknown)
    assert _max(paper.attitude_enu[k], ARCMIN) > 10.0
    assert _max(paper.gyro_bias_flu[k], DEG_H) > 5.0
    mu, mu_sd = out[k].extra["mounting_rad_flu"]
    assert _max(mu - mu_true, ARCMIN) < 0.2 and np.all(np.abs(mu - mu_true) < 3 * mu_sd)
    assert _max(full.attitude_enu[k], ARCMIN) < 0.1
    assert _max(full.gyro_bias_flu[k], DEG_H) < 0.2
    bz_err, bz_sd = full.accel_bias_flu[k, 2], out[k].accel_bias_std_flu[2]
    assert abs(bz_err) < 0.02 * MG and abs(bz_err) < 3 * bz_sd < 0.05 * MG
    assert _max(full.accel_bias_flu[k, :2], MG) < 0.02
    for o in (o_paper[k], o_mount[k]):                          # not in their state
        assert o.accel_bias_flu[2] == 0.0 and o.accel_bias_std_flu[2] == 0.0


def test_full15_vertical_channel_is_its_own_while_aligning_and_held_after(banked_flight):
    """full15 integrates the slave's vertical velocity and matches it: the error stays within
    centimetres per second of the truth without being copied from the master (paper12 copies
    it, lever arm included, at every update); free-inertial navigation holds the height."""
    flight = banked_flight
    t_end = flight.slave.t[0] + flight.truth.align_duration_s
    unknown = {"mounting_rpy_deg": [0.0, 0.0, 0.0]}
    out, full, _ = _align(flight, model="full15", **unknown)
    o_paper, _, _ = _align(flight, **unknown)
    free = np.array([o.state == AlignmentState.FREE_INERTIAL for o in out])
    aligning = (full.t > flight.slave.t[0] + 5.0) & ~free
    assert full.t[aligning][-1] > t_end - 0.2
    dvu = full.velocity_enu[aligning, 2]
    assert np.abs(dvu).max() < 0.02 and np.abs(dvu).max() > 1e-4
    # The paper's slave takes the master's vertical velocity, the full model's differs from it.
    v_paper = np.array([o.nav.v_enu[2] for o in o_paper])[aligning]
    v_full = np.array([o.nav.v_enu[2] for o in out])[aligning]
    assert np.abs(v_full - v_paper).max() > 1e-4
    assert free.sum() > 100
    assert all(o.nav.v_enu[2] == 0.0 for o in np.array(out)[free])
    assert len({o.nav.h for o in np.array(out)[free]}) == 1
