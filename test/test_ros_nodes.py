"""The node suite with real rclpy and DDS on the session's domain: the three-node graph in
separate processes plays the short simulated flight at an accelerated rate and aligns it to the
truth, publishing every contract topic; through an in-process node the same messages give the
pure aligner's estimates; parameters are validated at start-up and changed live; the reset
service restarts the alignment."""
import functools
import math
import subprocess
import time

import numpy as np
import pytest

from transfer_alignment.align.aligner import ARCMIN, DEG_H, MG, Aligner
from transfer_alignment.align.types import AlignmentState
from transfer_alignment.eval import metrics
from transfer_alignment.ros import convert as C
from transfer_alignment.ros.graph import Graph, GraphRecorder, node_command, sim_graph_params
from transfer_alignment.ros.intake import (MASTER_FIX, MASTER_IMU, MASTER_ODOMETRY, SLAVE_IMU,
                                           MessageIntake)
from transfer_alignment.ros.sources import (MASTER, ROLE_TOPICS, SLAVE, SimSource,
                                            flight_geometry_params)

#: Simulated seconds per wall second of the graph test (100 s flight in 25 s).
RATE = 4.0
START_S = 1000.0  # the sim source's default start_time_s


def _spin_until(executor, condition, timeout_s):
    end = time.monotonic() + timeout_s
    while not condition() and time.monotonic() < end:
        executor.spin_once(timeout_sec=0.05)
    return condition()


# ---------------------------------------------------------------------------- the graph
@functools.lru_cache(maxsize=None)
def sim_source(role: str) -> SimSource:
    """The sim source of a bridge at its defaults (the short flight), simulated once."""
    return SimSource.with_defaults(role)


@pytest.fixture(scope="module")
def flight():
    return sim_source(MASTER).flight


@pytest.fixture(scope="module")
def graph_run(flight, ros_context, ros_env, tmp_path_factory):
    """The three processes on the short flight at RATE, recorded until its last epoch."""
    from rclpy.executors import SingleThreadedExecutor

    params = sim_graph_params(flight, "short", -1, RATE)
    graph = Graph({n: node_command(n, p) for n, p in params.items()}, ros_env,
                  tmp_path_factory.mktemp("graph_logs"))
    recorder = GraphRecorder("nodes_test_recorder", context=ros_context)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(recorder)
    t_end = START_S + float(flight.slave.t[-1])
    try:
        graph.start()
        done = _spin_until(executor, lambda: recorder.latest_stamp_s >= t_end - 0.15
                           or graph.exited(), 100.0 / RATE + 60.0)
        _spin_until(executor, lambda: False, 1.0)    # the last messages of every topic
        assert done and not graph.exited(), {n: graph.log(n)[-3000:] for n in graph.commands}
    finally:
        codes = graph.stop()
        executor.shutdown()
    logs = {n: graph.log(n) for n in graph.commands}
    yield recorder, codes, logs
    recorder.destroy_node()


def test_graph_reaches_aligned_and_estimates_match_the_simulated_truth(graph_run, flight):
    recorder, _, _ = graph_run
    outputs = recorder.outputs(START_S)
    assert len(outputs) > 900
    assert metrics.first_time_in_state(outputs, AlignmentState.ALIGNED) is not None
    final = outputs[-1]
    assert final.state == AlignmentState.ALIGNED
    errors = metrics.run_errors(outputs, flight.truth)
    # Offline on this flight: gyro drift within 0.05 deg/h, attitude within 0.2 arcmin,
    # accelerometer bias within 0.05 mg; the paper's figures after 100 s are 0.5 deg/h, 1'.
    assert np.all(np.abs(errors.gyro_bias_flu[-1]) < 0.5 * DEG_H)
    assert np.all(np.abs(errors.attitude_enu[-1]) < 1.0 * ARCMIN)
    assert np.all(np.abs(errors.accel_bias_flu[-1, :2]) < 0.1 * MG)


def test_graph_loses_no_message_at_the_accelerated_rate(graph_run, flight):
    recorder, _, _ = graph_run
    values = recorder.status_values()
    # The counters come with the last output: every message stamped before it is in them.
    t_last = recorder.latest_stamp_s - START_S
    m = flight.master.stamp
    for topic, stamps in ((SLAVE_IMU, flight.slave.t), (MASTER_ODOMETRY, m), (MASTER_FIX, m),
                          (MASTER_IMU, m)):
        received = int(values[f"{topic} received"])
        assert np.sum(stamps < t_last - 1e-6) <= received <= len(stamps), topic
        assert int(values[f"{topic} rejected"]) == 0, topic


