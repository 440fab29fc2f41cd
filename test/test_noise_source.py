"""Noise from the messages (R from the master's odometry and IMU covariances plus the
installation's own, Q from the slave IMU's), the parameters as the fallback and the override;
ALIGNED only with consistent innovations; the reported misalignment std inherits the master's."""
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from nav_msgs.msg import Odometry
from scipy.spatial.transform import Rotation
from sensor_msgs.msg import Imu

from transfer_alignment.align import params as P
from transfer_alignment.align.noise import measurement_noise, process_noise
from transfer_alignment.align.types import AlignmentState, MasterNavSample
from transfer_alignment.eval import run
from transfer_alignment.model import augmented as aug
from transfer_alignment.model import error_model as em
from transfer_alignment.nav import attitude as att
from transfer_alignment.ros import convert as C
from transfer_alignment.sim import load_scenario, simulate

DEG = math.pi / 180
ARCMIN = DEG / 60
rng = np.random.default_rng(7)

#: The paper model's layout (5 measurement rows).
PAPER12 = aug.layout("paper12", False, False)


def _spd(scale):
    """A random symmetric positive definite 3x3 matrix of size ``scale``."""
    a = rng.normal(size=(3, 3))
    return scale * (a @ a.T + 0.1 * np.eye(3))


def _odometry(q_xyzw, pose_cov=None, twist_cov=None):
    msg = Odometry()
    msg.pose.pose.orientation.x, msg.pose.pose.orientation.y, msg.pose.pose.orientation.z, \
        msg.pose.pose.orientation.w = map(float, q_xyzw)
    if pose_cov is not None:
        msg.pose.covariance = np.asarray(pose_cov, float).ravel()
    if twist_cov is not None:
        msg.twist.covariance = np.asarray(twist_cov, float).ravel()
    return msg


def _block6(block, first):
    c = np.zeros((6, 6))
    c[first:first + 3, first:first + 3] = block
    return c


# ---------------------------------------------------------------------------- the messages
def _with(index, value, n=3):
    c = np.eye(n).ravel() * 1e-6
    c[index] = value
    return c


@pytest.mark.parametrize("values, n, first", [
    (np.zeros(9), 3, 0), (np.r_[-1.0, np.zeros(8)], 3, 0), (_with(4, np.nan), 3, 0),
    (_with(8, -1e-6), 3, 0), (np.zeros(36), 6, 3), (_with(28, -1e-6, 6), 6, 3),
    (_with(0, -1.0, 6), 6, 0), ("not numbers", 3, 0), (np.ones(8), 3, 0)])
def test_covariances_absent_zero_marked_nan_or_negative_are_not_given(values, n, first):
    assert C.given_covariance(values, n, first) is None
    given = np.eye(n).ravel() * 1e-6
    np.testing.assert_array_equal(C.given_covariance(given, n, first), 1e-6 * np.eye(3))


def test_a_given_covariance_is_its_block():
    full = np.arange(36.0).reshape(6, 6)
    full = full + full.T + 100 * np.eye(6)
    np.testing.assert_array_equal(C.given_covariance(full.ravel(), 6, 3), full[3:, 3:])
    np.testing.assert_array_equal(C.given_covariance(full.ravel(), 6, 0), full[:3, :3])


def test_twist_covariance_is_rotated_from_the_body_to_enu():
    q = Rotation.from_euler("ZYX", [40.0, 5.0, -20.0], degrees=True)
    cov_body = _spd(1e-4)
    _, vel = C.odometry_covariances(_odometry(q.as_quat(), twist_cov=_block6(cov_body, 0)),
                                    q.as_quat())
    # Independent construction: body-frame velocity errors drawn from cov_body, each rotated
    # to ENU by scipy, their sample covariance.
    e_body = rng.multivariate_normal(np.zeros(3), cov_body, size=200_000)
    e_enu = q.apply(e_body)
    np.testing.assert_allclose(vel, np.cov(e_enu.T), rtol=0.02, atol=0.02 * cov_body.max())
    # A forward-only velocity error is an error along the body's forward axis in ENU.
    fwd = np.diag([4e-4, 0.0, 0.0])
    _, vel = C.odometry_covariances(_odometry(q.as_quat(), twist_cov=_block6(fwd, 0)),
                                    q.as_quat())
    f = q.apply([1.0, 0.0, 0.0])
    np.testing.assert_allclose(vel, 4e-4 * np.outer(f, f), atol=1e-15)


