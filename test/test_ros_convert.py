"""Message <-> core conversions: round trips, NED/FRD drivers against an independent
aerospace-convention construction, body-frame twist, and reasons for bad messages."""
import math
from types import SimpleNamespace

import numpy as np
import pytest
from builtin_interfaces.msg import Time
from nav_msgs.msg import Odometry
from scipy.spatial.transform import Rotation
from sensor_msgs.msg import Imu, NavSatFix, NavSatStatus

from transfer_alignment.align.types import (AlignmentOutput, AlignmentState, ImuSample,
                                            MasterNavSample, NavSolution)
from transfer_alignment.nav import attitude as att
from transfer_alignment.nav import earth
from transfer_alignment.ros import convert as C

DEG = math.pi / 180.0
RNG = np.random.default_rng(7)


def _same_rotation(q1, q2, tol=1e-12):
    q1, q2 = np.asarray(q1, float), np.asarray(q2, float)
    return min(np.linalg.norm(q1 - q2), np.linalg.norm(q1 + q2)) < tol


def _imu_msg(t_sec=12, t_ns=345_678_901, gyro=(0.01, -0.02, 0.3), accel=(0.1, 0.2, 9.8),
             frame="slave_imu"):
    m = Imu()
    m.header.stamp = Time(sec=t_sec, nanosec=t_ns)
    m.header.frame_id = frame
    m.angular_velocity.x, m.angular_velocity.y, m.angular_velocity.z = gyro
    m.linear_acceleration.x, m.linear_acceleration.y, m.linear_acceleration.z = accel
    return m


def _odometry(q_xyzw, v_body, stamp=Time(sec=100, nanosec=5_000_000)):
    m = Odometry()
    m.header.stamp = stamp
    m.header.frame_id = "map"
    m.child_frame_id = "master"
    o = m.pose.pose.orientation
    o.x, o.y, o.z, o.w = (float(c) for c in q_xyzw)
    lin = m.twist.twist.linear
    lin.x, lin.y, lin.z = (float(c) for c in v_body)
    return m


def _fix(lat_deg=45.5, lon_deg=-73.6, alt=120.0, stamp=Time(sec=100, nanosec=5_000_000)):
    f = NavSatFix()
    f.header.stamp = stamp
    f.status.status = NavSatStatus.STATUS_FIX
    f.latitude, f.longitude, f.altitude = lat_deg, lon_deg, alt
    return f


def C_frd_ned(heading, pitch, roll):
    """Aerospace 3-2-1 Euler angles (heading clockwise from north, pitch nose up, roll right
    wing down) -> C body FRD -> NED = Rz(heading) Ry(pitch) Rx(roll)."""
    ch, sh, cp, sp, cr, sr = (math.cos(heading), math.sin(heading), math.cos(pitch),
                              math.sin(pitch), math.cos(roll), math.sin(roll))
    Rz = np.array([[ch, -sh, 0], [sh, ch, 0], [0, 0, 1]])
    Ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    Rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    return Rz @ Ry @ Rx


def C_flu_enu(heading, pitch, roll):
    """The same physical attitude in the project's convention: ENU, paper Euler angles (yaw
    counter-clockwise = -heading) on RFU, relabelled to FLU."""
    return att.dcm_flu_from_rfu(att.dcm_from_euler(pitch, roll, -heading))


# ---------------------------------------------------------------------------- time
def test_stamp_integer_nanoseconds_exact_and_float_seconds_within_resolution():
    for sec, ns in [(0, 0), (12, 345_678_901), (1_765_000_000, 999_999_999)]:
        st = Time(sec=sec, nanosec=ns)
        assert C.stamp_to_ns(st) == sec * 10**9 + ns
        back = C.stamp_from_ns(C.stamp_to_ns(st))
        assert (back.sec, back.nanosec) == (sec, ns)
        t = C.stamp_to_s(st)
        assert abs(t - (sec + ns / 1e9)) <= math.ulp(max(t, 1.0))
        b = C.stamp_from_s(t)
        # float seconds carry ~ulp(t)/2 of the stamp: exact for simulation-size stamps
        assert abs(C.stamp_to_ns(b) - C.stamp_to_ns(st)) <= max(1, math.ulp(t) * 1e9)
    assert C.stamp_from_s(1.9999999999) == Time(sec=2, nanosec=0)