def test_graph_publishes_every_contract_topic_with_its_frames(graph_run):
    recorder, _, _ = graph_run
    epochs = recorder.complete_epochs()
    assert len(epochs) > 900
    for m in epochs[:: len(epochs) // 20]:
        assert m.misalignment.header.frame_id == "enu"
        assert m.gyro_bias.header.frame_id == m.accel_bias.header.frame_id == "slave_imu"
        assert (m.slave_odometry.header.frame_id, m.slave_odometry.child_frame_id) == (
            "enu", "slave_imu")
        assert m.slave_fix.header.frame_id == "slave_imu"
        assert m.status.name == "alignment: alignment" and m.status.hardware_id == "slave_imu"
        assert math.isfinite(m.xi.data)
        stamp = m.misalignment.header.stamp
        assert (m.slave_odometry.header.stamp == stamp == m.slave_fix.header.stamp
                == m.gyro_bias.header.stamp)
    # /diagnostics on the node clock, which follows /clock: about 1 Hz of simulated time.
    arrays = [a for a in recorder.diagnostics if a.status]
    assert {a.status[0].name for a in arrays} == {"alignment: alignment"}
    stamps = np.array([C.stamp_to_s(a.header.stamp) for a in arrays])
    steps = np.diff(stamps[stamps > START_S])
    assert len(steps) >= 80 and np.median(steps) == pytest.approx(1.0, abs=0.05)


def test_graph_nodes_shut_down_cleanly_on_sigint(graph_run):
    _, codes, logs = graph_run
    assert codes == {"alignment": 0, "slave_imu": 0, "master_bridge": 0}, logs
    assert "flight published" in logs["slave_imu"] and "flight published" in logs["master_bridge"]


# ---------------------------------------------------------------------------- in-process
@pytest.fixture
def alignment_node(ros_context, flight):
    """An AlignmentNode in this process with the flight's geometry, and an executor."""
    from rclpy.executors import SingleThreadedExecutor

    from transfer_alignment.ros.alignment_node import AlignmentNode

    args = ["--ros-args", "-r", "__ns:=/nodes_test"]
    for key, value in flight_geometry_params(flight.truth).items():
        args += ["-p", f"{key}:={value}"]
    node = AlignmentNode(context=ros_context, cli_args=args)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(node)
    yield node, executor
    executor.shutdown()
    node.destroy_node()


def flight_messages(duration_s: float) -> list[tuple[str, object]]:
    """The first ``duration_s`` of the short flight as the two bridges publish it, merged in
    stamp order (master before slave at equal stamps): (input topic, message)."""
    topic_of = {(MASTER, k): t for k, (t, _) in ROLE_TOPICS[MASTER].items()}
    topic_of[(SLAVE, "imu")] = SLAVE_IMU
    merged = []
    for rank, role in enumerate((MASTER, SLAVE)):
        for ns, key, msg in sim_source(role).messages():
            if ns > (START_S + duration_s) * 1e9:
                break
            merged.append((ns, rank, topic_of[(role, key)], msg))
    merged.sort(key=lambda e: (e[0], e[1]))
    return [(topic, msg) for _, _, topic, msg in merged]


def _feed(node, messages):
    """Give each message to the node's subscription callbacks in order (no DDS)."""
    handler = {SLAVE_IMU: node._on_slave_imu, MASTER_ODOMETRY: node._on_master_odometry,
               MASTER_FIX: node._on_master_fix, MASTER_IMU: node._on_master_imu}
    for topic, msg in messages:
        handler[topic](msg)


def test_live_node_equals_the_pure_aligner_on_the_same_messages(alignment_node, ros_context,
                                                                make_node, flight):
    """Each message goes over DDS to the node's subscriptions, one at a time (so the node sees
    the list's order); its published estimates equal MessageIntake + Aligner offline."""
    node, executor = alignment_node
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

    messages = flight_messages(8.0)
    qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                     reliability=ReliabilityPolicy.RELIABLE)
    source = make_node("nodes_test_source", namespace="/nodes_test")
    types = {SLAVE_IMU: ROLE_TOPICS[SLAVE]["imu"][1],
             **{t: k for t, k in ROLE_TOPICS[MASTER].values()}}
    pubs = {t: source.create_publisher(k, t, qos) for t, k in types.items()}
    recorder = GraphRecorder("nodes_test_live_recorder", context=ros_context,
                             namespace="/nodes_test")
    from transfer_alignment.ros.outputs import MOUNTING_TOPICS
    from transfer_alignment.ros.qos import output_qos

    mounting = {f: [] for f in MOUNTING_TOPICS}       # the default model's mounting topics
    for f, (topic, kind) in MOUNTING_TOPICS.items():
        recorder.create_subscription(kind, topic, mounting[f].append, output_qos())
    executor.add_node(recorder)
    assert _spin_until(executor, lambda: all(p.get_subscription_count() >= 1
                                             for p in pubs.values()), 10.0)
    for topic, msg in messages:
        ns = C.stamp_to_ns(msg.header.stamp)
        pubs[topic].publish(msg)
        assert _spin_until(executor, lambda: node.intake.last_stamp_ns(topic) == ns, 5.0)
    n_out = node.outputs_published
    assert _spin_until(executor, lambda: all(len(v) == n_out for v in (
        *recorder.messages.values(), *mounting.values())), 5.0)
    executor.remove_node(recorder)
    recorder.destroy_node()

    intake = MessageIntake(Aligner(node.parameters.aligner_values), node.parameters.values)
    offline = []
    for topic, msg in messages:
        offline += {SLAVE_IMU: intake.on_slave_imu, MASTER_ODOMETRY: intake.on_master_odometry,
                    MASTER_FIX: intake.on_master_fix,
                    MASTER_IMU: intake.on_master_imu}[topic](msg)
    live = recorder.outputs()
    assert len(live) == len(offline) > 50
    for a, b in zip(live, offline):
        assert a.t == pytest.approx(b.t, abs=1e-9) and a.state == b.state
        np.testing.assert_allclose(a.phi_enu, b.phi_enu, rtol=1e-12, atol=1e-18)
        np.testing.assert_allclose(a.gyro_bias_flu, b.gyro_bias_flu, rtol=1e-12, atol=1e-20)
        np.testing.assert_allclose(a.accel_bias_flu, b.accel_bias_flu, rtol=1e-12, atol=1e-20)
        np.testing.assert_allclose(a.nav.v_enu, b.nav.v_enu, rtol=1e-12, atol=1e-9)
        assert a.xi == b.xi or (math.isnan(a.xi) and math.isnan(b.xi))
    for field, k in (("mounting", 0), ("mounting_std", 1)):
        got = [[m.vector.x, m.vector.y, m.vector.z] for m in mounting[field]]
        np.testing.assert_allclose(got, [b.extra["mounting_rad_flu"][k] for b in offline],
                                   rtol=1e-12, atol=1e-18)
        assert {m.header.frame_id for m in mounting[field]} == {node.builder.slave_frame}