def test_ned_frd_covariances_map_to_enu_flu_axes():
    q_frd_ned = Rotation.from_euler("ZYX", [30.0, 0.0, 0.0], degrees=True).as_quat()
    q_flu_enu = C.quat_flu_enu_from_frd_ned(q_frd_ned)
    # The variance of a rotation about north (NED x) is one about north (ENU y); one of the
    # velocity along FRD y (right) is along the FLU -y axis, i.e. the body's right in ENU.
    pose = _block6(np.diag([9e-8, 0.0, 0.0]), 3)
    twist = _block6(np.diag([0.0, 4e-4, 0.0]), 0)
    att_enu, vel = C.odometry_covariances(_odometry(q_frd_ned, pose, twist), q_flu_enu, ned=True)
    np.testing.assert_allclose(att_enu, np.diag([0.0, 9e-8, 0.0]), atol=1e-20)
    right = Rotation.from_quat(q_flu_enu).apply([0.0, -1.0, 0.0])
    np.testing.assert_allclose(vel, 4e-4 * np.outer(right, right), atol=1e-15)


def test_imu_message_covariances_reach_the_sample_in_flu():
    msg = Imu()
    g = np.diag([1e-8, 2e-8, 3e-8])
    msg.angular_velocity_covariance = g.ravel()
    s = C.imu_from_msg(msg)
    np.testing.assert_array_equal(np.reshape(s.gyro_cov, (3, 3)), g)
    assert s.accel_cov is None                       # all zero: unknown
    g[0, 1] = g[1, 0] = 5e-9
    msg.angular_velocity_covariance = g.ravel()
    s = C.imu_from_msg(msg, frd=True)                # FRD y, z flip: the x-y term changes sign
    assert s.gyro_cov[1] == -5e-9 and s.gyro_cov[4] == 2e-8
    msg.linear_acceleration_covariance[0] = -1.0
    assert C.imu_from_msg(msg).accel_cov is None


# ---------------------------------------------------------------------------- R and Q
def _master(att_cov=None, vel_cov=None):
    return MasterNavSample(0.0, np.array([0.0, 0.0, 0.0, 1.0]), np.zeros(3), 0.6, 0.2, 100.0,
                           att_cov, vel_cov)


def test_measurement_noise_falls_back_to_the_parameters_block_by_block():
    p = P.validate({"installation_velocity_noise_m_s": 0.02,
                    "installation_attitude_noise_deg": 0.004})
    R_par, src = measurement_noise(p, PAPER12)
    sv, sa = p["velocity_noise_m_s"], p["attitude_noise_deg"] * DEG
    np.testing.assert_array_equal(R_par, np.diag([sv**2, sv**2, sa**2, sa**2, sa**2]))
    assert src == "parameters"
    assert measurement_noise(p, PAPER12, _master())[1] == "parameters"
    V = _spd(1e-4)
    R, src = measurement_noise(p, PAPER12, _master(vel_cov=V), np.eye(3))
    iv = p["installation_velocity_noise_m_s"]
    np.testing.assert_allclose(R[:2, :2], V[:2, :2] + iv**2 * np.eye(2))
    np.testing.assert_array_equal(R[2:, 2:], R_par[2:, 2:])
    assert src == "mixed"
    A = _spd(1e-8)
    R, src = measurement_noise(p, PAPER12, _master(A, V), np.eye(3))
    assert src == "messages"
    ia = p["installation_attitude_noise_deg"] * DEG
    np.testing.assert_allclose(R[2:, 2:], A + ia**2 * np.eye(3))
    # The override: the parameters even when the messages give covariances.
    R, src = measurement_noise(P.validate({"noise_source": "parameters"}), PAPER12,
                               _master(A, V))
    np.testing.assert_array_equal(R, R_par)
    assert src == "parameters"


