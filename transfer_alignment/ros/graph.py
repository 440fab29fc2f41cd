"""The live graph as three processes (alignment, slave_imu, master_bridge) and a recorder of
everything it publishes: used by ``transfer-alignment demo``, the node tests and the bench.

Each node runs as ``python -m <module>`` of this interpreter (so it works from the venv and
from a colcon install alike) in its own process group, with the given environment (the caller
sets ROS_DOMAIN_ID; discovery is forced to LOCALHOST), its output in a log file, and on Linux
``setpriv --pdeathsig TERM`` so that a node never outlives the process that started it.
:meth:`Graph.stop` sends SIGINT to each group, waits, and SIGKILLs what is left (then cleans
Fast DDS shared memory).
"""
from __future__ import annotations

import math
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any, Mapping

import yaml
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

from . import convert as C
from .intake import INPUT_TOPICS, MASTER_FIX, MASTER_IMU, MASTER_ODOMETRY, SLAVE_IMU
from .outputs import OUTPUT_TOPICS, OutputMessages, alignment_output_from_msgs
from .qos import SENSOR_DEPTH, output_qos
from .sources import flight_geometry_params

#: Node name -> module run with ``python -m``.
NODE_MODULES = {"alignment": "transfer_alignment.ros.alignment_node",
                "slave_imu": "transfer_alignment.ros.slave_imu",
                "master_bridge": "transfer_alignment.ros.master_bridge"}
#: Start order: the consumer first, the clock last.
START_ORDER = ("alignment", "slave_imu", "master_bridge")


def ros_value(value: Any) -> str:
    """A parameter value as the text of ``-p name:=value`` (YAML flow style)."""
    return yaml.safe_dump(value, default_flow_style=True, width=10**6).removesuffix(
        "\n...\n").strip()


def node_command(name: str, params: Mapping[str, Any], params_file: str | None = None,
                 python: str = sys.executable) -> list[str]:
    """The command line of node ``name`` with a params file and ``-p`` overrides."""
    cmd = [python, "-m", NODE_MODULES[name], "--ros-args"]
    if params_file:
        cmd += ["--params-file", str(params_file)]
    for key, value in params.items():
        cmd += ["-p", f"{key}:={ros_value(value)}"]
    return cmd


def sim_graph_params(flight, scenario: str, seed: int, rate: float,
                     alignment: Mapping[str, Any] | None = None,
                     bridges: Mapping[str, Any] | None = None) -> dict[str, dict[str, Any]]:
    """Per-node parameters of the simulated graph: both bridges on ``scenario`` / ``seed`` at
    ``rate``, the master driving /clock (its two followers: slave_imu and the alignment node
    on sim time), the alignment node given the flight's geometry (sources.flight_geometry_params)
    and input queues holding 1 s of the accelerated streams, then ``alignment`` overrides;
    ``bridges`` overrides go to both bridges."""
    common = {"source": "sim", "scenario": scenario, "seed": seed, "rate": rate,
              **(bridges or {})}
    depth = max(SENSOR_DEPTH, int(math.ceil(SENSOR_DEPTH * rate)))
    return {
        "alignment": {"use_sim_time": True, "input_queue_depth": depth,
                      **flight_geometry_params(flight.truth), **(alignment or {})},
        "slave_imu": dict(common),
        "master_bridge": {"clock_subscribers": 2, **common},
    }


def graph_env(domain_id: int, base: Mapping[str, str] | None = None) -> dict[str, str]:
    """The environment of the nodes: ``base`` (os.environ) with the domain, localhost
    discovery and a HOME for rclpy's logging."""
    env = dict(os.environ if base is None else base)
    env["ROS_DOMAIN_ID"] = str(domain_id)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env.setdefault("HOME", "/tmp")
    return env


