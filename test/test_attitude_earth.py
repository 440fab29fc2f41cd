"""Attitude conventions and the WGS-84 model against independent constructions."""
import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from transfer_alignment.nav import attitude as att
from transfer_alignment.nav import earth

RNG = np.random.default_rng(7)


def test_dcm_from_euler_is_yaw_then_pitch_then_roll_about_z_x_y():
    for _ in range(50):
        pitch, roll, yaw = RNG.uniform(-1.4, 1.4), RNG.uniform(-3, 3), RNG.uniform(-3, 3)
        ref = Rotation.from_euler("ZXY", [yaw, pitch, roll]).as_matrix()
        np.testing.assert_allclose(att.dcm_from_euler(pitch, roll, yaw), ref, atol=1e-12)
        np.testing.assert_allclose(att.euler_from_dcm(ref), [pitch, roll, yaw], atol=1e-12)


def test_heading_is_clockwise_from_north():
    # Nose (RFU y axis) pointing east: yaw = -90 deg, heading 90 deg.
    C = att.dcm_from_euler(0.0, 0.0, -math.pi / 2)
    np.testing.assert_allclose(C @ [0.0, 1.0, 0.0], [1.0, 0.0, 0.0], atol=1e-12)
    assert math.degrees(att.heading_from_yaw(-math.pi / 2)) == pytest.approx(90.0)


def test_flu_and_rfu_label_the_same_physical_axes():
    v = RNG.normal(size=3)
    np.testing.assert_allclose(att.flu_to_rfu(v), att.P_RFU_FLU @ v)
    np.testing.assert_allclose(att.rfu_to_flu(att.flu_to_rfu(v)), v)
    C_flu = Rotation.random(random_state=3).as_matrix()
    C_rfu = att.dcm_rfu_from_flu(C_flu)
    # The same physical vector maps to the same nav vector in both labellings.
    np.testing.assert_allclose(C_rfu @ att.flu_to_rfu(v), C_flu @ v, atol=1e-12)
    np.testing.assert_allclose(att.dcm_flu_from_rfu(C_rfu), C_flu, atol=1e-12)


def test_misalignment_matches_small_angle_definition_and_correction_inverts_it():
    C = Rotation.random(random_state=5).as_matrix()
    phi = np.array([2e-4, -3e-4, 5e-4])
    C_computed = (np.eye(3) - att.skew(phi)) @ C
    np.testing.assert_allclose(att.misalignment(C_computed, C), phi, rtol=1e-3)
    big = np.array([0.3, -0.2, 0.5])
    C_big = att.dcm_from_rotvec(-big) @ C
    np.testing.assert_allclose(att.correct_dcm(C_big, att.misalignment(C_big, C)), C, atol=1e-12)


@pytest.mark.parametrize("angle", [0.0, 1e-12, 1e-6, 0.5, 3.0, math.pi - 1e-4])
def test_rotvec_log_map_inverts_rodrigues(angle):
    axis = RNG.normal(size=3)
    rv = axis / np.linalg.norm(axis) * angle
    C = att.dcm_from_rotvec(rv)
    np.testing.assert_allclose(C, Rotation.from_rotvec(rv).as_matrix(), atol=1e-12)
    np.testing.assert_allclose(att.rotvec_from_dcm(C), rv, atol=1e-9)


def test_quaternion_round_trip_scalar_last():
    C = Rotation.random(random_state=9).as_matrix()
    q = att.quat_from_dcm(C)
    assert q[3] >= 0 and q.shape == (4,)
    np.testing.assert_allclose(att.dcm_from_quat(q), C, atol=1e-12)


def test_wrap_angle_to_half_open_interval():
    assert att.wrap_angle(math.pi) == pytest.approx(math.pi)
    assert att.wrap_angle(-math.pi) == pytest.approx(math.pi)
    np.testing.assert_allclose(att.wrap_angle(np.array([3 * math.pi / 2, -0.1])),
                               [-math.pi / 2, -0.1])


def test_radii_and_gravity_at_equator_and_pole():
    r_m, r_n = earth.radii(0.0)
    assert r_n == pytest.approx(earth.A)
    assert r_m == pytest.approx(earth.A * (1 - earth.E2))
    b = earth.A * (1 - earth.FLATTENING)
    # At the pole both radii equal a^2 / b.
    r_m, r_n = earth.radii(math.pi / 2)
    assert r_m == pytest.approx(earth.A ** 2 / b) and r_n == pytest.approx(earth.A ** 2 / b)
    assert earth.gravity(0.0, 0.0) == pytest.approx(9.7803253359)
    assert earth.gravity(math.pi / 2, 0.0) == pytest.approx(9.8321849378, abs=1e-8)
    # Free-air gradient about 3.086e-6 s^-2.
    assert earth.gravity(0.5, 0.0) - earth.gravity(0.5, 1000.0) == pytest.approx(3.08e-3, rel=2e-2)


def test_transport_rate_matches_position_rate_of_a_moving_point():
    lat, h, v = math.radians(32.0), 500.0, np.array([40.0, -30.0, 0.0])
    w = earth.transport_rate_enu(lat, h, v)
    r_m, r_n = earth.radii(lat)
    lat_dot, lon_dot = v[1] / (r_m + h), v[0] / ((r_n + h) * math.cos(lat))
    # omega_en = [-lat_dot, lon_dot cos L, lon_dot sin L].
    np.testing.assert_allclose(w, [-lat_dot, lon_dot * math.cos(lat), lon_dot * math.sin(lat)])


def test_local_enu_of_a_small_offset():
    lat0, lon0 = math.radians(32.0), math.radians(119.0)
    r_m, r_n = earth.radii(lat0)
    p = earth.local_enu(lat0 + 100.0 / r_m, lon0 + 50.0 / (r_n * math.cos(lat0)), 10.0,
                        (lat0, lon0, 0.0))
    np.testing.assert_allclose(p, [50.0, 100.0, 10.0], atol=2e-3)


def test_quaternion_dcm_conversions_match_scipy_in_every_branch():
    rots = list(Rotation.random(200, random_state=11))
    # Rotations of about pi about each axis exercise every branch of Shepperd's method.
    rots += [Rotation.from_rotvec(np.eye(3)[k] * (math.pi - 1e-3)) for k in range(3)]
    for r in rots:
        q = r.as_quat()
        np.testing.assert_allclose(att.dcm_from_quat(q), r.as_matrix(), atol=1e-12)
        got = att.quat_from_dcm(r.as_matrix())
        assert min(np.abs(got - q).max(), np.abs(got + q).max()) < 1e-12
    with pytest.raises(ValueError):
        att.dcm_from_quat([0.0, 0.0, 0.0, 0.0])


def test_dcm_from_zyx_is_scipys_intrinsic_zyx_to_the_bit():
    # The mounting's rotation (align/reference.py) was scipy's; the results must not move.
    for k in range(3000):
        scale = (math.pi, 1e-2, 1e-6)[k % 3]     # any attitude, mountings, nearly zero
        yaw, pitch, roll = RNG.uniform(-1.0, 1.0, 3) * scale
        ref = Rotation.from_euler("ZYX", [yaw, pitch, roll]).as_matrix()
        got = att.dcm_from_zyx(yaw, pitch, roll)
        assert np.array_equal(got, ref), (yaw, pitch, roll, np.abs(got - ref).max())
    np.testing.assert_array_equal(att.dcm_from_zyx(0.0, 0.0, 0.0), np.eye(3))