def test_euler_attitude_noise_is_the_master_rotation_mapped_by_finite_differences():
    """R of the Euler residual from the master's rotation covariance about the ENU axes: the
    residual's change under small rotations of the master about E, N, U (finite differences)
    maps the covariance, whatever the project's Jacobian says."""
    C_slave = att.dcm_rfu_from_flu(Rotation.from_euler("ZYX", [70.0, 8.0, -25.0],
                                                       degrees=True).as_matrix())
    C_master = C_slave.copy()
    h = 1e-7
    J = np.empty((3, 3))
    for i in range(3):
        d = np.zeros(3)
        d[i] = h
        J[:, i] = (em.attitude_residual(C_slave, att.dcm_from_rotvec(d) @ C_master)
                   - em.attitude_residual(C_slave, att.dcm_from_rotvec(-d) @ C_master)) / (2 * h)
    A = _spd(1e-8)
    p = P.validate({"installation_attitude_noise_deg": 0.0})
    _, H = em.measurement(C_slave, np.zeros(3), C_master, np.zeros(3), "euler")
    R, _ = measurement_noise(p, PAPER12, _master(A, None), H[2:5, 4:7])
    np.testing.assert_allclose(R[2:, 2:], J @ A @ J.T, rtol=1e-5)


def test_process_noise_from_the_slave_covariance_is_variance_times_interval():
    p = P.validate({})
    Q_par, src = process_noise(p)
    assert src == "parameters"
    dt = 0.005
    g = np.diag([1.0, 2.0, 3.0]) * 1e-9          # FLU per-sample variances, (rad/s)^2
    a = np.diag([4.0, 5.0, 6.0]) * 1e-6
    Q, src = process_noise(p, tuple(a.ravel()), tuple(g.ravel()), dt)
    assert src == "messages"
    # RFU = (-y, x, z) of FLU: the variances of x and y swap.
    np.testing.assert_allclose(np.diag(Q), np.r_[5, 4, 6, 2 * 1e-3, 1e-3, 3 * 1e-3] * 1e-6 * dt)
    # ARW N from sigma = N sqrt(f_s): 0.01 deg/sqrt(h) at 200 Hz is sigma^2 dt = N^2.
    N = 0.01 * DEG / 60.0
    Q, _ = process_noise(p, None, (N**2 / dt, 0, 0, 0, N**2 / dt, 0, 0, 0, N**2 / dt), dt)
    np.testing.assert_allclose(np.diag(Q)[3:], N**2)
    np.testing.assert_array_equal(Q[:3, :3], Q_par[:3, :3])
    assert process_noise(P.validate({"noise_source": "parameters"}), tuple(a.ravel()),
                         tuple(g.ravel()), dt)[1] == "parameters"


# ---------------------------------------------------------------------------- the aligner
@pytest.fixture(scope="module")
def flight():
    sc = load_scenario("short")
    sc["master_nav"] = "truth"
    return simulate(sc, group=1)


def _events(flight, slave_cov=None, att_cov=None, vel_cov=None):
    """The flight's events with the covariances put on the samples (None: as simulated)."""
    for kind, s in run.flight_events(flight):
        if kind == "slave_imu" and slave_cov is not None:
            s = s._replace(gyro_cov=slave_cov[0], accel_cov=slave_cov[1])
        elif kind == "master_nav" and att_cov is not None:
            s = s._replace(att_cov_enu=att_cov, vel_cov_enu=vel_cov)
        yield kind, s


