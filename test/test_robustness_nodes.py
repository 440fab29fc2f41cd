"""Robustness through the real alignment node (in this process, on the session's ROS domain):
each bad input is published over DDS to the node's subscriptions and its counter and reason
are read from what the node publishes on ``alignment/status``; time, clock, frame and filter
faults likewise; bad parameters are refused at start-up and live, naming the parameter.

The valid flight around the bad messages goes straight to the node's callbacks (fast); the
bad messages themselves go over DDS, except wrong array sizes, which a DDS type cannot carry:
those take the offline path (MessageIntake, as align-bag reads a foreign bag)."""
import copy
import math
import subprocess

import pytest

from test_ros_nodes import START_S, _feed, _spin_until, flight_messages, sim_source
from transfer_alignment.align.aligner import Aligner
from transfer_alignment.ros import convert as C
from transfer_alignment.ros.graph import node_command
from transfer_alignment.ros.intake import (MASTER_FIX, MASTER_IMU, MASTER_ODOMETRY, SLAVE_IMU,
                                           MessageIntake)
from transfer_alignment.ros.outputs import OUTPUT_TOPICS
from transfer_alignment.ros.sources import MASTER, ROLE_TOPICS, SLAVE, flight_geometry_params

NS = "/robust_test"
MESSAGES = flight_messages(8.0)
TYPES = {SLAVE_IMU: ROLE_TOPICS[SLAVE]["imu"][1], **{t: k for t, k in ROLE_TOPICS[MASTER].values()}}


def _upto(t_s: float, messages=MESSAGES):
    """The flight messages stamped up to START_S + t_s."""
    ns = (START_S + t_s) * 1e9
    return [(tp, m) for tp, m in messages if C.stamp_to_ns(m.header.stamp) <= ns]


def _between(t0_s: float, t1_s: float, messages=MESSAGES):
    lo, hi = (START_S + t0_s) * 1e9, (START_S + t1_s) * 1e9
    return [(tp, m) for tp, m in messages if lo < C.stamp_to_ns(m.header.stamp) <= hi]


def _pairs(status) -> list[tuple[str, str]]:
    """The key/values of a status (rclpy's message or the node's bag/cdr.py object)."""
    return [(kv.key, kv.value) for kv in status.values]


class Rig:
    """The node under test, its executor, DDS publishers of the four inputs and a listener of
    its status topic."""

    def __init__(self, node, executor, source, listener):
        from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

        self.node, self.executor = node, executor
        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                         reliability=ReliabilityPolicy.RELIABLE)
        self.pubs = {t: source.create_publisher(k, t, qos) for t, k in TYPES.items()}
        self.statuses = []
        topic, kind = OUTPUT_TOPICS["status"]
        listener.create_subscription(kind, topic, self.statuses.append, QoSProfile(
            history=HistoryPolicy.KEEP_LAST, depth=1000, reliability=ReliabilityPolicy.RELIABLE))
        assert self.spin(lambda: all(p.get_subscription_count() >= 1 for p in self.pubs.values())
                         and node.diagnostics._status_pub.get_subscription_count() >= 1)

    def spin(self, condition, timeout_s=10.0):
        return _spin_until(self.executor, condition, timeout_s)

    def feed(self, messages):
        _feed(self.node, messages)

    def publish(self, topic, msg):
        """One message over DDS; returns once the node's intake has counted it."""
        counters = self.node.intake.counters
        before = (sum(c.received for c in counters.values())
                  + sum(self.node.intake.unmatched.values()) + self._waiting())
        self.pubs[topic].publish(msg)
        assert self.spin(lambda: sum(c.received for c in counters.values())
                         + sum(self.node.intake.unmatched.values()) + self._waiting() > before)

    def _waiting(self):
        return sum(map(len, self.node.intake._waiting.values()))

    def status(self) -> tuple[str, dict]:
        """(state word, key/values) of the node's latest status as received on the topic."""
        assert self.spin(lambda: self.statuses and _pairs(self.statuses[-1])
                         == _pairs(self.node.diagnostics.latest))
        st = self.statuses[-1]
        return st.message, {kv.key: kv.value for kv in st.values}


@pytest.fixture
def rig(ros_context, make_node):
    from rclpy.executors import SingleThreadedExecutor

    from transfer_alignment.ros.alignment_node import AlignmentNode

    args = ["--ros-args", "-r", f"__ns:={NS}"]
    for key, value in flight_geometry_params(sim_source(MASTER).flight.truth).items():
        args += ["-p", f"{key}:={value}"]
    node = AlignmentNode(context=ros_context, cli_args=args)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(node)
    source = make_node("robust_test_source", namespace=NS)
    listener = make_node("robust_test_listener", namespace=NS)
    executor.add_node(listener)
    yield Rig(node, executor, source, listener)
    executor.shutdown()
    node.destroy_node()


