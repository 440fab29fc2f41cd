"""Start-up: the wall time of ``align-bag`` on a short bag (a new process, start-up to exit)
and of the alignment node until it is ready (its ``slave/imu`` subscription is seen by a
node of this process, which is up before), each with the numba kernel cache cold (an
empty ``NUMBA_CACHE_DIR``: the kernels compile, as they would after an install that skipped
``transfer_alignment.compile_kernels``) and warm (the cache the previous run wrote: the first
start after `make venv` or `colcon build`, which compile the kernels, and every later one).

The rows give the median and the worst of ``--repeats`` runs, wall and CPU (user + system of
the process: the figure a loaded machine disturbs least); the cold runs each get a new empty
cache.  With ``--baseline REV`` the package at that git revision (exported as
bench_align_bag.py does) runs the same rows in the same runs, alternating with the current
tree, and the last column is its CPU time over the current tree's.  Targets (issue: speed): a
first start <= 10 s, later starts <= 3 s.

    python bench/bench_startup.py [--repeats 3] [--duration 20] [--baseline REV]
"""
from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TARGETS = ("targets: first start after an install (warm: the install compiles the kernels) "
           "<= 10 s, later starts (warm) <= 3 s")
CLI = "import sys; from transfer_alignment.cli import main; sys.exit(main())"


def align_bag_s(bag: Path, out: Path, env: dict) -> tuple[float, float]:
    """(wall, CPU) time of one ``align-bag`` process on ``bag``, s."""
    from transfer_alignment.bag import make

    t0 = time.perf_counter()
    proc = subprocess.Popen([sys.executable, "-c", CLI, "align-bag", str(bag), "--output",
                             str(out), "--params-file", str(bag / make.PARAMS_FILE),
                             "--no-progress", "--overwrite"], env=env, stdout=subprocess.DEVNULL)
    _, status, ru = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t0
    if os.waitstatus_to_exitcode(status):
        raise RuntimeError(f"align-bag failed ({os.waitstatus_to_exitcode(status)})")
    return wall, ru.ru_utime + ru.ru_stime


def node_ready_s(watcher, spin, env: dict, folder: Path, timeout_s: float = 120.0
                 ) -> tuple[float, float]:
    """(wall, CPU) time from launching the alignment node (ros/graph.py, default parameters)
    until ``watcher`` sees its ``slave/imu`` subscription, s."""
    from bench_live_graph import _cpu_s

    from transfer_alignment.ros.graph import Graph, node_command
    from transfer_alignment.ros.intake import SLAVE_IMU

    topic = "/" + SLAVE_IMU
    graph = Graph({"alignment": node_command("alignment", {})}, env, folder)
    t0 = time.perf_counter()
    try:
        graph.start()
        while watcher.count_subscribers(topic) < 1:
            spin.spin_once(timeout_sec=0.005)
            if graph.exited():
                raise RuntimeError("the node ended:\n" + graph.log("alignment")[-2000:])
            if time.perf_counter() - t0 > timeout_s:
                raise RuntimeError(f"the node was not ready after {timeout_s:g} s")
        return time.perf_counter() - t0, _cpu_s(graph.pid("alignment"))
    finally:
        graph.stop()
        while watcher.count_subscribers(topic) > 0:   # gone before the next run
            spin.spin_once(timeout_sec=0.05)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--duration", type=float, default=20.0,
                        help="flight seconds of the align-bag bag")
    parser.add_argument("--domain", type=int, default=int(os.environ.get("ROS_DOMAIN_ID")
                                                          or os.getpid() % 102))
    parser.add_argument("--baseline", default=None, help="git revision to compare against")
    args = parser.parse_args(argv)
    os.environ.setdefault("HOME", "/tmp")
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node

    from transfer_alignment.bag import make
    from transfer_alignment.ros.graph import graph_env

    rows: dict[str, list[tuple[float, float]]] = {}
    with tempfile.TemporaryDirectory(prefix="bench_startup_") as tmp:
        tmp = Path(tmp)
        env = graph_env(args.domain)
        env["ROS_LOG_DIR"] = str(tmp / "log")
        bag, _, count = make.make_bag({"extends": "short", "name": "bench",
                                       "duration_s": args.duration,
                                       "align_duration_s": args.duration}, None, tmp / "bag")
        trees = {"": ROOT}
        if args.baseline:
            from bench_align_bag import export

            trees = {"": ROOT, f" ({args.baseline})": export(args.baseline, tmp / "baseline")}
        os.environ.update({k: env[k] for k in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE",
                                                "ROS_LOG_DIR", "HOME")})
        # The children start here: a `-c` or `-m` child puts its working directory first on
        # sys.path, which would shadow the tree given on PYTHONPATH with the one started from.
        os.chdir(tmp)
        context = rclpy.Context()
        rclpy.init(context=context, args=[])
        watcher = Node("bench_startup", context=context)
        spin = SingleThreadedExecutor(context=context)
        spin.add_node(watcher)
        try:
            for k in range(args.repeats):
                for cache in ("cold", "warm"):
                    for label, tree in trees.items():
                        run_env = dict(env, NUMBA_CACHE_DIR=str(tmp / f"cache{k}{label}"),
                                       PYTHONPATH=str(tree))
                        for what, fn in (
                                ("align-bag", lambda: align_bag_s(bag, tmp / "out", run_env)),
                                ("alignment node ready", lambda: node_ready_s(
                                    watcher, spin, run_env, tmp / "log"))):
                            if cache == "cold":     # a new empty cache for each cold row
                                subprocess.run(["rm", "-rf", run_env["NUMBA_CACHE_DIR"]],
                                               check=True)
                            name = f"{what}, {cache} cache{label}"
                            row = rows.setdefault(name, [])
                            row.append(fn())
                            print(f"  {name}: {row[-1][0]:.2f} s wall, {row[-1][1]:.2f} s CPU",
                                  file=sys.stderr, flush=True)
        finally:
            rclpy.try_shutdown(context=context)
    print(f"start-up, wall s over {args.repeats} runs (align-bag: {count} messages, "
          f"{args.duration:g} s of flight); {TARGETS}")
    print(f"{'':<46}{'wall s':>8}{'worst':>8}{'CPU s':>8}{'worst':>8}"
          + (f"{'baseline CPU / CPU':>20}" if args.baseline else ""))
    cpu_of = {name: statistics.median(c for _, c in values) for name, values in rows.items()}
    for name, values in rows.items():
        wall, cpu = zip(*values)
        base = f"{name} ({args.baseline})"
        ratio = f"{cpu_of[base] / cpu_of[name]:19.2f}x" if base in cpu_of else ""
        print(f"{name:<46}{statistics.median(wall):8.2f}{max(wall):8.2f}"
              f"{statistics.median(cpu):8.2f}{max(cpu):8.2f}{ratio}")
    print(f"load average: {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
    return 0


if __name__ == "__main__":
    sys.exit(main())
