"""The bridges' source layer: a vendor driver's NED/FRD topics re-published in ENU/FLU (checked
against an independent aerospace-convention construction), stamps offset, missing covariances
filled, the slave sensor rotated into the body; the sim source's messages carry the flight."""
import math
import time

import numpy as np
import pytest
from builtin_interfaces.msg import Time
from nav_msgs.msg import Odometry
from sensor_msgs.msg import Imu, NavSatFix

from test_ros_convert import C_flu_enu, C_frd_ned
from transfer_alignment.nav import attitude as att
from transfer_alignment.ros import convert as C
from transfer_alignment.ros.node_params import FRAME_PARAMETERS
from transfer_alignment.ros.sources import (MASTER, SLAVE, SimSource, TopicSource,
                                            bridge_parameters)

DEG = math.pi / 180.0


def _topic_source(role, **params):
    values = {p.name: p.default for p in bridge_parameters(role)}
    values.update(params)
    return TopicSource(role, values)


def _ned_odometry(heading, pitch, roll, v_frd, pos_ned, pose_var=None):
    m = Odometry()
    m.header.stamp = Time(sec=50, nanosec=900_000_000)
    m.header.frame_id, m.child_frame_id = "ned_map", "ins_frd"
    q = att.quat_from_dcm(C_frd_ned(heading, pitch, roll))
    o = m.pose.pose.orientation
    o.x, o.y, o.z, o.w = (float(c) for c in q)
    p = m.pose.pose.position
    p.x, p.y, p.z = pos_ned
    t = m.twist.twist.linear
    t.x, t.y, t.z = v_frd
    if pose_var is not None:
        m.pose.covariance = np.diag(pose_var).reshape(-1)
    return m


def test_ned_frd_odometry_becomes_enu_flu_with_the_graphs_frames():
    heading, pitch, roll = 100 * DEG, 3 * DEG, -20 * DEG
    src = _topic_source(MASTER, ned=True)
    msg = src.convert_odometry(_ned_odometry(heading, pitch, roll, (50.0, 1.0, -2.0),
                                             (10.0, 20.0, -5.0),
                                             pose_var=[1, 4, 9, 0.1, 0.2, 0.3]))
    assert (msg.header.frame_id, msg.child_frame_id) == ("enu", "master_body")
    o = msg.pose.pose.orientation
    C_out = att.dcm_from_quat(np.array([o.x, o.y, o.z, o.w]))
    np.testing.assert_allclose(C_out, C_flu_enu(heading, pitch, roll), atol=1e-12)
    p = msg.pose.pose.position
    np.testing.assert_allclose([p.x, p.y, p.z], [20.0, 10.0, 5.0])
    t = msg.twist.twist.linear
    np.testing.assert_allclose([t.x, t.y, t.z], [50.0, -1.0, 2.0])
    # The velocity in the world: same physical vector either way (NED -> ENU by axis swap).
    v_ned = C_frd_ned(heading, pitch, roll) @ [50.0, 1.0, -2.0]
    np.testing.assert_allclose(C_out @ [t.x, t.y, t.z], [v_ned[1], v_ned[0], -v_ned[2]],
                               atol=1e-9)
    cov = np.diag(np.asarray(msg.pose.covariance).reshape(6, 6))
    np.testing.assert_allclose(cov, [4, 1, 9, 0.2, 0.1, 0.3])


def test_driver_stamps_shifted_by_the_time_offset_exactly():
    src = _topic_source(MASTER, time_offset_s=-0.125)
    msg = src.convert_odometry(_ned_odometry(0, 0, 0, (0, 0, 0), (0, 0, 0)))
    assert C.stamp_to_ns(msg.header.stamp) == 50_900_000_000 - 125_000_000
    fix = NavSatFix()
    fix.header.stamp = Time(sec=3, nanosec=0)
    assert C.stamp_to_ns(src.convert_fix(fix).header.stamp) == 2_875_000_000


def test_missing_covariances_filled_from_the_parameters_known_ones_kept():
    src = _topic_source(MASTER, position_std_m=2.0, velocity_std_m_s=0.1, attitude_std_deg=0.5,
                        gyro_std_rad_s=1e-3, accel_std_m_s2=0.02)
    odom = src.convert_odometry(_ned_odometry(0, 0, 0, (0, 0, 0), (0, 0, 0)))
    np.testing.assert_allclose(np.diag(np.asarray(odom.pose.covariance).reshape(6, 6)),
                               [4, 4, 4] + [(0.5 * DEG) ** 2] * 3)
    np.testing.assert_allclose(np.diag(np.asarray(odom.twist.covariance).reshape(6, 6)),
                               [0.01] * 3 + [1e-6] * 3)
    fix = src.convert_fix(NavSatFix())
    assert fix.position_covariance_type == NavSatFix.COVARIANCE_TYPE_DIAGONAL_KNOWN
    np.testing.assert_allclose(fix.position_covariance, np.diag([4.0] * 3).reshape(-1))
    imu = Imu()
    imu.linear_acceleration_covariance = np.diag([7.0] * 3).reshape(-1)
    imu = src.convert_imu(imu)
    np.testing.assert_allclose(imu.angular_velocity_covariance, np.diag([1e-6] * 3).reshape(-1))
    np.testing.assert_allclose(imu.linear_acceleration_covariance,
                               np.diag([7.0] * 3).reshape(-1))