def _align(flight, events, **params):
    from transfer_alignment.align.aligner import Aligner

    p = run.installation_params(flight.truth)
    p.update(params)
    return Aligner(run.load_params(None, p)).run(events)


def _aligned(outputs):
    return [o for o in outputs if o.state == AlignmentState.ALIGNED]


@pytest.fixture(scope="module")
def good(flight):
    return _align(flight, _events(flight))


def test_message_covariances_equal_to_the_parameters_give_the_same_alignment(flight):
    p = P.validate({})
    dt = float(np.median(np.diff(flight.slave.t)))
    arw = p["gyro_noise_deg_rt_h"] * DEG / 60.0
    vrw = p["accel_noise_ug_rt_hz"] * 1e-6 * 9.80665
    slave_cov = (tuple((arw**2 / dt * np.eye(3)).ravel()), tuple((vrw**2 / dt * np.eye(3)).ravel()))
    sv, sa = p["velocity_noise_m_s"], p["attitude_noise_deg"] * DEG
    # One master read per epoch: the mean over the master samples divides only the messages'.
    common = dict(attitude_measurement="dcm", installation_velocity_noise_m_s=0.0,
                  installation_attitude_noise_deg=0.0, master_averaging=False)
    ref = _align(flight, _events(flight), **common)
    same = _align(flight, _events(flight, slave_cov, sa**2 * np.eye(3), sv**2 * np.eye(3)),
                  **common)
    assert ref[-1].diagnostics["process_noise_source"] == "parameters"
    assert ref[-1].diagnostics["measurement_noise_source"] == "parameters"
    assert same[-1].diagnostics["process_noise_source"] == "messages"
    assert same[-1].diagnostics["measurement_noise_source"] == "messages"
    assert len(ref) == len(same)
    np.testing.assert_allclose(same[-1].gyro_bias_flu, ref[-1].gyro_bias_flu, rtol=1e-6,
                               atol=1e-12)
    np.testing.assert_allclose(same[-1].phi_enu, ref[-1].phi_enu, rtol=1e-6, atol=1e-12)
    # A ten times noisier slave, as its messages say: its drift estimate is less certain.
    coarse = tuple(100 * np.asarray(slave_cov[0])), slave_cov[1]
    noisy = _align(flight, _events(flight, coarse), **common)
    k = max(i for i, o in enumerate(noisy) if o.state != AlignmentState.FREE_INERTIAL)
    assert noisy[k].gyro_bias_std_flu.max() > 1.5 * same[k].gyro_bias_std_flu.max()
    # The override ignores them.
    over = _align(flight, _events(flight, coarse), noise_source="parameters", **common)
    np.testing.assert_array_equal(over[-1].gyro_bias_flu, ref[-1].gyro_bias_flu)
    assert over[-1].diagnostics["process_noise_source"] == "parameters"


def test_the_misalignment_std_inherits_the_masters_attitude_variance(flight, good):
    var = (0.3 * ARCMIN) ** 2
    base = good       # no covariance on the samples: the parameters' R
    given = _align(flight, _events(flight, att_cov=var * np.eye(3), vel_cov=None),
                   noise_source="parameters")   # the same filter, only the reporting differs
    k = max(i for i, o in enumerate(base) if o.state != AlignmentState.FREE_INERTIAL)
    np.testing.assert_allclose(given[k].phi_std ** 2, base[k].phi_std ** 2 + var, rtol=1e-9)
    np.testing.assert_array_equal(given[k].gyro_bias_std_flu, base[k].gyro_bias_std_flu)


#: The lever arm (about 6 m) ignored: never consistent.  Noise parameters ten times too
#: small for the simulated slave: inconsistent in some windows.
WRONG = {"lever arm": dict(lever_arm_m=[0.0, 0.0, 0.0]),
         "noise": dict(velocity_noise_m_s=0.0005, attitude_noise_deg=0.00005,
                       gyro_noise_deg_rt_h=0.0005, accel_noise_ug_rt_hz=1.0)}


