"""The message intake (checks, frames, time order, NED/FRD, odometry/fix pairing) and the
output messages, without a node: the one path the live node and the bag command share."""
import math
from types import SimpleNamespace

import numpy as np
import pytest
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticStatus
from nav_msgs.msg import Odometry
from sensor_msgs.msg import Imu, NavSatFix, NavSatStatus

from transfer_alignment.align.aligner import Aligner
from transfer_alignment.align.types import (AlignmentOutput, AlignmentState, ImuSample,
                                            MasterNavSample, NavSolution)
from transfer_alignment.nav import attitude as att
from transfer_alignment.nav import earth
from transfer_alignment.ros import convert as C
from transfer_alignment.ros.intake import (MASTER_FIX, MASTER_IMU, MASTER_ODOMETRY, SLAVE_IMU,
                                           MessageIntake)
from transfer_alignment.ros.outputs import OUTPUT_TOPICS, OutputBuilder

LAT, LON, H = math.radians(32.0), math.radians(119.0), 100.0
G = 9.8


class RecordingAligner:
    """Stands in for the Aligner: records what reaches it, refuses what it is told to."""

    def __init__(self, refuse_master=False):
        self.counters, self.last_rejection = {}, ""
        self.slave, self.master, self.master_imu = [], [], []
        self.refuse_master = refuse_master

    def add_slave_imu(self, s):
        self.slave.append(s)
        return []

    def add_master_nav(self, m):
        if self.refuse_master:
            self.counters["master_nav_rejected"] = self.counters.get("master_nav_rejected", 0) + 1
            self.last_rejection = "master_nav: out of order"
            return []
        self.master.append(m)
        return []

    def add_master_imu(self, s):
        self.master_imu.append(s)

    def reset(self):
        pass


