"""replay and record through the live graph (processes on the session's ROS domain): replay
paces by the recorded times and drives /clock, loops until stopped; record keeps every message
it received when stopped by SIGTERM; and a bag replayed through the live alignment node gives
align-bag's estimates on that bag."""
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from test_bag_roundtrip import read_back
from transfer_alignment.bag import align, make

SCENARIO = {"extends": "short", "duration_s": 10.0, "align_duration_s": 8.0}
CLI = [sys.executable, "-m", "transfer_alignment.cli"]
NS = 1_000_000_000


class Proc:
    """A child process whose stderr lines are collected as they come."""

    def __init__(self, args, env):
        self.p = subprocess.Popen([str(a) for a in args], env=env, stdout=subprocess.PIPE,
                                  stderr=subprocess.PIPE, text=True)
        self.lines: list[str] = []
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self):
        for line in self.p.stderr:
            self.lines.append(line.rstrip("\n"))

    def wait_for(self, predicate, timeout=30.0):
        t_end = time.monotonic() + timeout
        while time.monotonic() < t_end:
            if predicate(self.lines):
                return
            if self.p.poll() is not None:
                break
            time.sleep(0.05)
        raise AssertionError("timed out; output so far:\n" + "\n".join(self.lines))

    def stop(self, sig=signal.SIGTERM, timeout=20.0) -> int:
        if self.p.poll() is None:
            self.p.send_signal(sig)
        try:
            rc = self.p.wait(timeout)
        except subprocess.TimeoutExpired:
            self.p.kill()
            rc = self.p.wait()
        self._reader.join(2.0)
        return rc


@pytest.fixture
def procs():
    started = []

    def start(args, env):
        p = Proc(args, env)
        started.append(p)
        return p

    yield start
    for p in started:
        p.stop(signal.SIGKILL if p.p.poll() is None else signal.SIGTERM)


@pytest.fixture(scope="module")
def flight_bag(tmp_path_factory):
    bag, truth, _ = make.make_bag(SCENARIO, 3, tmp_path_factory.mktemp("live") / "flight")
    return bag


def spin_while(node, ros_context, proc, extra_s=0.5):
    from rclpy.executors import SingleThreadedExecutor

    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(node)
    while proc.p.poll() is None:
        executor.spin_once(timeout_sec=0.005)
    t_end = time.monotonic() + extra_s
    while time.monotonic() < t_end:
        executor.spin_once(timeout_sec=0.01)
    executor.remove_node(node)


def stamp_ns(msg):
    return msg.header.stamp.sec * NS + msg.header.stamp.nanosec


def test_replay_paces_by_recorded_time_and_publishes_the_clock(flight_bag, make_node,
                                                               ros_context, ros_env, procs):
    from nav_msgs.msg import Odometry
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import Imu

    rate, offset_s, clock_hz = 2.0, 4.0, 20.0
    node = make_node("pacing_probe")
    qos = QoSProfile(depth=5000, reliability=ReliabilityPolicy.RELIABLE)
    imu, odom, clock = [], [], []
    node.create_subscription(Imu, "/slave/imu", lambda m: imu.append((time.perf_counter(),
                                                                      stamp_ns(m))), qos)
    node.create_subscription(Odometry, "/master/odometry", odom.append, qos)
    node.create_subscription(Clock, "/clock", lambda m: clock.append(
        m.clock.sec * NS + m.clock.nanosec), qos)
    replay = procs(CLI + ["replay", flight_bag, "--rate", rate, "--start-offset", offset_s,
                          "--topics", "/slave/imu", "--clock", clock_hz,
                          "--wait-for-subscribers", "--delay", 0.5], ros_env)
    spin_while(node, ros_context, replay)
    assert replay.stop() == 0, "\n".join(replay.lines)

    recorded = [log for log, _ in read_back(flight_bag)["/slave/imu"]]
    start_ns = recorded[0] + round(offset_s * NS)
    expected = [t for t in recorded if t >= start_ns]
    assert [s for _, s in imu] == expected        # --topics, --start-offset, nothing lost
    assert odom == []
    wall = np.array([w for w, _ in imu]) - imu[0][0]
    bag_time = (np.array(expected) - expected[0]) / NS / rate
    lag = wall - bag_time
    assert abs(wall[-1] - bag_time[-1]) < 0.05 * bag_time[-1]
    assert np.percentile(np.abs(lag - np.median(lag)), 90) < 0.01, np.percentile(
        lag - np.median(lag), [1, 10, 50, 90, 99])
    # /clock: every 1/clock_hz of bag time from the start offset, up to the last message.
    clock = np.array(clock)
    assert clock[0] == start_ns
    assert np.all(np.diff(clock) == round(NS / clock_hz))
    assert expected[-1] - round(NS / clock_hz) < clock[-1] <= expected[-1]