# ---------------------------------------------------------------------------- Imu
def test_imu_round_trip_flu_and_orientation_marked_absent():
    m = _imu_msg()
    s = C.imu_from_msg(m)
    assert s.t == pytest.approx(12.345678901, abs=1e-12)
    np.testing.assert_array_equal(s.gyro_flu, [0.01, -0.02, 0.3])
    np.testing.assert_array_equal(s.accel_flu, [0.1, 0.2, 9.8])
    back = C.imu_to_msg(s, "slave_imu")
    assert back.header == m.header
    assert back.angular_velocity == m.angular_velocity
    assert back.linear_acceleration == m.linear_acceleration
    assert back.orientation_covariance[0] == -1.0
    assert C.check_imu(back) == ""


def test_frd_imu_at_rest_reads_up_specific_force_and_right_turn_as_minus_z_in_flu():
    # A level FRD IMU at rest: specific force points up = -z_frd; turning right = +z_frd.
    m = _imu_msg(gyro=(0.0, 0.0, 0.2), accel=(0.0, 0.0, -9.81))
    s = C.imu_from_msg(m, frd=True)
    np.testing.assert_array_equal(s.accel_flu, [0.0, 0.0, 9.81])
    np.testing.assert_array_equal(s.gyro_flu, [0.0, 0.0, -0.2])
    back = C.imu_to_msg(s, "imu_frd", frd=True)
    assert back.angular_velocity == m.angular_velocity
    assert back.linear_acceleration == m.linear_acceleration


def test_imu_covariances_filled_from_arrays_and_sizes_checked():
    s = ImuSample(1.0, np.zeros(3), np.zeros(3))
    m = C.imu_to_msg(s, "imu", gyro_covariance=C.covariance_from_std([1e-3, 2e-3, 3e-3]),
                     accel_covariance=np.eye(3).reshape(-1) * 0.01)
    np.testing.assert_allclose(m.angular_velocity_covariance[[0, 4, 8]], [1e-6, 4e-6, 9e-6])
    np.testing.assert_allclose(m.linear_acceleration_covariance.reshape(3, 3), np.eye(3) * 0.01)
    with pytest.raises(ValueError, match="gyro_covariance"):
        C.imu_to_msg(s, "imu", gyro_covariance=[1.0, 2.0])


# ---------------------------------------------------------------------------- Odometry
def test_body_twist_rotated_into_enu_for_a_climbing_north_west_heading():
    # Heading 330 deg (north-west by 30 deg), pitch 10 deg, flying 10 m/s along its nose.
    heading, pitch = -30.0 * DEG, 10.0 * DEG
    q = att.quat_from_dcm(C_flu_enu(heading, pitch, 5.0 * DEG))
    m = C.master_nav_from_msgs(_odometry(q, [10.0, 0.0, 0.0]), _fix())
    expected = 10.0 * np.array([math.cos(pitch) * math.sin(heading),
                                math.cos(pitch) * math.cos(heading), math.sin(pitch)])
    np.testing.assert_allclose(m.v_enu, expected, atol=1e-12)
    assert _same_rotation(m.q_flu_enu, q)


def test_ned_frd_driver_attitude_and_velocity_match_aerospace_euler_construction():
    for _ in range(20):
        heading, pitch, roll = (RNG.uniform(-math.pi, math.pi), RNG.uniform(-1.4, 1.4),
                                RNG.uniform(-math.pi, math.pi))
        C_ned = C_frd_ned(heading, pitch, roll)
        v_frd = RNG.normal(size=3) * 20.0
        odom = _odometry(Rotation.from_matrix(C_ned).as_quat(), v_frd)
        m = C.master_nav_from_msgs(odom, _fix(), ned=True)
        C_enu = C_flu_enu(heading, pitch, roll)
        assert _same_rotation(m.q_flu_enu, att.quat_from_dcm(C_enu), 1e-9)
        v_ned = C_ned @ v_frd
        np.testing.assert_allclose(m.v_enu, [v_ned[1], v_ned[0], -v_ned[2]], atol=1e-9)


def test_odometry_round_trip_enu_and_ned():
    for ned in (False, True):
        q = Rotation.random(random_state=RNG).as_quat()
        odom = _odometry(q, [3.0, -1.0, 0.5])
        fix = _fix()
        m = C.master_nav_from_msgs(odom, fix, ned=ned)
        assert m.t == pytest.approx(100.005, abs=1e-12)
        assert (m.lat, m.lon, m.h) == pytest.approx((45.5 * DEG, -73.6 * DEG, 120.0), abs=1e-15)
        back = C.odometry_from_nav(m, "map", "master", ned=ned)
        bq = back.pose.pose.orientation
        assert _same_rotation([bq.x, bq.y, bq.z, bq.w], q, 1e-12)
        bl = back.twist.twist.linear
        np.testing.assert_allclose([bl.x, bl.y, bl.z], [3.0, -1.0, 0.5], atol=1e-12)
        assert back.header == odom.header and back.child_frame_id == "master"
        bf = C.fix_from_nav(m, "gnss")
        assert (bf.latitude, bf.longitude, bf.altitude) == pytest.approx((45.5, -73.6, 120.0),
                                                                         abs=1e-12)
        assert bf.header.stamp == fix.header.stamp
        assert C.check_odometry(back) == "" and C.check_nav_sat_fix(bf) == ""


