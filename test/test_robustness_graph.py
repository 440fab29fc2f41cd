"""Faults of the live graph (three processes on the session's ROS domain, the short flight at
an accelerated rate, the master bridge driving /clock): the master bridge killed (SIGKILL) and
started again mid-alignment, the slave stream stopped (SIGSTOP) and resumed, the alignment node
stopped and started again. Nothing is done by hand in between: the graph recovers by itself,
the status tells each part of the story, and a recorder beside the graph receives every output
the alignment node published (the status' ``outputs_published`` runs 1, 2, ... in each of the
node's lives with no number missing, and every output topic has as many messages)."""
import functools
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from test_ros_nodes import sim_source
from transfer_alignment.ros.graph import Graph, node_command, sim_graph_params
from transfer_alignment.ros.outputs import OUTPUT_TOPICS
from transfer_alignment.ros.sources import MASTER

RATE = 2.0  # slow enough that the flight outlasts three restarts on a loaded machine


class Story:
    """A recording of every output topic beside the graph (reliable, transient local: it also
    gets the first outputs of a node that started after it matched the topic), and every
    alignment status with the wall time it came."""

    def __init__(self, node):
        from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

        self.entries: list[tuple[float, str, dict]] = []
        self.counts = dict.fromkeys(OUTPUT_TOPICS, 0)
        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
        for field, (topic, kind) in OUTPUT_TOPICS.items():
            node.create_subscription(kind, topic, self._recorder(field), qos)
        self.marks: dict[str, int] = {}

    def _recorder(self, field: str):
        def cb(msg) -> None:
            if field == "status":
                values = {kv.key: kv.value for kv in msg.values}
                self.entries.append((time.monotonic(), msg.message, values))
                if "stamp_s" not in values:
                    return      # a status between outputs
            self.counts[field] += 1
        return cb

    def mark(self, name: str) -> None:
        self.marks[name] = len(self.entries)

    def since(self, name: str):
        return self.entries[self.marks[name]:]

    def seen_since(self, name: str, predicate) -> bool:
        return any(predicate(state, values) for _, state, values in self.since(name))


def _output(state_words):
    return lambda state, values: "stamp_s" in values and state in state_words


def _signal(graph: Graph, name: str, sig: int) -> None:
    os.killpg(graph.pid(name), sig)


@pytest.fixture(scope="module")
def fault_run(ros_context, ros_env, tmp_path_factory):
    from rclpy.node import Node

    make_node = functools.partial(Node, context=ros_context)
    from rclpy.executors import SingleThreadedExecutor

    flight = sim_source(MASTER).flight
    params = sim_graph_params(flight, "short", -1, RATE)
    commands = {n: node_command(n, p) for n, p in params.items()}
    logs = tmp_path_factory.mktemp("fault_logs")
    graph = Graph(commands, ros_env, logs)
    recorder = make_node("fault_test_recorder")
    story = Story(recorder)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(recorder)
    later: list[Graph] = []

    def wait(name: str, predicate, timeout_s: float) -> None:
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.05)
            if story.seen_since(name, predicate):
                return
        raise AssertionError(f"{name}: not seen in {timeout_s} s; last statuses: "
                             f"{[(s, v.get('reason')) for _, s, v in story.entries[-8:]]}")

    def restart(name: str) -> None:
        g = Graph({name: commands[name]}, ros_env, logs / f"{name}_{len(later)}")
        g.start()
        later.append(g)

    try:
        story.mark("start")
        graph.start()
        # 8 s into the flight: the restarted master's clock jumps back beyond 1 s.
        wait("start", lambda s, v: _output({"ALIGNING", "ALIGNED"})(s, v)
             and int(v["outputs_published"]) >= 80, 60.0)

        story.mark("master killed")
        _signal(graph, "master_bridge", signal.SIGKILL)
        wait("master killed", lambda s, v: s == "WAITING" and "no slave/imu" in v["reason"], 10.0)

        story.mark("master restarted")
        restart("master_bridge")
        wait("master restarted", lambda s, v: "time_jumps_back" in v and s == "ALIGNING"
             and "stamp_s" in v, 60.0)

        story.mark("slave stopped")
        _signal(graph, "slave_imu", signal.SIGSTOP)
        wait("slave stopped", lambda s, v: s == "WAITING" and v["reason"].startswith(
            "no slave/imu for"), 10.0)
        story.mark("slave resumed")
        _signal(graph, "slave_imu", signal.SIGCONT)
        wait("slave resumed", _output({"ALIGNING", "ALIGNED"}), 20.0)

        story.mark("alignment restarted")
        _signal(graph, "alignment", signal.SIGINT)
        first_life = graph.processes["alignment"].wait(timeout=20)
        restart("alignment")
        wait("alignment restarted", lambda s, v: _output({"ALIGNING", "ALIGNED"})(s, v)
             and v["initialisations"] == "1" and int(v["outputs_published"]) >= 20, 30.0)
        story.mark("end")
    finally:
        codes = {f"{name} (2)": code for g in later for name, code in g.stop().items()}
        codes.update(graph.stop())
        end = time.monotonic() + 2.0     # what was published before the stop, still on its way
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.05)
        executor.shutdown()
        fastdds = Path(sys.executable).parent / "fastdds"
        if fastdds.exists():      # the SIGKILLed bridge left its shared memory behind
            subprocess.run([str(fastdds), "shm", "clean"], env=ros_env, capture_output=True,
                           timeout=30)
    logs = [graph.log("alignment")] + [g.log("alignment") for g in later
                                       if "alignment" in g.commands]
    published = [int(re.search(r"(\d+) outputs published", log).group(1)) for log in logs]
    yield story, recorder, codes, first_life, published
    recorder.destroy_node()