class Graph:
    """The node processes (module docstring); a context manager that stops them on exit."""

    def __init__(self, commands: Mapping[str, list[str]], env: Mapping[str, str],
                 log_dir: str | Path):
        self.commands = dict(commands)
        self.env = dict(env)
        self.log_dir = Path(log_dir)
        self.processes: dict[str, subprocess.Popen] = {}

    def start(self) -> None:
        self.log_dir.mkdir(parents=True, exist_ok=True)
        wrapper = (["setpriv", "--pdeathsig", "TERM"]
                   if sys.platform.startswith("linux") and shutil.which("setpriv") else [])
        for name in [n for n in START_ORDER if n in self.commands]:
            with open(self.log_path(name), "w") as log:
                self.processes[name] = subprocess.Popen(
                    wrapper + self.commands[name], env=self.env, stdout=log,
                    stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, start_new_session=True)

    def log_path(self, name: str) -> Path:
        return self.log_dir / f"{name}.log"

    def log(self, name: str) -> str:
        return self.log_path(name).read_text(errors="replace")

    def exited(self) -> dict[str, int]:
        """Return codes of the nodes that have ended."""
        return {n: p.returncode for n, p in self.processes.items() if p.poll() is not None}

    def pid(self, name: str) -> int:
        return self.processes[name].pid

    def stop(self, timeout_s: float = 10.0) -> dict[str, int]:
        """SIGINT to every node's group, wait up to ``timeout_s``, SIGKILL the rest; their
        return codes (-9 for killed ones)."""
        for p in self.processes.values():
            if p.poll() is None:
                _signal_group(p, signal.SIGINT)
        end = time.monotonic() + timeout_s
        killed = False
        for p in self.processes.values():
            try:
                p.wait(timeout=max(end - time.monotonic(), 0.1))
            except subprocess.TimeoutExpired:
                _signal_group(p, signal.SIGKILL)
                p.wait()
                killed = True
        for p in self.processes.values():  # the group may hold the re-executed interpreter
            _signal_group(p, signal.SIGKILL)
        if killed:
            fastdds = Path(sys.executable).parent / "fastdds"
            if fastdds.exists():
                subprocess.run([str(fastdds), "shm", "clean"], env=self.env,
                               capture_output=True, timeout=30)
        return {n: p.returncode for n, p in self.processes.items()}

    def __enter__(self) -> "Graph":
        self.start()
        return self

    def __exit__(self, *exc) -> None:
        self.stop()


def _signal_group(p: subprocess.Popen, sig: int) -> None:
    try:
        os.killpg(p.pid, sig)
    except (ProcessLookupError, PermissionError):
        pass


# ---------------------------------------------------------------------------- recorder
class GraphRecorder(Node):
    """Subscribes to every output of the contract (reliable, as published) and, with
    ``inputs``, to the four inputs (reliable, deep history, so it hears every message the
    bridges publish).  ``messages``: OutputMessages field -> messages in arrival order
    (per-topic order is the publication order); ``received_s``: wall times at which the
    misalignments arrived; ``inputs``: topic -> messages in arrival order; ``diagnostics``:
    the /diagnostics arrays; ``latest_status``: the latest alignment status."""

    def __init__(self, name: str = "graph_recorder", inputs: bool = False, **kwargs):
        super().__init__(name, **kwargs)
        self.messages: dict[str, list] = {field: [] for field in OUTPUT_TOPICS}
        self.received_s: list[float] = []
        self.diagnostics: list[DiagnosticArray] = []
        self.inputs: dict[str, list] = {t: [] for t in INPUT_TOPICS}
        self.latest_status = None
        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                         reliability=ReliabilityPolicy.RELIABLE)
        for field, (topic, kind) in OUTPUT_TOPICS.items():
            self.create_subscription(kind, topic, self._output_cb(field), qos)
        self.create_subscription(DiagnosticArray, "/diagnostics", self.diagnostics.append,
                                 output_qos())
        if inputs:
            for topic, kind in _input_types().items():
                self.create_subscription(kind, topic, self.inputs[topic].append, qos)

    def _output_cb(self, field: str):
        store = self.messages[field]

        def cb(msg) -> None:
            if field == "misalignment":
                self.received_s.append(time.time())
            elif field == "status":
                self.latest_status = msg
                if not any(kv.key == "stamp_s" for kv in msg.values):
                    return  # not an aligner output (start-up, reset)
            store.append(msg)
        return cb

    def complete_epochs(self) -> list[OutputMessages]:
        """One OutputMessages per aligner output received on every output topic, in order
        (the k-th message of each topic belongs to the k-th output)."""
        n = min(len(v) for v in self.messages.values())
        return [OutputMessages(**{f: v[k] for f, v in self.messages.items()}) for k in range(n)]

    def outputs(self, t_offset_s: float = 0.0) -> list:
        """The AlignmentOutputs of the complete epochs (outputs.alignment_output_from_msgs)."""
        return [alignment_output_from_msgs(m, t_offset_s) for m in self.complete_epochs()]

    def status_values(self) -> dict[str, str]:
        """Key/values of the latest alignment status."""
        st = self.latest_status
        return {} if st is None else {kv.key: kv.value for kv in st.values}

    @property
    def latest_stamp_s(self) -> float:
        """Stamp of the latest estimate, s (-inf before the first)."""
        m = self.messages["misalignment"]
        return C.stamp_to_s(m[-1].header.stamp) if m else -math.inf


def _input_types() -> dict[str, type]:
    from nav_msgs.msg import Odometry
    from sensor_msgs.msg import Imu, NavSatFix

    return {SLAVE_IMU: Imu, MASTER_ODOMETRY: Odometry, MASTER_FIX: NavSatFix, MASTER_IMU: Imu}