def _last(topic):
    return next(copy.deepcopy(m) for tp, m in reversed(_upto(2.0)) if tp == topic)


def _bump(msg, dt_s):
    msg.header.stamp = C.stamp_from_ns(C.stamp_to_ns(msg.header.stamp) + round(dt_s * 1e9))
    return msg


def _set(msg, path, value):
    *parents, name = path.split(".")
    obj = msg
    for part in parents:
        obj = getattr(obj, part)
    setattr(obj, name, value)
    return msg


def _cov(msg, field, values):
    setattr(msg, field, values)
    return msg


#: (topic, bad message from the latest valid one of its topic, status key that counts it,
#: text of the topic's last rejection).
BAD_MESSAGES = [
    (SLAVE_IMU, lambda m: _set(_bump(m, 1e-3), "angular_velocity.x", math.nan),
     "slave/imu rejected: not finite", "angular_velocity"),
    (SLAVE_IMU, lambda m: _set(_bump(m, 1e-3), "linear_acceleration.z", -math.inf),
     "slave/imu rejected: not finite", "linear_acceleration"),
    (SLAVE_IMU, lambda m: _set(_bump(m, 1e-3), "angular_velocity.z", 100.0),
     "slave_imu_rejected_implausible", "max_gyro_rate_rad_s"),
    (SLAVE_IMU, lambda m: _set(_bump(m, 1e-3), "linear_acceleration.x", 1e4),
     "slave_imu_rejected_implausible", "max_specific_force_m_s2"),
    (SLAVE_IMU, lambda m: _cov(_bump(m, 1e-3), "angular_velocity_covariance", [-1.0] + [0.0] * 8),
     "slave/imu rejected: not provided", "angular_velocity_covariance[0] = -1"),
    (SLAVE_IMU, lambda m: _set(_bump(m, 1e-3), "header.frame_id", "imu_link"),
     "slave/imu rejected: bad frame", "'imu_link'"),
    (SLAVE_IMU, lambda m: _set(m, "header.stamp", C.stamp_from_s(0.0)),
     "slave_imu_rejected_zero_stamp", "zero stamp"),
    (SLAVE_IMU, lambda m: m, "slave_imu_rejected_duplicate", "duplicate stamp"),
    (SLAVE_IMU, lambda m: _bump(m, -0.5), "slave_imu_rejected_out_of_order", "before the previous"),
    (SLAVE_IMU, lambda m: _bump(m, 1e5), "slave_imu_rejected_time_jump", "time jump"),
    (MASTER_ODOMETRY, lambda m: _set(_bump(m, 1e-3), "pose.pose.orientation.w", math.nan),
     "master/odometry rejected: not finite", "orientation"),
    (MASTER_ODOMETRY, lambda m: _set(_set(_set(_set(_bump(m, 1e-3), "pose.pose.orientation.w",
                                                    0.0), "pose.pose.orientation.x", 0.0),
                                          "pose.pose.orientation.y", 0.0),
                                     "pose.pose.orientation.z", 0.0),
     "master/odometry rejected: bad quaternion", "zero"),
    (MASTER_ODOMETRY, lambda m: _set(_bump(m, 1e-3), "child_frame_id", "base_link"),
     "master/odometry rejected: bad frame", "'base_link'"),
    (MASTER_FIX, lambda m: _set(_bump(m, 1e-3), "status.status", -1),
     "master/fix rejected: no fix", "STATUS_NO_FIX"),
    (MASTER_FIX, lambda m: _set(_bump(m, 1e-3), "altitude", math.nan),
     "master/fix rejected: not provided", "altitude"),
    (MASTER_FIX, lambda m: _set(_bump(m, 1e-3), "latitude", 95.0),
     "master/fix rejected: out of range", "latitude"),
    (MASTER_IMU, lambda m: _set(_bump(m, 1e-3), "linear_acceleration.y", math.inf),
     "master/imu rejected: not finite", "linear_acceleration"),
    (MASTER_IMU, lambda m: _cov(_bump(m, 1e-3), "linear_acceleration_covariance",
                                [-1.0] + [0.0] * 8),
     "master/imu rejected: not provided", "linear_acceleration"),
    (MASTER_IMU, lambda m: _set(_bump(m, 1e-3), "angular_velocity.x", -50.0),
     "master_imu_rejected_implausible", "max_gyro_rate_rad_s"),
]