@pytest.mark.parametrize("args, name", [
    (["-p", "xi:=-1.0"], "xi"),
    (["-p", "filter:=ukf"], "filter"),
    (["-p", "input_queue_depth:=0"], "input_queue_depth"),
])
def test_bad_start_up_value_exits_non_zero_naming_the_parameter(ros_env, args, name):
    result = subprocess.run(node_command("alignment", {})[:3] + ["--ros-args", *args],
                            env=ros_env, capture_output=True, text=True, timeout=60)
    assert result.returncode == 2, result.stderr
    assert f"parameter '{name}'" in result.stderr


def test_bad_scenario_of_a_bridge_exits_non_zero_naming_it(ros_env):
    cmd = node_command("master_bridge", {"scenario": "no_such_flight"})
    result = subprocess.run(cmd, env=ros_env, capture_output=True, text=True, timeout=60)
    assert result.returncode == 2 and "parameter 'scenario'" in result.stderr


def test_live_parameter_change_through_the_service_reaches_the_aligner(alignment_node,
                                                                       make_node):
    from rclpy.parameter import Parameter
    from rclpy.parameter_client import AsyncParameterClient

    node, executor = alignment_node
    _feed(node, flight_messages(3.0))            # a running filter
    assert node.aligner.state != AlignmentState.WAITING
    client_node = make_node("nodes_test_param_client")
    executor.add_node(client_node)
    client = AsyncParameterClient(client_node, node.get_fully_qualified_name())
    assert _spin_until(executor, lambda: client.services_are_ready(), 10.0)

    def set_(name, value):
        future = client.set_parameters([Parameter(name, value=value)])
        assert _spin_until(executor, future.done, 10.0)
        return future.result().results[0]

    assert set_("zeta", 7.5).successful
    assert set_("velocity_noise_m_s", 0.2).successful
    assert node.aligner.params["zeta"] == 7.5 and node.aligner.params["velocity_noise_m_s"] == 0.2
    refused = set_("filter", "kf")
    assert not refused.successful and "filter" in refused.reason
    bad = set_("zeta", -1.0)
    assert not bad.successful and node.aligner.params["zeta"] == 7.5
    executor.remove_node(client_node)