@pytest.mark.parametrize("wrong", sorted(WRONG))
def test_aligned_is_withheld_while_the_innovations_are_inconsistent(flight, wrong):
    # The paper's model: its stds converge whatever the lever arm, so the innovation test alone
    # is what withholds ALIGNED (the bank's mounting states may not converge at all here).
    good = _align(flight, _events(flight), model="paper12")
    assert _aligned(good)
    assert np.all(np.abs(flight.truth.lever_arm_m) > 0.2)
    bad = _align(flight, _events(flight), model="paper12", **WRONG[wrong])
    withheld = [o for o in bad if o.reason.startswith("ALIGNED withheld: innovations")]
    assert withheld and all(o.state == AlignmentState.ALIGNING for o in withheld)
    assert all("innovations" in o.advice and o.quality < 1.0 for o in withheld)
    # ALIGNED never with the verdict's innovation advice (the same window decides both).
    assert not any("innovations" in o.advice for o in _aligned(bad) + _aligned(good))
    # Withheld only for the innovations: converged by the std thresholds.
    assert not any("not converged" in o.advice for o in withheld)
    if wrong == "lever arm":
        assert not _aligned(bad)


# ---------------------------------------------------------------------------- the referee
#: The referee beside the repository (../shared/referee), or where REFEREE_DIR says.
REFEREE = Path(os.environ.get("REFEREE_DIR")
               or Path(__file__).resolve().parents[1].parent / "shared" / "referee")
#: A 30 s alignment, 5 s after it (a few seconds of generation), the seed's flight.
SHORT = ["--align-s", "30", "--nav-s", "5"]


@pytest.mark.skipif(not (REFEREE / "gen.py").is_file(),
                    reason=f"the referee is absent (expected at {REFEREE})")
@pytest.mark.parametrize("scenario", [
    "nominal",
    # The slave-only flexure (0.05 deg, about 3 arcmin rms): the default bank's full21 carries
    # it (the paper's 12 states alone do not cover it).
    "disturbed"])
def test_referee_errors_at_align_end_are_within_three_reported_sigma(tmp_path, scenario):
    """A referee flight (its own generator, conventions and noise, covariances in its
    messages): at align end every misalignment and gyro drift error (the scorer's, against
    the effective drift when it gives one) is within 3 of the reported standard deviations."""
    from transfer_alignment.bag import align

    flight = tmp_path / "flight"
    subprocess.run([sys.executable, str(REFEREE / "gen.py"), "--out", str(flight), "--seed",
                    "31", "--scenario", scenario, *SHORT], cwd=REFEREE, check=True,
                   capture_output=True)
    truth = json.loads((flight / "truth.json").read_text())
    res = align.align_bag(flight / "bag", tmp_path / "out",
                          {"lever_arm_m": truth["lever_arm_m"],
                           "align_duration_s": truth["config"]["align_s"]},
                          {"master_frame": "master_imu", "slave_frame": "slave_imu"})
    score = json.loads(subprocess.run(
        [sys.executable, str(REFEREE / "score.py"), str(flight), str(tmp_path / "out")],
        cwd=REFEREE, check=True, capture_output=True, text=True).stdout)["align_end"]
    end = [o for o in res.outputs if o.state != AlignmentState.FREE_INERTIAL][-1]
    assert end.diagnostics["measurement_noise_source"] == "messages"
    assert end.diagnostics["process_noise_source"] == "messages"
    e_att = np.array([score["attitude_error_arcmin"][k] for k in ("phi_E", "phi_N", "phi_U")])
    gyro = score.get("gyro_bias_error_vs_effective_dph", score["gyro_bias_error_dph"])
    e_gyro = np.array([gyro[k] for k in "xyz"])
    sd_att = end.phi_std / ARCMIN
    sd_gyro = end.gyro_bias_std_flu / (DEG / 3600)
    assert np.all(np.abs(e_att) <= 3 * sd_att), (e_att, sd_att)
    assert np.all(np.abs(e_gyro) <= 3 * sd_gyro), (e_gyro, sd_gyro)