def test_loop_plays_again_until_interrupted(flight_bag, make_node, ros_context, ros_env,
                                            procs):
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import NavSatFix

    node = make_node("loop_probe")
    stamps = []
    node.create_subscription(NavSatFix, "/ins/fix", lambda m: stamps.append(stamp_ns(m)),
                             QoSProfile(depth=5000, reliability=ReliabilityPolicy.RELIABLE))
    n_bag = len(read_back(flight_bag)["/master/fix"])
    replay = procs(CLI + ["replay", flight_bag, "--rate", 20, "--loop", "--topics",
                          "/master/fix", "--remap", "/master/fix:=/ins/fix",
                          "--wait-for-subscribers"], ros_env)
    from rclpy.executors import SingleThreadedExecutor

    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(node)
    t_end = time.monotonic() + 30.0
    while len(stamps) < 2.5 * n_bag and time.monotonic() < t_end:
        executor.spin_once(timeout_sec=0.01)
    executor.remove_node(node)
    assert replay.stop(signal.SIGINT) == 130
    assert len(stamps) >= 2.5 * n_bag
    restarts = [i for i in range(1, len(stamps)) if stamps[i] < stamps[i - 1]]
    assert restarts[:2] == [n_bag, 2 * n_bag]
    assert any("stopped by SIGINT" in line for line in replay.lines)


def test_record_keeps_every_message_when_stopped_by_sigterm(flight_bag, tmp_path, ros_env,
                                                            procs):
    topics = ["slave/imu", "master/odometry", "master/fix", "master/imu"]
    out = tmp_path / "recorded"
    record = procs(CLI + ["record", out, *topics, "--storage", "sqlite3"], ros_env)
    replay = procs(CLI + ["replay", flight_bag, "--rate", 4, "--wait-for-subscribers"],
                   ros_env)
    assert replay.p.wait(60) == 0, "\n".join(replay.lines)
    time.sleep(0.5)
    assert record.stop(signal.SIGTERM) == 0, "\n".join(record.lines)
    assert any("stopped by SIGTERM" in line for line in record.lines)
    source, recorded = read_back(flight_bag), read_back(out)
    assert sorted(recorded) == sorted(source)
    for topic in source:
        assert len(recorded[topic]) == len(source[topic]), topic
        for (_, a), (_, b) in zip(recorded[topic], source[topic]):
            assert stamp_ns(a) == stamp_ns(b)
        if "imu" in topic:
            got = np.array([[m.angular_velocity.x, m.linear_acceleration.z]
                            for _, m in recorded[topic]])
            want = np.array([[m.angular_velocity.x, m.linear_acceleration.z]
                             for _, m in source[topic]])
            np.testing.assert_array_equal(got, want)
    log_times = [log for log, _ in recorded["/slave/imu"]]
    assert log_times == sorted(log_times)          # reception times


OUTPUTS = ["alignment/misalignment", "alignment/gyro_bias", "alignment/accel_bias",
           "alignment/xi", "alignment/status", "slave/odometry", "slave/fix"]


def test_replay_through_the_live_node_gives_align_bags_estimates(flight_bag, tmp_path,
                                                                ros_env, procs):
    params_file = flight_bag / make.PARAMS_FILE
    node = procs([sys.executable, "-m", "transfer_alignment.ros.alignment_node", "--ros-args",
                  "--params-file", params_file], ros_env)
    out = tmp_path / "live"
    record = procs(CLI + ["record", out, *OUTPUTS], ros_env)
    record.wait_for(lambda lines: sum("recording /" in line for line in lines) == len(OUTPUTS))
    replay = procs(CLI + ["replay", flight_bag, "--rate", 2, "--wait-for-subscribers",
                          "--delay", 0.5], ros_env)
    assert replay.p.wait(90) == 0, "\n".join(replay.lines)
    time.sleep(1.5)
    assert record.stop() == 0, "\n".join(record.lines)
    assert node.stop(signal.SIGINT) == 0, "\n".join(node.lines)

    params, node_params, _ = align.load_parameters(str(params_file), {})
    offline = align.align_bag(flight_bag, tmp_path / "offline", params, node_params)
    live = read_back(out)
    written = read_back(tmp_path / "offline")
    by_stamp = {topic: {stamp_ns(msg): msg for _, msg in written["/" + topic]}
                for topic in ("alignment/misalignment", "alignment/gyro_bias",
                              "alignment/accel_bias", "slave/fix")}
    mis = live["/alignment/misalignment"]
    # The live node never flushes the slave samples after the last master message.
    assert len(offline.outputs) - 1 <= len(mis) <= len(offline.outputs)
    for topic in ("alignment/misalignment", "alignment/gyro_bias", "alignment/accel_bias"):
        for _, msg in live["/" + topic]:
            ref = by_stamp[topic][stamp_ns(msg)]
            assert (msg.vector.x, msg.vector.y, msg.vector.z) == (
                ref.vector.x, ref.vector.y, ref.vector.z), topic
    for _, msg in live["/slave/fix"]:
        ref = by_stamp["slave/fix"][stamp_ns(msg)]
        assert (msg.latitude, msg.longitude) == (ref.latitude, ref.longitude)
    states = [m.message for _, m in live["/alignment/status"]      # outputs, not the statuses
              if any(kv.key == "stamp_s" for kv in m.values)]      # between them (WAITING)
    assert states == [o.state.value for o in offline.outputs[:len(states)]]
    assert states[-1] == "FREE_INERTIAL"
