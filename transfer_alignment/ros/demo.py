"""``transfer-alignment demo``: a simulated flight through the live graph.

Starts alignment, slave_imu and master_bridge as three processes (graph.py) on a ROS domain of
their own, the master bridge driving /clock at ``rate`` times real time, shows a progress line
of the alignment state from ``alignment/status``, and when the flight has been played prints
the final estimates against the simulated truth (eval/run.estimate_table) and what the
alignment node received.  Ctrl-C or the end of the flight stops every node (SIGINT, then
SIGKILL); none outlives the command.
"""
from __future__ import annotations

import os
import sys
import tempfile
import time
from typing import Any

import numpy as np

#: Wall seconds allowed beyond the flight's duration / rate (start-up, simulation, slack).
_SLACK_S = 60.0


def default_domain_id() -> int:
    """ROS_DOMAIN_ID from the environment, else one derived from the pid (0-101)."""
    return int(os.environ.get("ROS_DOMAIN_ID") or os.getpid() % 102)


def _progress(values: dict[str, str], t_s: float, duration_s: float, state: str) -> str:
    std = values.get("misalignment_std_enu_arcmin", "")
    return (f"\r[{t_s:6.1f} / {duration_s:.0f} s] {state:<13} xi {values.get('xi', '-'):>8}  "
            f"misalignment std ENU {std} arcmin   ")


def received_table(values: dict[str, str], published: dict[str, np.ndarray],
                   t_last_s: float) -> str:
    """What the alignment node received of what the bridges published (stamps per topic, s),
    from its last status, which counts everything stamped before its own stamp ``t_last_s``."""
    lines = [f"{'input':<18}{'published':>10}{'received':>10}{'rejected':>10}{'lost':>8}"]
    for topic, stamps in published.items():
        got = int(values.get(f"{topic} received", 0))
        rejected = int(values.get(f"{topic} rejected", 0))
        lost = max(int(np.sum(stamps < t_last_s - 1e-6)) - got, 0)
        lines.append(f"{topic:<18}{len(stamps):>10}{got:>10}{rejected:>10}{lost:>8}")
    return "\n".join(lines)


def run_demo(scenario: str = "short", seed: int | None = None, rate: float = 5.0,
             params_file: str | None = None, overrides: dict[str, Any] | None = None,
             domain_id: int | None = None) -> int:
    """The demo (module docstring); the exit code."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions

    from transfer_alignment.eval.run import estimate_table
    from transfer_alignment.sim import load_scenario, simulate

    from .graph import Graph, GraphRecorder, graph_env, node_command, sim_graph_params
    from .runtime import StopSignals, spin_once
    from .sources import SimSource

    start_time_s = next(p.default for p in SimSource.parameters("master")
                        if p.name == "start_time_s")
    sc = load_scenario(scenario)
    print(f"simulating '{scenario}' for the comparison with the truth ...", file=sys.stderr)
    flight = simulate(sc, seed=seed)
    duration_s = float(flight.slave.t[-1] - flight.slave.t[0])
    domain = default_domain_id() if domain_id is None else domain_id
    params = sim_graph_params(flight, scenario, -1 if seed is None else seed, rate,
                              alignment=overrides)
    commands = {n: node_command(n, p, params_file if n == "alignment" else None)
                for n, p in params.items()}
    env = graph_env(domain)
    log_dir = tempfile.mkdtemp(prefix="transfer_alignment_demo_")
    env.setdefault("ROS_LOG_DIR", log_dir)
    os.environ.update({k: env[k] for k in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE",
                                            "HOME", "ROS_LOG_DIR")})
    print(f"live graph on ROS_DOMAIN_ID {domain} at {rate:g}x real time; node logs in "
          f"{log_dir}", file=sys.stderr)
    graph = Graph(commands, env, log_dir)
    context = None
    try:
        graph.start()
        context = rclpy.Context()
        rclpy.init(context=context, args=[], signal_handler_options=SignalHandlerOptions.NO)
        recorder = GraphRecorder("demo_recorder", context=context)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(recorder)
        with StopSignals() as stop:  # Ctrl-C ends the loop, not a callback
            t_end = start_time_s + float(flight.slave.t[-1])
            deadline = time.monotonic() + duration_s / rate + _SLACK_S
            shown = 0.0
            while recorder.latest_stamp_s < t_end - 0.15:
                if not spin_once(executor, context, 0.05) or stop.event.is_set():
                    raise KeyboardInterrupt
                exited = graph.exited()
                if exited:
                    name, rc = next(iter(exited.items()))
                    print(f"\nerror: node {name} ended with code {rc}:\n"
                          f"{graph.log(name)[-2000:]}", file=sys.stderr)
                    return 2 if rc == 2 else 1
                if time.monotonic() > deadline:
                    print("\nerror: the flight did not finish in time", file=sys.stderr)
                    return 1
                if time.monotonic() - shown > 0.5 and recorder.latest_status is not None:
                    shown = time.monotonic()
                    t = recorder.latest_stamp_s - start_time_s
                    sys.stderr.write(_progress(recorder.status_values(), max(t, 0.0), duration_s,
                                               recorder.latest_status.message))
                    sys.stderr.flush()
            end = time.monotonic() + 0.5
            while time.monotonic() < end:  # the last messages of every output topic
                if not spin_once(executor, context, 0.05) or stop.event.is_set():
                    raise KeyboardInterrupt
        sys.stderr.write("\n")
        outputs = recorder.outputs(start_time_s)
        if not outputs:
            print("error: no alignment output received", file=sys.stderr)
            return 1
        print(f"live graph: {len(outputs)} alignment outputs over {duration_s:.0f} s of "
              f"flight, filter {outputs[-1].diagnostics.get('filter', '?')}")
        print(estimate_table(outputs, flight))
        m = flight.master.stamp
        print(received_table(recorder.status_values(),
                             {"slave/imu": flight.slave.t, "master/odometry": m,
                              "master/fix": m, "master/imu": m}, outputs[-1].t))
        return 0
    except KeyboardInterrupt:
        sys.stderr.write("\ninterrupted; stopping the graph\n")
        return 130
    finally:
        codes = graph.stop()
        if context is not None:
            rclpy.try_shutdown(context=context)
        bad = {n: c for n, c in codes.items() if c not in (0, None)}
        if bad:
            print(f"node exit codes: {bad}", file=sys.stderr)