def test_master_rate_covariance_enters_the_velocity_through_the_lever_arm():
    """C_m [r x] G [r x]^T C_m^T against master rates drawn from G through slave_point."""
    from types import SimpleNamespace

    from transfer_alignment.align.loop import ErrorStateLoop, slave_point

    r = np.array([3.0, -2.0, 0.5])
    G = _spd(1e-6)
    C_m = Rotation.from_euler("ZYX", [120.0, 4.0, 15.0], degrees=True).as_matrix()
    loop = SimpleNamespace(_lever_arm_m=r, master_gyro_cov=tuple(G.ravel()), _rx=(None, None))
    cov = ErrorStateLoop._lever_arm_cov(loop, C_m)
    m = _master()
    w0 = np.array([0.1, -0.05, 0.2])
    v = np.array([slave_point(m, C_m, w0 + dw, r)[0]
                  for dw in rng.multivariate_normal(np.zeros(3), G, size=20_000)])
    np.testing.assert_allclose(cov, np.cov(v.T), rtol=0.05, atol=0.05 * np.abs(cov).max())
    assert ErrorStateLoop._lever_arm_cov(SimpleNamespace(_lever_arm_m=np.zeros(3),
                                                         master_gyro_cov=loop.master_gyro_cov,
                                                         _rx=(None, None)), C_m) is None
    # [r x] formed once per lever-arm array: a new array (feedback) forms it again.
    assert ErrorStateLoop._lever_arm_cov(loop, C_m).tobytes() == cov.tobytes()
    loop._lever_arm_m = 2.0 * r
    np.testing.assert_allclose(ErrorStateLoop._lever_arm_cov(loop, C_m), 4.0 * cov, rtol=1e-12)
    p = P.validate({"installation_velocity_noise_m_s": 0.02})
    R, _ = measurement_noise(p, PAPER12, _master(vel_cov=np.zeros((3, 3)) + 1e-6 * np.eye(3)),
                             np.eye(3), cov)
    iv = p["installation_velocity_noise_m_s"]
    np.testing.assert_allclose(R[:2, :2], 1e-6 * np.eye(2) + iv**2 * np.eye(2) + cov[:2, :2])


def _direct_imu_covariance(values, frd):
    """imu_covariance without its memo: the checks and the axis map on every call."""
    c = C.given_covariance(values, 3, 0)
    if c is None:
        return None
    if frd:
        c = C._FRD_FLU @ c @ C._FRD_FLU
    return tuple(c.ravel().tolist())


def test_covariance_memo_gives_the_direct_results_and_tells_signed_zeros_apart():
    """The memo (by bits, and by identity for tuples) returns what the direct computation
    returns for every kind of input, repeated and interleaved, and its arrays are read-only."""
    diag = (1e-6, 0.0, 0.0, 0.0, 2e-6, 0.0, 0.0, 0.0, 3e-6)
    cases = [diag, tuple(-v if v == 0.0 else v for v in diag), (0.0,) * 9, (-1.0,) + diag[1:],
             (math.nan,) + diag[1:], (-1e-6,) + diag[1:], np.array(diag), list(diag),
             (1e-6, 5e-7, 0.0, 1e-7, 2e-6, 0.0, 0.0, 0.0, 3e-6), ("a",) * 9, (1.0, 2.0)]
    for _ in range(2):
        for values in cases:
            for frd in (False, True):
                got, want = C.imu_covariance(values, frd), _direct_imu_covariance(values, frd)
                assert (got is None) == (want is None)
                if want is not None:
                    assert np.array(got).tobytes() == np.array(want).tobytes()
    signed = C.imu_covariance(cases[1])
    assert math.copysign(1.0, signed[1]) == -1.0
    assert math.copysign(1.0, C.imu_covariance(diag)[1]) == 1.0
    full = np.arange(36, dtype=float).reshape(6, 6) * 1e-3
    full = full @ full.T
    odom = _odometry((0.0, 0.0, 0.3, math.sqrt(1 - 0.09)), pose_cov=full.ravel(),
                     twist_cov=full.ravel())
    q = (0.0, 0.0, 0.3, math.sqrt(1 - 0.09))
    for ned in (False, True, False):
        att, vel = C.odometry_covariances(odom, q, ned=ned)
        want_att = C.given_covariance(full.ravel(), 6, 3)
        want_vel = C.given_covariance(full.ravel(), 6, 0)
        if ned:
            want_att = C._NED_ENU @ want_att @ C._NED_ENU.T
            want_vel = C._FRD_FLU @ want_vel @ C._FRD_FLU
        R = np.array([C.quat_rotate(q, e) for e in np.eye(3)]).T     # as before the memo
        np.testing.assert_array_equal(att, want_att)
        np.testing.assert_array_equal(vel, R @ want_vel @ R.T)
        assert not att.flags.writeable