def test_slave_solution_odometry_has_body_rate_local_position_and_covariances():
    lat0, lon0, h0 = 0.7, 0.2, 50.0
    r_m, _ = earth.radii(lat0)
    d = 100.0
    nav = NavSolution(5.0, att.quat_from_dcm(C_flu_enu(0.3, 0.0, 0.0)),
                      np.array([1.0, 2.0, 0.0]), lat0 + d / (r_m + h0), lon0, h0,
                      np.array([0.01, 0.02, 0.03]))
    pose_cov = C.covariance_from_std([1, 2, 3, 0.1, 0.2, 0.3])
    odom = C.odometry_from_nav(nav, "enu", "slave_imu", origin=(lat0, lon0, h0),
                               pose_covariance=pose_cov, twist_covariance=np.eye(6).reshape(-1))
    p = odom.pose.pose.position
    # 100 m due north: up drops by the Earth's curvature d^2 / (2 R)
    np.testing.assert_allclose([p.x, p.y, p.z], [0.0, d, -d * d / (2 * r_m)], atol=1e-3)
    w = odom.twist.twist.angular
    assert (w.x, w.y, w.z) == (0.01, 0.02, 0.03)
    np.testing.assert_allclose(odom.pose.covariance.reshape(6, 6), pose_cov)
    np.testing.assert_allclose(odom.twist.covariance.reshape(6, 6), np.eye(6))
    np.testing.assert_allclose(C.position_enu_from_odometry(odom), [p.x, p.y, p.z])
    ned = C.odometry_from_nav(nav, "ned", "slave_frd", origin=(lat0, lon0, h0), ned=True)
    pn = ned.pose.pose.position
    np.testing.assert_allclose([pn.x, pn.y, pn.z], [p.y, p.x, -p.z], atol=1e-12)
    np.testing.assert_allclose(C.position_enu_from_odometry(ned, ned=True), [p.x, p.y, p.z],
                               atol=1e-12)
    wn = ned.twist.twist.angular
    assert (wn.x, wn.y, wn.z) == (0.01, -0.02, -0.03)


def test_fix_covariance_type_follows_the_array():
    nav = MasterNavSample(1.0, np.array([0, 0, 0, 1.0]), np.zeros(3), 0.1, 0.2, 3.0)
    assert C.fix_from_nav(nav, "f").position_covariance_type == NavSatFix.COVARIANCE_TYPE_UNKNOWN
    diag = C.fix_from_nav(nav, "f", C.covariance_from_std([1.0, 2.0, 3.0]))
    assert diag.position_covariance_type == NavSatFix.COVARIANCE_TYPE_DIAGONAL_KNOWN
    assert list(diag.position_covariance[[0, 4, 8]]) == [1.0, 4.0, 9.0]
    full = np.eye(3)
    full[0, 1] = full[1, 0] = 0.5
    assert (C.fix_from_nav(nav, "f", full).position_covariance_type
            == NavSatFix.COVARIANCE_TYPE_KNOWN)


def test_alignment_output_messages_frames_and_units():
    nav = NavSolution(7.25, np.array([0, 0, 0, 1.0]), np.zeros(3), 0.1, 0.2, 3.0, np.zeros(3))
    out = AlignmentOutput(
        t=7.25, state=AlignmentState.ALIGNING, phi_enu=np.array([1e-3, -2e-3, 3e-3]),
        gyro_bias_flu=np.array([1e-5, 2e-5, 3e-5]), accel_bias_flu=np.array([1e-3, 2e-3, 0.0]),
        phi_std=np.ones(3), gyro_bias_std_flu=np.ones(3), accel_bias_std_flu=np.ones(3),
        xi=1.89, innovation=np.zeros(5), nav=nav)
    msgs = C.alignment_msgs(out, "slave_imu")
    assert msgs.misalignment.header.frame_id == "enu"
    assert msgs.gyro_bias.header.frame_id == msgs.accel_bias.header.frame_id == "slave_imu"
    assert msgs.misalignment.header.stamp == Time(sec=7, nanosec=250_000_000)
    v = msgs.misalignment.vector
    assert (v.x, v.y, v.z) == (1e-3, -2e-3, 3e-3)
    g = msgs.gyro_bias.vector
    assert (g.x, g.y, g.z) == (1e-5, 2e-5, 3e-5)
    assert msgs.accel_bias.vector.z == 0.0 and msgs.xi.data == 1.89


