"""The alignment node's wire path (ros/wire.py) against rclpy: inputs decoded from little- and
big-endian CDR give rclpy's field values; outputs published as bytes arrive as the very message
rclpy would have sent."""
import time

import numpy as np
from geometry_msgs.msg import Vector3Stamped
from rclpy.executors import SingleThreadedExecutor
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import Imu

from transfer_alignment.bag import cdr, io
from transfer_alignment.ros import convert as C
from transfer_alignment.ros import qos as Q
from transfer_alignment.ros import wire


def _imu() -> Imu:
    m = Imu()
    m.header.stamp.sec, m.header.stamp.nanosec, m.header.frame_id = 5, 7, "slave_imu"
    m.angular_velocity.x, m.angular_velocity.y, m.angular_velocity.z = 0.1, -0.2, 0.3
    m.linear_acceleration.z = 9.8
    m.angular_velocity_covariance = np.arange(9.0)
    return m


def _imu_fields(m) -> tuple:
    w, a = m.angular_velocity, m.linear_acceleration
    return (m.header.stamp.sec, m.header.stamp.nanosec, m.header.frame_id, w.x, w.y, w.z,
            a.x, a.y, a.z, tuple(float(c) for c in m.angular_velocity_covariance))


def test_inputs_decode_as_rclpy_deserialises_them_in_either_byte_order():
    msg = _imu()
    little = serialize_message(msg)
    ts = io.typestore()           # rclpy writes little endian only: rosbags makes big endian
    big = bytes(ts.serialize_cdr(ts.deserialize_cdr(little, "sensor_msgs/msg/Imu"),
                                 "sensor_msgs/msg/Imu", little_endian=False))
    assert (little[:2], big[:2]) == (b"\x00\x01", b"\x00\x00")
    decode = wire.decoder(Imu)
    fast, slow = decode(little), decode(big)
    assert isinstance(fast, cdr.Imu) and isinstance(slow, Imu)
    assert _imu_fields(fast) == _imu_fields(slow) == _imu_fields(msg)
    assert _imu_fields(deserialize_message(little, Imu)) == _imu_fields(msg)


def test_a_wire_publisher_sends_what_a_subscriber_receives_as_that_message(make_node):
    pub_node, sub_node = make_node("wire_pub"), make_node("wire_sub")
    got = []
    sub_node.create_subscription(Vector3Stamped, "wire_test/v", got.append, Q.output_qos())
    pub = wire.WirePublisher(pub_node, Vector3Stamped, "wire_test/v", Q.output_qos())
    ex = SingleThreadedExecutor(context=pub_node.context)
    ex.add_node(pub_node)
    ex.add_node(sub_node)
    stamp, v = (12, 345_678_901), (0.25, -1.5e-7, 3.0)
    try:
        end = time.monotonic() + 10.0
        while pub.publisher.get_subscription_count() < 1 and time.monotonic() < end:
            ex.spin_once(timeout_sec=0.05)
        for types in (C.ROS_TYPES, wire.CDR_TYPES):    # rclpy's message, bag/cdr.py's object
            pub.publish(C.vector3_stamped(types.Vector3Stamped, stamp, "slave_imu", v))
        while len(got) < 2 and time.monotonic() < end:
            ex.spin_once(timeout_sec=0.05)
    finally:
        ex.shutdown()
    expected = C.vector3_stamped(Vector3Stamped, stamp, "slave_imu", v)
    assert len(got) == 2 and got[0] == got[1] == expected