def _t(ns):
    return Time(sec=ns // 10**9, nanosec=ns % 10**9)


def imu(ns, gyro=(0.01, 0.02, 0.03), accel=(0.1, 0.2, G), frame="slave_imu"):
    m = Imu()
    m.header.stamp, m.header.frame_id = _t(ns), frame
    m.angular_velocity.x, m.angular_velocity.y, m.angular_velocity.z = gyro
    m.linear_acceleration.x, m.linear_acceleration.y, m.linear_acceleration.z = accel
    m.orientation_covariance[0] = -1.0
    return m


def odom(ns, q=(0.0, 0.0, 0.0, 1.0), v_body=(50.0, 0.0, 0.0), frame="enu",
         child="master_body"):
    m = Odometry()
    m.header.stamp, m.header.frame_id, m.child_frame_id = _t(ns), frame, child
    o = m.pose.pose.orientation
    o.x, o.y, o.z, o.w = q
    m.twist.twist.linear.x, m.twist.twist.linear.y, m.twist.twist.linear.z = v_body
    return m


def fix(ns, lat_deg=32.0, frame="master_body"):
    f = NavSatFix()
    f.header.stamp, f.header.frame_id = _t(ns), frame
    f.status.status = NavSatStatus.STATUS_FIX
    f.latitude, f.longitude, f.altitude = lat_deg, 119.0, H
    return f


S = 10**9  # ns per s


def test_slave_imu_in_frd_reaches_the_aligner_in_flu():
    rec = RecordingAligner()
    intake = MessageIntake(rec, {"slave_frd": True})
    # FRD at rest, level: specific force points up, i.e. along -z of FRD; a left turn is -z.
    intake.on_slave_imu(imu(5 * S, gyro=(0.0, 0.0, -0.1), accel=(0.0, 0.0, -G)))
    (s,) = rec.slave
    assert s.t == 5.0
    np.testing.assert_allclose(s.accel_flu, [0.0, 0.0, G])
    np.testing.assert_allclose(s.gyro_flu, [0.0, 0.0, 0.1])
    assert intake.counters[SLAVE_IMU].received == 1


def test_ned_master_odometry_becomes_enu_attitude_and_velocity():
    rec = RecordingAligner()
    intake = MessageIntake(rec, {"master_ned": True})
    # FRD body -> NED identity: nose north, right wing east, belly down; 50 m/s forward.
    intake.on_master_odometry(odom(S, q=(0.0, 0.0, 0.0, 1.0), v_body=(50.0, 0.0, 0.0)))
    intake.on_master_fix(fix(S))
    (m,) = rec.master
    np.testing.assert_allclose(m.v_enu, [0.0, 50.0, 0.0], atol=1e-12)
    C_flu_enu = att.dcm_from_quat(m.q_flu_enu)
    # FLU x (nose) -> north, FLU y (left wing) -> west, FLU z -> up.
    np.testing.assert_allclose(C_flu_enu, [[0, -1, 0], [1, 0, 0], [0, 0, 1]], atol=1e-12)


@pytest.mark.parametrize("fix_first", [True, False])
def test_odometry_and_fix_pair_by_exact_stamp_in_either_order(fix_first):
    rec = RecordingAligner()
    intake = MessageIntake(rec)
    for k in range(3):
        ns = 10 * S + k * 20_000_000
        msgs = [fix(ns, lat_deg=30.0 + k), odom(ns)]
        for msg in (msgs if fix_first else msgs[::-1]):
            (intake.on_master_fix if isinstance(msg, NavSatFix) else intake.on_master_odometry)(msg)
    assert [m.t for m in rec.master] == pytest.approx([10.0, 10.02, 10.04])
    assert [math.degrees(m.lat) for m in rec.master] == pytest.approx([30.0, 31.0, 32.0])
    assert intake.unmatched == {MASTER_ODOMETRY: 0, MASTER_FIX: 0}
    assert intake.origin == pytest.approx((math.radians(30.0), LON, H))


def test_a_fix_whose_odometry_never_comes_is_counted_unmatched_not_used():
    rec = RecordingAligner()
    intake = MessageIntake(rec)
    intake.on_master_fix(fix(S))                # its odometry is lost
    intake.on_master_odometry(odom(2 * S))
    intake.on_master_fix(fix(2 * S))
    assert [m.t for m in rec.master] == [2.0]
    assert intake.unmatched[MASTER_FIX] == 1
    assert intake.values(2.0)[f"{MASTER_FIX} unmatched"] == 1


def test_pairing_buffer_is_bounded():
    from transfer_alignment.ros.intake import PAIR_BUFFER

    rec = RecordingAligner()
    intake = MessageIntake(rec)
    for k in range(PAIR_BUFFER + 5):
        intake.on_master_odometry(odom(S + k * 10_000_000))
    assert intake.unmatched[MASTER_ODOMETRY] == 5 and rec.master == []


#: (topic, a message with a foreign frame id in ``field``, field, the parameter naming it).
FOREIGN_FRAMES = [
    (SLAVE_IMU, lambda ns: imu(ns, frame="imu_link"), "frame_id", "slave_frame"),
    (MASTER_ODOMETRY, lambda ns: odom(ns, frame="map"), "frame_id", "world_frame"),
    (MASTER_ODOMETRY, lambda ns: odom(ns, child="base_link"), "child_frame_id", "master_frame"),
    (MASTER_FIX, lambda ns: fix(ns, frame="gps"), "frame_id", "master_frame"),
    (MASTER_IMU, lambda ns: imu(ns, frame="ins_link"), "frame_id", "master_frame"),
]


def _handler(intake, topic):
    return {SLAVE_IMU: intake.on_slave_imu, MASTER_ODOMETRY: intake.on_master_odometry,
            MASTER_FIX: intake.on_master_fix, MASTER_IMU: intake.on_master_imu}[topic]


def _reached(rec, topic):
    """Messages of ``topic`` that reached the aligner; None for odometry and fix (they wait
    for their partner)."""
    return {SLAVE_IMU: len(rec.slave), MASTER_IMU: len(rec.master_imu)}.get(topic)


@pytest.mark.parametrize("topic, make, field, name", FOREIGN_FRAMES)
def test_strict_refuses_an_unexpected_frame_and_names_the_parameter(topic, make, field, name):
    rec = RecordingAligner()
    intake = MessageIntake(rec, {"frame_id_check": "strict"})
    _handler(intake, topic)(make(S))
    counters = intake.counters[topic]
    assert counters.rejected == {"bad frame": 1}
    text = counters.last_rejection
    assert field in text and "expected" in text and name in text and "first_seen" in text
    assert rec.slave == [] and rec.master == [] and rec.master_imu == []


@pytest.mark.parametrize("topic, make, field, name", FOREIGN_FRAMES)
def test_first_seen_learns_any_frame_and_refuses_a_later_change(topic, make, field, name):
    rec = RecordingAligner()
    intake = MessageIntake(rec)     # the default: first_seen
    handler = _handler(intake, topic)
    handler(make(S))
    handler(make(S + 10_000_000))
    assert intake.counters[topic].rejected == {}
    assert _reached(rec, topic) in (None, 2)
    # The contract's default name is now a change: refused, with the parameter to change it.
    default = {SLAVE_IMU: imu, MASTER_IMU: lambda ns: imu(ns, frame="master_body"),
               MASTER_ODOMETRY: odom, MASTER_FIX: fix}[topic]
    handler(default(S + 20_000_000))
    counters = intake.counters[topic]
    assert counters.rejected == {"bad frame": 1}
    text = counters.last_rejection
    assert field in text and "changed" in text and "frame_id_check:=strict" in text
    assert f"{name}:=''" in text
    assert _reached(rec, topic) in (None, 2)


def test_first_seen_pairs_a_foreign_master_and_reset_forgets_its_frames():
    rec = RecordingAligner()
    intake = MessageIntake(rec)
    for k in range(3):
        intake.on_master_odometry(odom(S + k * 20_000_000, frame="map", child="base_link"))
        intake.on_master_fix(fix(S + k * 20_000_000, frame="gps"))
    assert len(rec.master) == 3 and intake.counters[MASTER_ODOMETRY].rejected == {}
    intake.reset()
    intake.on_master_odometry(odom(S + 100_000_000))
    intake.on_master_fix(fix(S + 100_000_000))
    assert len(rec.master) == 4 and intake.counters[MASTER_FIX].rejected == {}


def test_strict_with_an_empty_expected_frame_accepts_any():
    rec = RecordingAligner()
    intake = MessageIntake(rec, {"frame_id_check": "strict", "slave_frame": ""})
    intake.on_slave_imu(imu(S, frame="imu_link"))
    intake.on_slave_imu(imu(S + 5_000_000, frame="other"))
    assert len(rec.slave) == 2


def test_frame_id_check_refuses_an_unknown_mode():
    with pytest.raises(ValueError, match="frame_id_check"):
        MessageIntake(RecordingAligner(), {"frame_id_check": "learn"})


def test_time_order_is_the_aligners_and_its_refusals_are_counted_per_topic():
    intake = MessageIntake(Aligner())
    for ns in (3 * S, 2_900_000_000, 3 * S, 3_100_000_000):   # out of order, duplicate
        intake.on_slave_imu(imu(ns))
    counters = intake.counters[SLAVE_IMU]
    assert counters.rejected == {"refused by the aligner": 2} and counters.received == 4
    assert intake.aligner.counters["slave_imu_received"] == 2


def test_pairing_restarts_with_a_new_time_base():
    rec = RecordingAligner()
    intake = MessageIntake(rec)
    intake.on_master_odometry(odom(10 * S))      # its fix never comes: the bag loops
    intake.on_master_fix(fix(5 * S))
    intake.on_master_odometry(odom(5 * S))
    assert [m.t for m in rec.master] == [5.0]
    assert intake.unmatched == {MASTER_ODOMETRY: 1, MASTER_FIX: 0}


def test_bad_messages_counted_by_category_and_aligner_refusals_counted_too():
    rec = RecordingAligner(refuse_master=True)
    intake = MessageIntake(rec)
    intake.on_slave_imu(imu(S, gyro=(math.nan, 0.0, 0.0)))
    intake.on_master_odometry(odom(S, q=(0.0, 0.0, 0.0, 0.0)))
    intake.on_master_odometry(odom(2 * S))
    intake.on_master_fix(fix(2 * S))
    assert intake.counters[SLAVE_IMU].rejected == {"not finite": 1}
    assert intake.counters[MASTER_ODOMETRY].rejected == {"bad quaternion": 1,
                                                         "refused by the aligner": 1}
    assert intake.origin is None


def test_duck_typed_messages_convert_like_rclpy_ones():
    def ns_msg(m):
        """A plain-attribute copy (as rosbags deserialises) of an rclpy message."""
        if hasattr(m, "get_fields_and_field_types"):
            return SimpleNamespace(**{f: ns_msg(getattr(m, f))
                                      for f in m.get_fields_and_field_types()})
        return m

    a, b = RecordingAligner(), RecordingAligner()
    for rec, wrap in ((a, lambda m: m), (b, ns_msg)):
        intake = MessageIntake(rec)
        intake.on_slave_imu(wrap(imu(S)))
        intake.on_master_odometry(wrap(odom(S)))
        intake.on_master_fix(wrap(fix(S)))
    np.testing.assert_array_equal(a.slave[0].accel_flu, b.slave[0].accel_flu)
    np.testing.assert_array_equal(a.master[0].v_enu, b.master[0].v_enu)


# ---------------------------------------------------------------------------- whole path
def _stationary_messages(duration_s=20.0):
    """Slave IMU at rest (true rates + biases, 200 Hz) and the master's exact solution (50 Hz)
    as messages; the same data as aligner samples."""
    C_flu = att.dcm_flu_from_rfu(att.dcm_from_euler(0.02, -0.01, math.radians(30.0)))
    q = att.quat_from_dcm(C_flu)
    bias = np.array([1.0, -0.7, 0.4]) * math.radians(1.0) / 3600.0
    gyro = C_flu.T @ earth.earth_rate_enu(LAT) + bias
    accel = C_flu.T @ np.array([0.0, 0.0, earth.gravity(LAT, H)])
    msgs, samples = [], []
    for k in range(int(duration_s * 200)):
        ns = 100 * S + k * 5_000_000
        t = C.stamp_to_s(_t(ns))
        if k % 4 == 0:
            msgs += [("fix", fix(ns, lat_deg=32.0)), ("odom", odom(ns, q=tuple(q),
                                                                 v_body=(0.0, 0.0, 0.0)))]
            samples.append(("master_nav", MasterNavSample(t, q, np.zeros(3), LAT, LON, H)))
        msgs.append(("imu", imu(ns, gyro=tuple(gyro), accel=tuple(accel))))
        samples.append(("slave_imu", ImuSample(t, gyro, accel)))
    return msgs, samples


def test_messages_through_the_intake_give_the_aligners_own_estimates():
    msgs, samples = _stationary_messages()
    intake = MessageIntake(Aligner({"filter": "kf"}))
    handler = {"imu": intake.on_slave_imu, "odom": intake.on_master_odometry,
               "fix": intake.on_master_fix}
    live = [o for kind, m in msgs for o in handler[kind](m)] + intake.flush()
    offline = Aligner({"filter": "kf"}).run(samples)
    assert len(live) == len(offline) > 100
    for a, b in zip(live, offline):
        assert a.t == b.t and a.state == b.state
        np.testing.assert_allclose(a.phi_enu, b.phi_enu, rtol=0, atol=1e-15)
        np.testing.assert_allclose(a.gyro_bias_flu, b.gyro_bias_flu, rtol=0, atol=1e-18)


# ---------------------------------------------------------------------------- outputs
def _output():
    arcmin, deg_h = math.radians(1 / 60), math.radians(1) / 3600
    nav = NavSolution(7.25, att.quat_from_dcm(att.dcm_from_euler(0.0, 0.0, 0.5)),
                      np.array([30.0, 40.0, 0.0]), LAT, LON, H, np.array([0.0, 0.0, 0.01]))
    return AlignmentOutput(
        t=7.25, state=AlignmentState.ALIGNED, phi_enu=np.array([1.0, -2.0, 3.0]) * arcmin,
        gyro_bias_flu=np.array([0.5, -0.25, 1.0]) * deg_h,
        accel_bias_flu=np.array([1e-3, -2e-3, 0.0]), phi_std=np.array([0.2, 0.3, 2.0]) * arcmin,
        gyro_bias_std_flu=np.full(3, 0.1 * deg_h), accel_bias_std_flu=np.array([1e-5, 1e-5, 0]),
        xi=2.5, innovation=np.zeros(5), nav=nav)


def test_every_output_message_carries_the_output_with_the_configured_frames():
    out = _output()
    b = OutputBuilder({"world_frame": "map", "slave_frame": "pod_imu"}, "alignment: alignment",
                      "pod", "achinf")
    msgs = b.build(out, origin=(LAT, LON, H), values={"slave/imu received": 3})
    assert set(msgs._fields) == set(OUTPUT_TOPICS)
    for name, (_, kind) in OUTPUT_TOPICS.items():
        assert isinstance(getattr(msgs, name), kind)
    assert msgs.misalignment.header.frame_id == "enu"
    v = msgs.misalignment.vector
    np.testing.assert_allclose([v.x, v.y, v.z], out.phi_enu)
    assert msgs.gyro_bias.header.frame_id == msgs.accel_bias.header.frame_id == "pod_imu"
    g = msgs.gyro_bias.vector
    np.testing.assert_allclose([g.x, g.y, g.z], out.gyro_bias_flu)
    assert msgs.xi.data == 2.5
    assert C.stamp_to_s(msgs.misalignment.header.stamp) == pytest.approx(7.25, abs=1e-9)
    assert msgs.status.message == "ALIGNED" and msgs.status.level == DiagnosticStatus.OK
    assert {kv.key: kv.value for kv in msgs.status.values}["slave/imu received"] == "3"
    o = msgs.slave_odometry
    assert (o.header.frame_id, o.child_frame_id) == ("map", "pod_imu")
    # At the origin itself the local position is zero; the twist is the body-frame velocity.
    np.testing.assert_allclose([o.pose.pose.position.x, o.pose.pose.position.y], 0.0, atol=1e-6)
    speed = math.hypot(o.twist.twist.linear.x, o.twist.twist.linear.y)
    assert speed == pytest.approx(50.0)
    cov = np.asarray(o.pose.covariance).reshape(6, 6)
    np.testing.assert_allclose(np.diag(cov)[3:], out.phi_std ** 2)
    assert msgs.slave_fix.header.frame_id == "pod_imu"
    assert msgs.slave_fix.latitude == pytest.approx(32.0)


@pytest.mark.parametrize("frd", [False, True])
def test_imu_fields_with_shared_or_changed_covariances_hand_over_what_imu_from_fields_gives(frd):
    """The intake converts a covariance tuple once and reuses it while the messages share it
    (a bulk decoder's); a new tuple, a changed value or a list (mutable) is converted anew."""
    from transfer_alignment.ros.imu_fields import ImuFields

    rec = RecordingAligner()
    intake = MessageIntake(rec, {"slave_frd": frd, "master_ned": frd})
    shared = tuple(float(v) for v in np.diag([1e-6, 2e-6, 3e-6]).ravel())
    other = tuple(float(v) for v in np.diag([4e-6, 5e-6, 6e-6]).ravel())
    acc = tuple(float(v) for v in np.diag([1e-3, 2e-3, 3e-3]).ravel())
    covs = [(shared, acc), (shared, acc), (other, acc), (list(other), acc), (shared, other),
            (tuple(shared), acc), ((0.0,) * 9, acc), (shared, acc)]
    fields = [ImuFields("slave_imu", 10**9 * (k + 1), float(k + 1), (0.1 * k, 0.2, 0.3),
                        (0.4, 0.5 * k, 9.8), g, a) for k, (g, a) in enumerate(covs)]
    for f in fields:
        intake.on_slave_imu_fields(f)
        intake.on_master_imu_fields(f._replace(frame_id="master_body"))
    for got in (rec.slave, rec.master_imu):
        assert len(got) == len(fields)
        for s, f in zip(got, fields):
            want = C.imu_from_fields(f, frd)
            assert type(s) is ImuSample and s.t == want.t
            assert s.gyro_flu == want.gyro_flu and s.accel_flu == want.accel_flu
            for a, b in ((s.gyro_cov, want.gyro_cov), (s.accel_cov, want.accel_cov)):
                assert (a is None) == (b is None)
                if a is not None:
                    np.testing.assert_array_equal(a, b)
    assert rec.slave[6].gyro_cov is None and rec.slave[7].gyro_cov is not None