# ---------------------------------------------------------------------------- validation
@pytest.mark.parametrize("edit, category, field", [
    (lambda m: setattr(m.angular_velocity, "y", math.nan), "not finite", "angular_velocity"),
    (lambda m: setattr(m.linear_acceleration, "z", math.inf), "not finite",
     "linear_acceleration"),
    (lambda m: m.angular_velocity_covariance.__setitem__(0, -1.0), "not provided",
     "angular_velocity"),
    (lambda m: m.linear_acceleration_covariance.__setitem__(0, -1.0), "not provided",
     "linear_acceleration"),
    (lambda m: setattr(m.header.stamp, "nanosec", 1_500_000_000), "bad stamp", "nanosec"),
    (lambda m: setattr(m.header.stamp, "sec", -3), "bad stamp", "negative"),
])
def test_bad_imu_gives_a_categorised_reason_naming_the_field(edit, category, field):
    m = _imu_msg()
    assert C.check_imu(m) == ""
    edit(m)
    reason = C.check_imu(m)
    assert reason.startswith(category + ": ") and field in reason


def test_malformed_duck_typed_imu_gives_reasons_instead_of_raising():
    m = _imu_msg()
    vec = SimpleNamespace(x=None, y=0.0, z=0.0)
    bad = SimpleNamespace(header=m.header, angular_velocity=vec,
                          linear_acceleration=m.linear_acceleration,
                          angular_velocity_covariance=[0.0] * 9,
                          linear_acceleration_covariance=[0.0] * 9)
    assert C.check_imu(bad).startswith("not finite: angular_velocity")
    short = SimpleNamespace(**{**vars(bad), "angular_velocity": m.angular_velocity,
                               "linear_acceleration_covariance": [0.0] * 4})
    assert C.check_imu(short).startswith("bad size: linear_acceleration_covariance")


@pytest.mark.parametrize("q, v, category", [
    ((0.0, 0.0, 0.0, 0.0), (1.0, 0.0, 0.0), "bad quaternion"),
    ((0.0, 0.0, 0.0, 0.5), (1.0, 0.0, 0.0), "bad quaternion"),
    ((0.0, math.nan, 0.0, 1.0), (1.0, 0.0, 0.0), "not finite"),
    ((0.0, 0.0, 0.0, 1.0), (1.0, math.inf, 0.0), "not finite"),
])
def test_bad_master_odometry_refused_with_reason(q, v, category):
    reason = C.check_odometry(_odometry(q, v))
    assert reason.startswith(category + ": ")


def test_slightly_unnormalised_master_quaternion_accepted_and_normalised():
    q = np.array([0.1, 0.2, 0.3, 0.9])
    q_in = q / np.linalg.norm(q) * 1.005
    assert C.check_odometry(_odometry(q_in, (0, 0, 0))) == ""
    m = C.master_nav_from_msgs(_odometry(q_in, (0, 0, 0)), _fix())
    assert np.linalg.norm(m.q_flu_enu) == pytest.approx(1.0, abs=1e-15)


@pytest.mark.parametrize("kwargs, status, category", [
    ({}, NavSatStatus.STATUS_NO_FIX, "no fix"),
    ({"lat_deg": 95.0}, NavSatStatus.STATUS_FIX, "out of range"),
    ({"lon_deg": -181.0}, NavSatStatus.STATUS_FIX, "out of range"),
    ({"alt": math.nan}, NavSatStatus.STATUS_FIX, "not provided"),
    ({"lat_deg": math.inf}, NavSatStatus.STATUS_FIX, "not finite"),
])
def test_bad_fix_refused_with_reason(kwargs, status, category):
    f = _fix(**kwargs)
    f.status.status = status
    assert C.check_nav_sat_fix(f).startswith(category + ": ")


def test_odometry_and_fix_pair_only_at_the_same_stamp():
    odom = _odometry((0, 0, 0, 1.0), (0, 0, 0))
    assert C.check_same_stamp(odom, _fix()) == ""
    assert C.check_same_stamp(odom, _fix(stamp=Time(sec=100, nanosec=5_000_001))).startswith(
        "bad stamp: ")
