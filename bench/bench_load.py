"""Load of the live graph in real time: does the alignment node keep up?

1. One alignment node against a 1 kHz slave IMU (and a 50 Hz master).
2. N alignment nodes, each in its own namespace (``-r __ns:=/a<i>``, inputs remapped to the
   one master and slave), against one master at 200 Hz (odometry, fix and IMU at 200 Hz) and a
   200 Hz slave: how many keep up with no message lost.

The bridges are wall-clock paced from one scheduled start (as bench_live_graph.py), so every
stamp is the wall-clock time of validity of its sample.  Per alignment node: ``lost``, the
input messages the bridges published with stamps before the node's last estimate that its
intake did not count (its status' input counters); ``lag p99``, the estimate's publication
(DDS source timestamp) minus its slave stamp; ``CPU``, the node's CPU time over the flight
(bench_live_graph._cpu_s), percent of one core.  A node keeps up when it lost nothing and published every
epoch (one estimate per 0.1 s of flight).

    python bench/bench_load.py [--duration 20] [--nodes 1 2 4 6 8] [--slave-hz 1000]
"""
from __future__ import annotations

import argparse
import math
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from bench_live_graph import _cpu_s

INPUTS = ("slave/imu", "master/odometry", "master/fix", "master/imu")


def _scenario(folder: Path, duration_s: float, slave_hz: float, master_hz: float) -> Path:
    path = folder / f"load_{slave_hz:g}_{master_hz:g}.yaml"
    path.write_text(f"extends: short\nname: load\nduration_s: {duration_s}\n"
                    f"align_duration_s: {duration_s}\nrates:\n  slave_imu_hz: {slave_hz}\n"
                    f"  master_imu_hz: {master_hz}\n  master_nav_hz: {master_hz}\n")
    return path