def test_reset_service_restarts_the_alignment_from_the_master(alignment_node, make_node):
    from std_srvs.srv import Trigger

    node, executor = alignment_node
    messages = flight_messages(6.0)
    _feed(node, messages[: len(messages) // 2])
    assert node.aligner.state == AlignmentState.ALIGNING
    assert node.aligner.counters["initialisations"] == 1
    client_node = make_node("nodes_test_reset_client")
    executor.add_node(client_node)
    client = client_node.create_client(Trigger, "/nodes_test/alignment/reset")
    assert _spin_until(executor, client.service_is_ready, 10.0)
    future = client.call_async(Trigger.Request())
    assert _spin_until(executor, future.done, 10.0) and future.result().success
    assert node.aligner.state == AlignmentState.WAITING
    assert node.diagnostics.latest.message == "WAITING"
    _feed(node, messages[len(messages) // 2:])
    assert node.aligner.counters["resets"] == 1 and node.aligner.counters["initialisations"] == 2
    assert node.aligner.state == AlignmentState.ALIGNING
    executor.remove_node(client_node)


def test_shipped_params_file_configures_every_node_without_unknown_names(ros_context):
    from pathlib import Path

    from transfer_alignment.ros import parameters as RP
    from transfer_alignment.ros.alignment_node import AlignmentNode
    from transfer_alignment.ros.master_bridge import MasterBridge
    from transfer_alignment.ros.slave_imu import SlaveImu

    config = str(Path(__file__).resolve().parents[1] / "config" / "alignment.yaml")
    for cls in (AlignmentNode, MasterBridge, SlaveImu):
        node = cls(context=ros_context, cli_args=["--ros-args", "--params-file", config,
                                                   "-r", "__ns:=/config_test"])
        try:
            declared = node.parameters.values
            assert RP.unknown_overrides(node, declared) == [], cls.__name__
            overrides = getattr(node, "_parameter_overrides", {})
            assert {"world_frame", "executor"} <= set(overrides) <= set(declared) | {
                p.name for p in RP.PARAMETERS}
        finally:
            node.destroy_node()


def test_shadow_filters_publish_their_estimates_under_their_own_namespace(ros_context, flight,
                                                                          make_node):
    """shadow_filters: kf runs beside the main achinf on the same stream and publishes
    alignment/kf/*, with the estimates of a Kalman aligner alone on those messages."""
    from rclpy.executors import SingleThreadedExecutor
    from geometry_msgs.msg import Vector3Stamped

    from transfer_alignment.ros.alignment_node import AlignmentNode

    args = ["--ros-args", "-r", "__ns:=/shadow_test", "-p", "shadow_filters:=kf"]
    for key, value in flight_geometry_params(flight.truth).items():
        args += ["-p", f"{key}:={value}"]
    node = AlignmentNode(context=ros_context, cli_args=args)
    listener = make_node("shadow_listener", namespace="/shadow_test")
    got = []
    listener.create_subscription(Vector3Stamped, "alignment/kf/gyro_bias", got.append, 100)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(node)
    executor.add_node(listener)
    try:
        assert _spin_until(executor, lambda: node.count_subscribers("alignment/kf/gyro_bias")
                           >= 1, 5.0)
        messages = flight_messages(3.0)
        _feed(node, messages)
        n = node.outputs_published
        assert n > 10
        assert _spin_until(executor, lambda: len(got) >= n, 5.0)
        intake = MessageIntake(Aligner({**node.parameters.aligner_values, "filter": "kf"}),
                               node.parameters.values)
        ref = []
        for topic, msg in messages:
            ref += {SLAVE_IMU: intake.on_slave_imu, MASTER_ODOMETRY: intake.on_master_odometry,
                    MASTER_FIX: intake.on_master_fix,
                    MASTER_IMU: intake.on_master_imu}[topic](msg)
        last = got[len(ref) - 1].vector
        np.testing.assert_allclose([last.x, last.y, last.z], ref[-1].gyro_bias_flu, rtol=1e-12)
    finally:
        executor.shutdown()
        node.destroy_node()
