"""``record``: subscribe to topics of the live graph and write what arrives into a new bag.

- Topics: the names given (relative ones under '/'), or every topic of the graph but
  ``/rosout`` and ``/parameter_events``; the graph is scanned every 0.5 s, so a topic whose
  publisher starts later is picked up then.  Its type is the one the graph advertises (it must
  be a ROS 2 Jazzy type that rosbags knows, for the bag's metadata).
- Subscriptions are raw (``raw=True``): the CDR bytes go straight into the bag, log time = the
  node clock at reception (``-p use_sim_time:=true`` through ``ros_args`` follows /clock).
- QoS: reliable when every publisher is reliable (then nothing is lost on the way), best
  effort otherwise; transient local when every publisher is; keep-last 1000.  The first
  publisher's QoS is recorded as the topic's offered profile (replay uses it).
- Ctrl-C or SIGTERM: the spin loop ends, messages already delivered to the node are taken and
  written, and the bag is closed (index and metadata.yaml), so no message received is lost.
"""
from __future__ import annotations

import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Sequence

from . import io
from .io import BagError
from .session import ros_session

#: Topics left out when recording everything.
EXCLUDED = ("/rosout", "/parameter_events")
SCAN_PERIOD_S = 0.5
DEPTH = 1000
#: After a stop, the longest time spent taking messages already delivered, s.
DRAIN_S = 1.0


@dataclass
class RecordStats:
    """``messages`` written per topic, the wall time, the signal that stopped the recording."""

    messages: dict
    wall_s: float
    stopped_by: str


def _log(text: str) -> None:
    print(text, file=sys.stderr, flush=True)


def subscription_qos(publisher_profiles: Sequence):
    """The QoS that matches every publisher in ``publisher_profiles`` (rclpy QoSProfiles) and
    loses nothing from reliable ones (module docstring)."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    reliable = bool(publisher_profiles) and all(
        p.reliability == ReliabilityPolicy.RELIABLE for p in publisher_profiles)
    latched = bool(publisher_profiles) and all(
        p.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in publisher_profiles)
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=DEPTH,
                      reliability=ReliabilityPolicy.RELIABLE if reliable
                      else ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if latched
                      else DurabilityPolicy.VOLATILE)


def record(output: str | Path, topics: Sequence[str] | None = None, storage: str = "mcap",
           overwrite: bool = False, ros_args: Sequence[str] = (),
           log: Callable[[str], None] = _log, duration_s: float | None = None) -> RecordStats:
    """Record ``topics`` (all if None or empty) into the new bag ``output`` until SIGINT /
    SIGTERM (or ``duration_s`` of wall time); module docstring."""
    wanted = [io.resolve(t) for t in topics] if topics else None
    out = io.prepare_output(output, overwrite)
    with ros_session(ros_args) as session:
        node = session.node("transfer_alignment_record")
        counts: dict[str, int] = {}
        skipped: set[str] = set()
        t0 = time.perf_counter()
        with io.BagWriter(out, storage) as bag:
            clock = node.get_clock()

            def subscribe(topic: str, msgtype: str) -> None:
                try:
                    cls = io.message_class(msgtype)
                    profiles = [i.qos_profile for i in node.get_publishers_info_by_topic(topic)]
                    conn = bag.add_topic(topic, msgtype, profiles[0] if profiles else None)
                except BagError as err:
                    skipped.add(topic)
                    log(f"not recording {topic}: {err}")
                    return
                counts[topic] = 0

                def on_message(raw: bytes, conn=conn, topic=topic) -> None:
                    bag.write_raw(conn, clock.now().nanoseconds, raw)
                    counts[topic] += 1

                node.create_subscription(cls, topic, on_message, subscription_qos(profiles),
                                         raw=True)
                log(f"recording {topic}  [{msgtype}]")

            def scan() -> None:
                for topic, type_names in node.get_topic_names_and_types():
                    if topic in counts or topic in skipped or not type_names:
                        continue
                    if wanted is None and topic in EXCLUDED:
                        continue
                    if wanted is None or topic in wanted:
                        subscribe(topic, type_names[0])

            from rclpy.executors import SingleThreadedExecutor

            executor = SingleThreadedExecutor(context=session.context)
            executor.add_node(node)
            log(f"recording to {out} ({storage}); "
                + ("all topics" if wanted is None else ", ".join(wanted))
                + "; Ctrl-C to stop")
            next_scan = 0.0
            try:
                while not session.stop.is_set():
                    now = time.perf_counter()
                    if now >= next_scan:
                        scan()
                        next_scan = now + SCAN_PERIOD_S
                    if duration_s is not None and now - t0 >= duration_s:
                        break
                    executor.spin_once(timeout_sec=0.05)
                _drain(executor, counts)
            finally:
                executor.remove_node(node)
                executor.shutdown(timeout_sec=0.1)
                bag.close()
    wall = time.perf_counter() - t0
    total = sum(counts.values())
    log(f"wrote {total} messages on {len(counts)} topics to {out}"
        + (f" (stopped by {session.signal_name})" if session.signal_name else ""))
    return RecordStats(counts, wall, session.signal_name)


def _drain(executor, counts: dict) -> None:
    """Take and write what the subscriptions already hold (until a pass brings nothing, at most
    :data:`DRAIN_S`)."""
    t_end = time.perf_counter() + DRAIN_S
    while time.perf_counter() < t_end:
        before = sum(counts.values())
        for _ in range(100):
            executor.spin_once(timeout_sec=0.0)
        if sum(counts.values()) == before:
            executor.spin_once(timeout_sec=0.02)
            if sum(counts.values()) == before:
                return