def run_graph(n_nodes: int, slave_hz: float, master_hz: float, duration_s: float,
              domain_id: int) -> list[dict]:
    """One real-time run with ``n_nodes`` alignment nodes; one result row per node."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

    from transfer_alignment.ros import convert as C
    from transfer_alignment.ros.graph import Graph, graph_env, node_command, sim_graph_params
    from transfer_alignment.ros.outputs import OUTPUT_TOPICS
    from transfer_alignment.ros.sources import load_flight

    folder = Path(tempfile.mkdtemp(prefix="bench_load_"))
    scenario = str(_scenario(folder, duration_s, slave_hz, master_hz))
    flight = load_flight({"scenario": scenario, "seed": -1, "group": 0})
    start_s = math.ceil(time.time() + 12.0 + 2.5 * n_nodes)
    bridges = {"publish_clock": False, "follow_clock": False, "start_time_s": float(start_s),
               "wait_for_subscribers": n_nodes, "tick_hz": 1000.0}
    params = sim_graph_params(flight, scenario, -1, 1.0, bridges=bridges,
                              alignment={"use_sim_time": False})
    env = graph_env(domain_id)
    env["ROS_LOG_DIR"] = str(folder)
    os.environ.update({k: env[k] for k in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE",
                                            "ROS_LOG_DIR", "HOME")})
    remaps = [a for t in INPUTS for a in ("-r", f"{t}:=/{t}")]
    names = [f"a{i}" for i in range(n_nodes)]
    graphs = [Graph({n: node_command(n, params[n]) for n in ("slave_imu", "master_bridge")},
                    env, folder / "bridges")]
    graphs += [Graph({"alignment": node_command("alignment", params["alignment"])
                      + ["-r", f"__ns:=/{name}", *remaps]}, env, folder / name)
               for name in names]
    context = rclpy.Context()
    rclpy.init(context=context, args=[])
    node = Node("bench_load", context=context)
    qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                     reliability=ReliabilityPolicy.RELIABLE)
    published = {name: {} for name in names}
    status = {name: None for name in names}
    for name in names:
        def on_estimate(msg, info, store=published[name]):
            store[C.stamp_to_ns(msg.header.stamp)] = info["source_timestamp"]

        def on_status(msg, name=name):
            if any(kv.key == "stamp_s" for kv in msg.values):
                status[name] = msg

        topic, kind = OUTPUT_TOPICS["misalignment"]
        node.create_subscription(kind, f"/{name}/{topic}", on_estimate, qos)
        topic, kind = OUTPUT_TOPICS["status"]
        node.create_subscription(kind, f"/{name}/{topic}", on_status, qos)
    spin = SingleThreadedExecutor(context=context)
    spin.add_node(node)
    cpu: dict[str, dict] = {name: {} for name in names}
    try:
        for g in graphs[1:] + graphs[:1]:       # the consumers first
            g.start()
        t_first, t_end = start_s + 2.0, start_s + duration_s
        while time.time() < t_end + 1.5:
            spin.spin_once(timeout_sec=0.05)
            for g in graphs:
                if g.exited():
                    raise RuntimeError(f"a node ended: {g.exited()}")
            for name, g in zip(names, graphs[1:]):
                for key, t in (("0", t_first), ("1", t_end)):
                    if f"t{key}" not in cpu[name] and time.time() >= t:
                        cpu[name][f"t{key}"] = time.time()
                        cpu[name][f"c{key}"] = _cpu_s(g.pid("alignment"))
    finally:
        for g in graphs:
            g.stop()
        rclpy.try_shutdown(context=context)
    rows = []
    expected_epochs = int((duration_s - 0.05) * 10)
    for name in names:
        est = published[name]
        stamps = np.array(sorted(est))
        lag_ms = (np.array([est[s] for s in stamps]) - stamps) * 1e-6
        values = {kv.key: kv.value for kv in status[name].values} if status[name] else {}
        t_last = (stamps[-1] - start_s * 1_000_000_000) * 1e-9 if len(stamps) else -1.0
        before = {"slave/imu": int(np.sum(flight.slave.t < t_last - 1e-6)),
                  **{t: int(np.sum(flight.master.stamp < t_last - 1e-6)) for t in INPUTS[1:]}}
        lost = sum(max(n - int(values.get(f"{t} received", 0)), 0) for t, n in before.items())
        c = cpu[name]
        rows.append({"node": name, "estimates": len(stamps), "expected": expected_epochs,
                     "lost": lost, "lag50": float(np.median(lag_ms)) if len(stamps) else math.nan,
                     "lag99": float(np.percentile(lag_ms, 99)) if len(stamps) else math.nan,
                     "cpu": 100.0 * (c["c1"] - c["c0"]) / (c["t1"] - c["t0"]) if "c1" in c
                     else math.nan})
    return rows


def _print(title: str, rows: list[dict]) -> None:
    print(title)
    print(f"  {'node':<6}{'estimates':>10}{'of':>6}{'lost':>7}{'lag p50 ms':>12}{'p99':>8}"
          f"{'CPU %':>8}")
    for r in rows:
        print(f"  {r['node']:<6}{r['estimates']:>10}{r['expected']:>6}{r['lost']:>7}"
              f"{r['lag50']:>12.2f}{r['lag99']:>8.2f}{r['cpu']:>8.1f}")


def _keeps_up(r: dict) -> bool:
    return r["lost"] == 0 and r["estimates"] >= r["expected"]


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--duration", type=float, default=20.0, help="flight seconds per run")
    parser.add_argument("--slave-hz", type=float, default=1000.0)
    parser.add_argument("--nodes", type=int, nargs="+", default=[1, 2, 4, 6, 8])
    parser.add_argument("--domain", type=int, default=int(os.environ.get("ROS_DOMAIN_ID")
                                                          or os.getpid() % 102))
    args = parser.parse_args(argv)
    os.environ.setdefault("HOME", "/tmp")
    print(f"{os.cpu_count()} cores, {args.duration:g} s flights in real time", flush=True)
    rows = run_graph(1, args.slave_hz, 50.0, args.duration, args.domain)
    _print(f"1. one alignment node, {args.slave_hz:g} Hz slave IMU, 50 Hz master: "
           f"{'keeps up' if _keeps_up(rows[0]) else 'does NOT keep up'}", rows)
    summary = []
    for n in args.nodes:
        rows = run_graph(n, 200.0, 200.0, args.duration, args.domain)
        ok = sum(map(_keeps_up, rows))
        summary.append((n, ok, os.getloadavg()[0]))
        _print(f"2. {n} alignment node(s) in namespaces, one master at 200 Hz, 200 Hz slave: "
               f"{ok} of {n} keep up", rows)
        sys.stdout.flush()
    print("summary: nodes -> nodes keeping up with no message lost (load average)")
    for n, ok, load in summary:
        print(f"  {n:>3} -> {ok:>3}   ({load:.2f})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
