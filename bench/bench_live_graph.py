"""The live graph in real time (200 Hz slave IMU, 50 Hz master): the alignment node's CPU share
of one core, the latency from a slave stamp to the publication of the estimate it produced
(median, p99), and the messages lost, with the default (SingleThreadedExecutor) and the events
executor.

The three nodes run as processes (ros/graph.py) on the short flight cut to ``--duration`` s,
both bridges wall-clock paced from one scheduled start, so every stamp is the wall-clock time
of validity of its sample.  Publication times are the DDS source timestamps of the messages
(the writer's clock, the same machine).  Columns:

- ``stamp->pub``: estimate publication minus its slave stamp (the figure of the targets); it
  includes the bridges' pacing (a sample goes out at the first tick of their 200 Hz timer at
  or after its stamp) and the transport to the node;
- ``input->pub``: estimate publication minus the publication of the later of the two inputs
  that complete its epoch (the slave sample and the master fix at the same stamp): the node's
  own share (one transport hop in, intake, aligner epoch, building and publishing);
- ``stamp->input``: the later input's publication minus the stamp (the bridges' pacing at
  ``--tick-hz``, not the node's);
- ``CPU``: the node's CPU time (all threads, the scheduler's account) over the flight / wall
  time, percent of one core;
- ``lost``: messages the bridges published with stamps before the last estimate's that the
  node did not receive (its input counters, which come with that estimate's status);
- ``RSS``: the node's resident set (VmRSS of /proc/<pid>/status, sampled every
  ``--rss-period`` s): the first sample after ``--rss-warmup`` s of flight, the last, the
  maximum, and the least-squares slope over the samples after the warm-up, MB per hour (the
  memory check of a long run: ``--duration 3600``).

With ``--baseline REV`` the alignment node of git revision REV (exported with ``git archive``,
bench_align_bag.export; the bridges stay the current tree's) runs too, alternating with the
current one ``--repeats`` times, and the table ends with the medians of each and their
ratios: the comparison a shared, loaded machine allows.

    python bench/bench_live_graph.py [--duration 60] [--executors single_threaded events]
                                     [--baseline REV] [--repeats 2]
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

TARGETS = "targets: no message lost, p99 stamp->pub < 5 ms, CPU < 25 % of a core"
STARTUP_S = 15.0  # wall seconds between launching the nodes and the scheduled start


def _cpu_s(pid: int) -> float:
    """CPU time of a process (all its threads), s: the scheduler's account of the time on a
    CPU (/proc/<pid>/task/*/schedstat, ns), which unlike the tick-sampled user + system time
    of /proc/<pid>/stat counts short wake-ups exactly."""
    total = 0
    for task in Path(f"/proc/{pid}/task").iterdir():
        try:
            total += int((task / "schedstat").read_text().split()[0])
        except OSError:           # a thread that has just ended
            pass
    return total * 1e-9


def _rss_mb(pid: int) -> float:
    """Resident set size of a process (VmRSS), MB."""
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0
    raise RuntimeError(f"no VmRSS for process {pid}")


def rss_summary(t_s: np.ndarray, rss_mb: np.ndarray, warmup_s: float) -> dict:
    """First (after ``warmup_s``), last and max of the RSS samples ``rss_mb`` at flight times
    ``t_s``, their least-squares slope (MB per hour) and the last relative to the first (%)."""
    keep = t_s >= warmup_s
    t, r = t_s[keep], rss_mb[keep]
    if len(t) < 2:
        return {}
    slope = float(np.polyfit(t, r, 1)[0]) * 3600.0
    return {"rss_first": float(r[0]), "rss_last": float(r[-1]), "rss_max": float(r.max()),
            "rss_slope": slope, "rss_change": 100.0 * (r[-1] / r[0] - 1.0)}


def _scenario(duration_s: float, folder: Path) -> Path:
    path = folder / "bench_flight.yaml"
    path.write_text(f"extends: short\nname: bench\nduration_s: {duration_s}\n"
                    f"align_duration_s: {duration_s}\n")
    return path


def run_once(executor: str, duration_s: float, domain_id: int, tick_hz: float,
             rss_period_s: float = 10.0, rss_warmup_s: float = 30.0,
             startup_s: float = STARTUP_S, tree: Path | None = None) -> dict:
    """One real-time run of the graph with the alignment node on ``executor`` (the RSS
    sampled every ``rss_period_s``, each sample also on stderr); ``tree``: the package tree
    the alignment node runs from (None: the current one)."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

    from transfer_alignment.ros import convert as C
    from transfer_alignment.ros.graph import Graph, graph_env, node_command, sim_graph_params
    from transfer_alignment.ros.intake import INPUT_TOPICS
    from transfer_alignment.ros.outputs import OUTPUT_TOPICS
    from transfer_alignment.ros.sources import ROLE_TOPICS, load_flight

    folder = Path(tempfile.mkdtemp(prefix="bench_live_graph_"))
    scenario = str(_scenario(duration_s, folder))
    flight = load_flight({"scenario": scenario, "seed": -1, "group": 0})
    start_s = math.ceil(time.time() + startup_s)
    bridges = {"publish_clock": False, "follow_clock": False, "start_time_s": float(start_s),
               "wait_for_subscribers": 2, "tick_hz": tick_hz}
    params = sim_graph_params(flight, scenario, -1, 1.0, bridges=bridges,
                              alignment={"use_sim_time": False, "executor": executor})
    env = graph_env(domain_id)
    env["ROS_LOG_DIR"] = str(folder)
    os.environ.update({k: env[k] for k in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE",
                                            "ROS_LOG_DIR", "HOME")})
    commands = {n: node_command(n, p) for n, p in params.items()}
    if tree is not None:
        commands["alignment"] = ["env", f"PYTHONPATH={tree}", *commands["alignment"]]
    graph = Graph(commands, env, folder)
    context = rclpy.Context()
    rclpy.init(context=context, args=[])
    node = Node("bench_recorder", context=context)
    qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                     reliability=ReliabilityPolicy.RELIABLE)
    published: dict[str, dict[int, int]] = {t: {} for t in (*INPUT_TOPICS, "estimate")}
    status = [None]  # the latest status (an hour of them would weigh on the recorder)

    def stamped(topic):
        def cb(msg, info):
            published[topic][C.stamp_to_ns(msg.header.stamp)] = info["source_timestamp"]
        return cb

    types = {topic: kind for role in ROLE_TOPICS.values() for topic, kind in role.values()}
    for topic in INPUT_TOPICS:
        node.create_subscription(types[topic], topic, stamped(topic), qos)
    mis_topic, mis_type = OUTPUT_TOPICS["misalignment"]
    node.create_subscription(mis_type, mis_topic, stamped("estimate"), qos)
    st_topic, st_type = OUTPUT_TOPICS["status"]
    node.create_subscription(st_type, st_topic, lambda msg: status.__setitem__(0, msg), qos)
    spin = SingleThreadedExecutor(context=context)
    spin.add_node(node)
    cpu = {}
    rss: list[tuple[float, float]] = []  # (flight s, MB)
    try:
        graph.start()
        t_first = start_s + 2.0          # past the initialisation of the alignment
        t_end = start_s + duration_s
        t_rss = start_s
        while time.time() < t_end + 1.0:
            spin.spin_once(timeout_sec=0.05)
            if graph.exited():
                raise RuntimeError(f"a node ended: {graph.exited()}\n"
                                   + graph.log(next(iter(graph.exited())))[-2000:])
            if t_rss <= time.time() <= t_end:
                rss.append((time.time() - start_s, _rss_mb(graph.pid("alignment"))))
                t_rss += rss_period_s
                print(f"  t = {rss[-1][0]:7.1f} s  RSS {rss[-1][1]:7.1f} MB", file=sys.stderr,
                      flush=True)
            if "t0" not in cpu and time.time() >= t_first:
                cpu["t0"], cpu["c0"] = time.time(), _cpu_s(graph.pid("alignment"))
            if "t1" not in cpu and time.time() >= t_end:
                cpu["t1"], cpu["c1"] = time.time(), _cpu_s(graph.pid("alignment"))
    finally:
        codes = graph.stop()
        rclpy.try_shutdown(context=context)
    est = published["estimate"]
    stamps = np.array(sorted(est))
    pub = np.array([est[s] for s in stamps])
    lat_ms = (pub - stamps) * 1e-6
    slave, fix = published["slave/imu"], published["master/fix"]
    trigger = np.array([max(slave.get(s, -1), fix.get(s, -1)) for s in stamps])
    ok = trigger > 0
    own_ms = (pub - trigger)[ok] * 1e-6
    late_ms = (trigger - stamps)[ok] * 1e-6
    values = {kv.key: kv.value for kv in status[0].values} if status[0] else {}
    # The counters come with the last estimate: the messages stamped before it must all be in.
    t_last = (stamps[-1] - start_s * 1_000_000_000) * 1e-9
    before = {"slave/imu": int(np.sum(flight.slave.t < t_last - 1e-6)),
              **{t: int(np.sum(flight.master.stamp < t_last - 1e-6)) for t in INPUT_TOPICS[1:]}}
    lost = sum(max(n - int(values.get(f"{t} received", 0)), 0) for t, n in before.items())
    late_start = (slave[min(slave)] - min(slave)) * 1e-9 if slave else math.nan
    return {"executor": executor, "estimates": len(stamps),
            "p50": float(np.median(lat_ms)), "p99": float(np.percentile(lat_ms, 99)),
            "own50": float(np.median(own_ms)), "own99": float(np.percentile(own_ms, 99)),
            "late50": float(np.median(late_ms)), "late99": float(np.percentile(late_ms, 99)),
            "cpu": 100.0 * (cpu["c1"] - cpu["c0"]) / (cpu["t1"] - cpu["t0"]),
            "lost": lost, "codes": codes, "first_sample_late_s": late_start,
            **rss_summary(*np.array(rss).T, rss_warmup_s)}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--duration", type=float, default=60.0, help="flight seconds per run")
    parser.add_argument("--executors", nargs="+", default=["single_threaded", "events"])
    parser.add_argument("--tick-hz", type=float, default=1000.0,
                        help="the bridges' pacing timer, Hz (their publication granularity)")
    parser.add_argument("--rss-period", type=float, default=10.0,
                        help="RSS sampling period, s")
    parser.add_argument("--rss-warmup", type=float, default=30.0,
                        help="flight seconds before the first RSS sample of the summary")
    parser.add_argument("--startup", type=float, default=STARTUP_S,
                        help="wall seconds between launching the nodes and the scheduled start "
                             "(the bridges simulate the flight first: raise it for long ones)")
    parser.add_argument("--baseline", default=None,
                        help="git revision of a baseline alignment node to compare against")
    parser.add_argument("--repeats", type=int, default=1,
                        help="runs of each (current, baseline) per executor")
    parser.add_argument("--domain", type=int, default=int(os.environ.get("ROS_DOMAIN_ID")
                                                          or os.getpid() % 102))
    args = parser.parse_args(argv)
    os.environ.setdefault("HOME", "/tmp")
    rows = []
    trees: dict[str, Path | None] = {"current": None}
    if args.baseline:
        from bench_align_bag import export

        trees["baseline"] = export(args.baseline, Path(tempfile.mkdtemp(prefix="bench_base_")))
    for executor in args.executors:
        for k in range(args.repeats):
            for name, tree in trees.items():
                label = executor if len(trees) == 1 else f"{executor} {name}"
                print(f"running the graph for {args.duration:g} s, {label} ...",
                      file=sys.stderr, flush=True)
                rows.append({**run_once(executor, args.duration, args.domain, args.tick_hz,
                                        args.rss_period, args.rss_warmup, args.startup, tree),
                             "executor": label})
    print(f"live graph, 200 Hz slave + 50 Hz master, {args.duration:g} s real time, bridges "
          f"paced at {args.tick_hz:g} Hz; {TARGETS}")
    print(f"{'executor':<16}{'estimates':>10}{'stamp->pub':>12}{'p99':>7}{'input->pub':>12}"
          f"{'p99':>7}{'stamp->input':>14}{'p99':>7}{'CPU %':>7}{'lost':>6}")
    print(f"{'':<26}{'p50 (ms)':>12}{'':>7}{'p50 (ms)':>12}{'':>7}{'p50 (ms)':>14}")
    for r in rows:
        print(f"{r['executor']:<16}{r['estimates']:>10}{r['p50']:>12.2f}{r['p99']:>7.2f}"
              f"{r['own50']:>12.2f}{r['own99']:>7.2f}{r['late50']:>14.2f}{r['late99']:>7.2f}"
              f"{r['cpu']:>7.1f}{r['lost']:>6}")
        if r["first_sample_late_s"] > 0.05 or any(c != 0 for c in r["codes"].values()):
            print(f"  note: first sample published {r['first_sample_late_s']:.3f} s after its "
                  f"stamp; exit codes {r['codes']}")
    if args.baseline:
        print(f"medians over {args.repeats} runs; baseline {args.baseline}; ratio = baseline / "
              f"current")
        keys = ("own50", "own99", "p50", "p99", "cpu")
        print(f"{'':<24}" + "".join(f"{k:>9}" for k in ("own p50", "own p99", "p50", "p99",
                                                         "CPU %")))
        for executor in args.executors:
            med = {name: {k: float(np.median([r[k] for r in rows
                                              if r["executor"] == f"{executor} {name}"]))
                          for k in keys} for name in trees}
            for name in trees:
                print(f"{executor + ' ' + name:<24}" + "".join(f"{med[name][k]:9.2f}"
                                                               for k in keys))
            print(f"{executor + ' ratio':<24}" + "".join(
                f"{med['baseline'][k] / med['current'][k]:8.2f}x" for k in keys))
    print(f"node RSS after {args.rss_warmup:g} s, sampled every {args.rss_period:g} s; "
          f"target: flat (+-10 %) over an hour")
    print(f"{'executor':<16}{'first MB':>10}{'last MB':>10}{'max MB':>10}{'MB/h':>8}{'change %':>10}")
    for r in rows:
        if "rss_first" in r:
            print(f"{r['executor']:<16}{r['rss_first']:>10.1f}{r['rss_last']:>10.1f}"
                  f"{r['rss_max']:>10.1f}{r['rss_slope']:>8.1f}{r['rss_change']:>10.1f}")
    print(f"load average during the runs: {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
    return 0


if __name__ == "__main__":
    sys.exit(main())