def test_slave_frd_sensor_yawed_in_its_pod_reads_body_flu():
    # The sensor's x axis points to the body's left (yawed +90 deg), its axes FRD.
    src = _topic_source(SLAVE, frd=True, sensor_rpy_deg=[0.0, 0.0, 90.0])
    imu = Imu()
    imu.header.frame_id = "vendor_imu"
    # Body: level, accelerating forward at 1 m/s^2, turning left at 0.1 rad/s.  The sensor's
    # FLU axes are (left, back, up) of the body, its FRD axes (left, forward, down).
    imu.linear_acceleration.x, imu.linear_acceleration.y, imu.linear_acceleration.z = (
        0.0, 1.0, -9.8)
    imu.angular_velocity.x, imu.angular_velocity.y, imu.angular_velocity.z = (0.0, 0.0, -0.1)
    imu.angular_velocity_covariance = np.diag([1.0, 2.0, 3.0]).reshape(-1)
    out = src.convert_imu(imu)
    a, w = out.linear_acceleration, out.angular_velocity
    np.testing.assert_allclose([a.x, a.y, a.z], [1.0, 0.0, 9.8], atol=1e-12)
    np.testing.assert_allclose([w.x, w.y, w.z], [0.0, 0.0, 0.1], atol=1e-12)
    # Sensor x (variance 1) is the body's y axis; sensor y (2) the body's x.
    np.testing.assert_allclose(np.diag(np.asarray(out.angular_velocity_covariance).reshape(3, 3)),
                               [2.0, 1.0, 3.0], atol=1e-12)
    assert out.header.frame_id == "slave_imu"


def test_sim_master_messages_carry_the_flights_master_solution():
    src = SimSource.with_defaults(MASTER, scenario="short")
    m = src.flight.master
    msgs = {}
    for ns, key, msg in src.messages():
        msgs.setdefault(key, []).append((ns, msg))
        if len(msgs.get("fix", [])) > 10:
            break
    ns, odom = msgs["odometry"][10]
    _, fix = msgs["fix"][10]
    assert ns == C.stamp_to_ns(odom.header.stamp) == C.stamp_to_ns(fix.header.stamp)
    assert C.stamp_to_s(odom.header.stamp) == pytest.approx(1000.0 + m.stamp[10], abs=1e-9)
    nav = C.master_nav_from_msgs(odom, fix)
    np.testing.assert_allclose(nav.v_enu, m.v_enu[10], atol=1e-9)
    assert nav.lat == pytest.approx(m.lat[10], abs=1e-12)
    assert (odom.header.frame_id, odom.child_frame_id, fix.header.frame_id) == (
        "enu", "master_body", "master_body")
    assert [p.name for p in FRAME_PARAMETERS] == ["world_frame", "master_frame", "slave_frame"]


def test_bridge_refuses_following_and_publishing_the_clock_at_once():
    from transfer_alignment.align.params import ParameterError

    with pytest.raises(ParameterError, match="follow_clock"):
        SimSource.with_defaults(MASTER, publish_clock=True, follow_clock=True)


def test_topic_bridge_node_republishes_the_driver_in_enu(make_node, ros_context):
    from rclpy.executors import SingleThreadedExecutor

    from transfer_alignment.ros.master_bridge import MasterBridge

    bridge = MasterBridge(context=ros_context, cli_args=[
        "--ros-args", "-r", "__ns:=/sources_test", "-p", "source:=topic", "-p", "ned:=true"])
    peer = make_node("sources_test_peer", namespace="/sources_test")
    got = []
    pub = peer.create_publisher(Odometry, "driver/odometry", 10)
    peer.create_subscription(Odometry, "master/odometry", got.append, 10)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(bridge)
    executor.add_node(peer)
    try:
        end = time.monotonic() + 10.0
        while not got and time.monotonic() < end:
            if pub.get_subscription_count():
                pub.publish(_ned_odometry(0.0, 0.0, 0.0, (30.0, 0.0, 0.0), (1.0, 2.0, 3.0)))
            executor.spin_once(timeout_sec=0.05)
        assert got, "no master/odometry from the topic bridge"
        p = got[0].pose.pose.position
        assert (p.x, p.y, p.z) == (2.0, 1.0, -3.0) and got[0].child_frame_id == "master_body"
    finally:
        executor.shutdown()
        bridge.destroy_node()