def test_process_noise_memo_gives_the_direct_results_per_tuple_and_keeps_its_arrays():
    """The rotated covariances of tuples are formed once per tuple object (align/noise.py):
    every call gives the bits of the direct computation (lists and arrays are not memoised),
    an equal tuple with a signed zero its own, and the shared arrays are read-only."""
    from transfer_alignment.align import noise

    p = P.validate({"noise_source": "messages"})
    g = (1e-9, 2e-10, 0.0, 2e-10, 2e-9, 0.0, 0.0, 0.0, 3e-9)
    a = (4e-6, 0.0, 1e-7, 0.0, 5e-6, 0.0, 1e-7, 0.0, 6e-6)
    signed = tuple(-v if v == 0.0 else v for v in g)
    for _ in range(3):
        for gyro, accel in ((g, a), (signed, a), (g, list(a)), (np.array(g), a)):
            Q, src = process_noise(p, accel, gyro, 0.005)
            want = np.diag([(p["accel_noise_ug_rt_hz"] * 1e-6 * 9.80665) ** 2] * 3
                           + [(p["gyro_noise_deg_rt_h"] * DEG / 60.0) ** 2] * 3)
            for i, cov in ((0, accel), (3, gyro)):
                want[i:i + 3, i:i + 3] = noise._rotate_flu_cov(cov) * 0.005
            assert src == "messages" and Q.tobytes() == want.tobytes()
            Q[0, 0] = 1.0                       # the caller's: the memo's Qc unchanged
    assert noise._flu_cov_rfu(signed).tobytes() == noise._rotate_flu_cov(signed).tobytes()
    assert noise._flu_cov_rfu(signed) is not noise._flu_cov_rfu(g)
    assert not noise._flu_cov_rfu(g).flags.writeable
    assert noise._flu_cov_rfu(g) is noise._flu_cov_rfu(g)


def test_parameter_noise_memo_gives_a_fresh_copy_of_the_direct_matrix():
    """measurement_noise's parameter R (and process_noise's Qc) are formed once per
    parameters and copied out: changing one returned leaves the next unchanged."""
    for model in ("paper12", "full15"):
        lay = aug.layout(model)
        for v_std, a_deg in ((0.05, 0.02), (0.1, 0.02), (0.05, 0.5)):
            p = P.validate({"velocity_noise_m_s": v_std, "attitude_noise_deg": a_deg})
            for _ in range(2):
                R, src = measurement_noise(p, lay)
                want = aug.measurement_noise(lay, v_std, a_deg * DEG)
                assert src == "parameters" and R.tobytes() == want.tobytes()
                R[0, 0] = -1.0
                Q, _ = process_noise(p)
                Q[0, 0] = -1.0
            assert process_noise(p)[0][0, 0] > 0.0