def test_killing_the_master_bridge_leaves_the_node_waiting_for_its_inputs(fault_run):
    story, _, codes, _, _ = fault_run
    assert codes["master_bridge"] == -signal.SIGKILL
    waiting = [v["reason"] for _, s, v in story.since("master killed") if s == "WAITING"]
    # /clock went with the master: the slave (following it) stopped too, and the node's sim
    # time stands still; its wall-clock idle check tells.
    assert "no slave/imu, master/odometry, master/fix for" in waiting[0]


def test_a_restarted_master_bridge_is_a_time_jump_and_the_alignment_starts_again(fault_run):
    story, _, _, _, _ = fault_run
    after = story.since("master restarted")
    reasons = [v["reason"] for _, s, v in after if s == "WAITING"]
    assert any("time jumped back" in r and "master_nav" in r for r in reasons), reasons
    aligning = [v for _, s, v in after if s == "ALIGNING" and "stamp_s" in v]
    assert aligning and aligning[0]["time_jumps_back"] == "1"
    assert int(aligning[0]["initialisations"]) == 2


def test_a_stopped_slave_stream_is_reported_and_the_alignment_resumes(fault_run):
    """Stopped, the slave is reported by name; resumed, it delivers its backlog and the node
    produces outputs again (how late the backlog is, and so whether the status passes through
    "the slave late", depends on the machine's load: the node-level tests pin that path)."""
    story, _, _, _, _ = fault_run
    stopped = [v["reason"] for _, s, v in story.since("slave stopped") if s == "WAITING"]
    assert stopped and stopped[0].startswith("no slave/imu for"), stopped
    assert all("master" not in r.split(" for ")[0] for r in stopped)
    resumed = [(s, v) for _, s, v in story.since("slave resumed") if "stamp_s" in v]
    assert resumed and resumed[0][0] in ("ALIGNING", "ALIGNED")
    before = [v for _, _, v in story.entries[:story.marks["slave stopped"]] if "stamp_s" in v]
    assert float(resumed[0][1]["stamp_s"]) > float(before[-1]["stamp_s"])


def test_a_restarted_alignment_node_aligns_again_and_everything_ends_cleanly(fault_run):
    story, _, codes, first_life, _ = fault_run
    assert first_life == 0
    assert {k: v for k, v in codes.items() if k != "master_bridge"} == {
        "master_bridge (2)": 0, "alignment (2)": 0, "alignment": 0, "slave_imu": 0}
    final = [(s, v) for _, s, v in story.since("alignment restarted") if "stamp_s" in v]
    assert final[-1][0] in ("ALIGNING", "ALIGNED")


def test_the_recording_beside_the_graph_keeps_every_output(fault_run):
    """Each life of the alignment node logs how many outputs it published; the recorder has
    every one of them on every output topic, numbered without a gap (a stopping node waits for
    its subscribers' acknowledgements: ros/runtime.flush)."""
    story, _, _, _, published = fault_run
    numbers = [int(v["outputs_published"]) for _, _, v in story.entries if "stamp_s" in v]
    lives, current = [], []
    for n in numbers:
        if current and n <= current[-1]:
            lives.append(current)
            current = []
        current.append(n)
    lives.append(current)
    assert [len(life) for life in lives] == published and min(published) >= 20
    for life in lives:
        assert life == list(range(1, len(life) + 1))
    assert set(story.counts.values()) == {sum(published)}, story.counts