@pytest.mark.parametrize("topic, make, key, text", BAD_MESSAGES,
                         ids=[f"{b[0]}-{b[2].split(': ')[-1].split('_rejected_')[-1]}-{i}"
                              for i, b in enumerate(BAD_MESSAGES)])
def test_a_bad_message_is_refused_counted_and_reported_on_the_status(rig, topic, make, key, text):
    rig.feed(_upto(2.0))
    rig.publish(topic, make(_last(topic)))
    rig.feed(_between(2.0, 2.5))
    state, values = rig.status()
    assert state == "ALIGNING" and values[key] == "1", values
    last = values.get(f"{topic} last rejection", "")
    assert text in last, last
    assert values[f"{topic} rejected"] == "1"


def test_an_absurd_master_speed_is_refused_by_the_aligner_once_paired(rig):
    rig.feed(_upto(2.0))
    odom, fix = _bump(_last(MASTER_ODOMETRY), 1e-3), _bump(_last(MASTER_FIX), 1e-3)
    odom.twist.twist.linear.x = 5000.0
    rig.publish(MASTER_ODOMETRY, odom)
    rig.publish(MASTER_FIX, fix)
    rig.feed(_between(2.0, 2.5))
    state, values = rig.status()
    assert state == "ALIGNING" and values["master_nav_rejected_implausible"] == "1"
    assert "max_master_speed_m_s" in values["master/odometry last rejection"]


def test_zero_covariances_mean_unknown_and_are_accepted(rig):
    rig.feed(_upto(2.0))
    msg = _bump(_last(SLAVE_IMU), 1e-3)
    msg.angular_velocity_covariance = [0.0] * 9
    msg.linear_acceleration_covariance = [0.0] * 9
    rig.publish(SLAVE_IMU, msg)
    rig.feed(_between(2.0, 2.5))
    _, values = rig.status()
    assert values["slave/imu rejected"] == "0"


@pytest.mark.parametrize("topic, field, size", [
    (SLAVE_IMU, "angular_velocity_covariance", 5),
    (MASTER_IMU, "linear_acceleration_covariance", 0),
    (MASTER_ODOMETRY, "pose.covariance", 35), (MASTER_ODOMETRY, "twist.covariance", 37),
])
def test_wrong_array_sizes_are_refused_on_the_offline_path(topic, field, size):
    messages = _upto(2.0)
    intake = MessageIntake(Aligner())
    handler = {SLAVE_IMU: intake.on_slave_imu, MASTER_ODOMETRY: intake.on_master_odometry,
               MASTER_FIX: intake.on_master_fix, MASTER_IMU: intake.on_master_imu}
    for tp, m in messages:
        handler[tp](m)
    bad = _bump(_last(topic), 1e-3)
    _set(bad, field, [0.0] * size)
    handler[topic](bad)
    assert intake.counters[topic].rejected == {"bad size": 1}
    assert f"has {size} elements" in intake.counters[topic].last_rejection


# ------------------------------------------------------------------ time, clock, frames
def test_a_looping_input_resets_the_node_once_and_it_aligns_again(rig):
    first = _upto(4.0)
    rig.feed(first + first)
    state, values = rig.status()
    waiting = [{kv.key: kv.value for kv in st.values} for st in rig.statuses
               if st.message == "WAITING"]
    assert any("time jumped back" in v["reason"] for v in waiting)
    assert state == "ALIGNING" and values["time_jumps_back"] == "1"
    assert "slave_imu stamp jumped" in values["time_jumps_back_last"]
    assert values["initialisations"] == "2"


def test_slave_gaps_are_bridged_or_restart_and_the_status_says_which(rig):
    slave_ns = [C.stamp_to_ns(m.header.stamp) for tp, m in MESSAGES if tp == SLAVE_IMU]
    dropped = set(slave_ns[300:1400:97])                      # single samples
    long_gap = {ns for ns in slave_ns if (START_S + 5.0) * 1e9 < ns < (START_S + 5.5) * 1e9}
    rig.feed([(tp, m) for tp, m in MESSAGES if not (
        tp == SLAVE_IMU and C.stamp_to_ns(m.header.stamp) in dropped | long_gap)])
    state, values = rig.status()
    assert values["slave_gaps_bridged"] == str(len(dropped - long_gap))
    assert values["slave_gaps_restarted"] == "1"
    assert "gap of 0.500 s" in values["slave_gaps_restarted_last"]
    assert state == "ALIGNING" and values["initialisations"] == "2"


def test_a_stale_master_degrades_the_node_and_it_resumes(rig):
    rig.feed([(tp, m) for tp, m in MESSAGES if tp == SLAVE_IMU
              or not START_S + 3.0 < C.stamp_to_s(m.header.stamp) < START_S + 5.0])
    state, values = rig.status()
    assert state == "ALIGNING" and values["degraded_episodes"] == "1"
    assert "master data stale" in values["degraded_episodes_last"]


def test_a_master_clock_offset_is_reported_while_waiting(rig):
    """Master stamps 5 s ahead of the slave's: no alignment, a WAITING status with the why."""
    shifted = [(tp, _bump(copy.deepcopy(m), 5.0) if tp != SLAVE_IMU else m)
               for tp, m in _upto(3.0)]
    rig.feed(shifted)
    state, values = rig.status()
    assert state == "WAITING" and "clock offset" in values["reason"]
    assert values["clock_offset_episodes"] == "1"
    assert float(values["clock_offset_s"]) == pytest.approx(5.0, abs=0.05)
    assert rig.node.outputs_published == 0


def test_a_master_in_ned_configured_as_enu_is_refused_with_the_reason(rig):
    """The master's IMU in FRD (gravity on -z) while master_ned is false."""
    frd = []
    for tp, m in _upto(3.0):
        if tp == MASTER_IMU:
            m = copy.deepcopy(m)
            a, w = m.linear_acceleration, m.angular_velocity
            a.y, a.z, w.y, w.z = -a.y, -a.z, -w.y, -w.z
        frd.append((tp, m))
    rig.feed(frd)
    state, values = rig.status()
    assert state == "WAITING" and "master_ned" in values["reason"]
    # The counters of a node that produces no output come again every diagnostics_period_s.
    assert rig.spin(lambda: "master_nav_rejected_frame" in rig.status()[1])
    values = rig.status()[1]
    assert values["master_frame_faults"] == "1"
    assert int(values["master_nav_rejected_frame"]) > 50


def test_a_slave_gyro_failure_is_a_divergence_failed_on_the_status(rig):
    """A 1 deg/s gyro bias step at 11 s (past the 10 s divergence window)."""
    broken = []
    for tp, m in flight_messages(18.0):
        if tp == SLAVE_IMU and C.stamp_to_s(m.header.stamp) > START_S + 11.0:
            m = copy.deepcopy(m)
            m.angular_velocity.z += math.radians(1.0)
        broken.append((tp, m))
    failed = []
    rig.node.diagnostics.update = lambda st, update=rig.node.diagnostics.update: (
        failed.append(st) if st.message == "FAILED" else None, update(st))
    rig.feed(broken)
    assert failed, "no FAILED status"
    values = {kv.key: kv.value for kv in failed[0].values}
    assert "innovations" in values["reason"] and "restarting from the master" in values["reason"]
    assert START_S + 11.0 < float(values["stamp_s"]) < START_S + 18.0


# ------------------------------------------------------------------ parameters
@pytest.mark.parametrize("args, name", [
    (["-p", "divergence_window_s:=0.0"], "divergence_window_s"),
    (["-p", "max_gyro_rate_rad_s:=-1.0"], "max_gyro_rate_rad_s"),
    (["-p", "reset_on_time_jump:=maybe"], "reset_on_time_jump"),
    (["-p", "xi_min:=50.0", "-p", "xi_max:=5.0"], "xi_min"),
])
def test_a_bad_robustness_parameter_stops_the_node_at_start_up_naming_it(ros_env, args, name):
    result = subprocess.run(node_command("alignment", {})[:3] + ["--ros-args", *args],
                            env=ros_env, capture_output=True, text=True, timeout=60)
    assert result.returncode == 2, result.stderr
    assert f"parameter '{name}'" in result.stderr


def test_bad_live_changes_are_refused_naming_the_parameter(rig, make_node):
    from rclpy.parameter import Parameter
    from rclpy.parameter_client import AsyncParameterClient

    client_node = make_node("robust_test_param_client")
    rig.executor.add_node(client_node)
    client = AsyncParameterClient(client_node, rig.node.get_fully_qualified_name())
    assert rig.spin(client.services_are_ready)

    def set_(name, value):
        future = client.set_parameters([Parameter(name, value=value)])
        assert rig.spin(future.done)
        return future.result().results[0]

    for name, value in [("divergence_window_s", 0.0), ("max_clock_offset_s", -2.0),
                        ("xi_max", 1e-7), ("time_jump_confirm_s", "soon")]:
        result = set_(name, value)
        assert not result.successful and name in result.reason, (name, result.reason)
    fixed = set_("master_clock_offset_s", 1.0)
    assert not fixed.successful and "master_clock_offset_s" in fixed.reason
    assert set_("divergence_nis", 500.0).successful
    assert rig.node.aligner.params["divergence_nis"] == 500.0
    rig.executor.remove_node(client_node)
