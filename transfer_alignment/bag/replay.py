"""``replay``: a bag published through the live graph like ``ros2 bag play``.

Every selected topic gets a publisher of its recorded type with the QoS recorded in the bag
(reliable keep-last 200 when the bag has none), and its messages go out as the recorded CDR
bytes (nothing is deserialised) when their log time comes: message k at wall time
``start + (log_k - log_0) / rate`` on a monotonic clock (``time.perf_counter``).  Options:

- ``rate``: time scale (2 plays twice as fast);
- ``clock_hz``: also publish rosgraph_msgs/Clock on ``/clock`` at that rate of bag time (and
  at the first message), so nodes on ``use_sim_time`` follow the bag;
- ``start_offset_s``: skip the first seconds of the bag (log time);
- ``topics``: only these bag topics; ``remap``: {bag topic: published topic};
- ``loop``: start again at the end until stopped;
- ``wait_for_subscribers``: hold the first message until every topic's publisher has a
  subscriber (not /clock's: nodes without ``use_sim_time`` never subscribe to it);
  ``delay_s``: then wait that long.
Ctrl-C or SIGTERM stops it between two messages.
"""
from __future__ import annotations

import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Mapping, Sequence

from . import io
from .io import BagError
from .session import ros_session

CLOCK_TOPIC = "/clock"


@dataclass
class ReplayStats:
    """``published`` messages (without /clock), complete ``passes`` through the bag, the bag
    time of one pass (``span_s``), the wall time (``wall_s``), the signal that stopped it."""

    published: int
    passes: int
    span_s: float
    wall_s: float
    stopped_by: str


def _log(text: str) -> None:
    print(text, file=sys.stderr, flush=True)


def select_topics(types: Mapping[str, str], topics: Sequence[str] | None,
                  remap: Mapping[str, str]) -> dict[str, str]:
    """{bag topic: published topic} of the topics to replay (all if ``topics`` is None);
    BagError for a requested or remapped topic the bag lacks."""
    for src in remap:
        if src not in types:
            raise BagError(f"--remap {src}:={remap[src]}: the bag has no topic {src}")
    if topics is None:
        chosen = sorted(types)
    else:
        chosen = [io.resolve(t) for t in topics]
        missing = [t for t in chosen if t not in types]
        if missing:
            listing = "\n".join(f"  {t}  [{types[t]}]" for t in sorted(types))
            raise BagError(f"the bag has no {', '.join(missing)}; its topics are:\n{listing}")
    return {t: remap.get(t, t) for t in chosen}


def replay(bag: str | Path, rate: float = 1.0, loop: bool = False,
           clock_hz: float | None = None, start_offset_s: float = 0.0,
           topics: Sequence[str] | None = None, remap: Mapping[str, str] | None = None,
           wait_for_subscribers: bool = False, delay_s: float = 0.0,
           ros_args: Sequence[str] = (), log: Callable[[str], None] = _log) -> ReplayStats:
    """Publish ``bag`` through the graph (module docstring); returns when the bag (or the last
    pass) is done or on SIGINT / SIGTERM."""
    if not rate > 0.0:
        raise BagError(f"--rate must be > 0 (got {rate})")
    if clock_hz is not None and not clock_hz > 0.0:
        raise BagError(f"--clock must be > 0 Hz (got {clock_hz})")
    if not start_offset_s >= 0.0:
        raise BagError(f"--start-offset must be >= 0 s (got {start_offset_s})")
    remap = dict(remap or {})
    with io.open_bag(bag) as reader:
        types = io.topic_types(reader)
        selected = select_topics(types, topics, remap)
        classes = {}
        for topic in list(selected):
            try:
                classes[topic] = io.message_class(types[topic])
            except BagError as err:
                if topics is not None:
                    raise
                log(f"skipping {topic}: {err}")
                del selected[topic]
        if not selected:
            raise BagError(f"{bag}: no topic to replay")
        start_ns = reader.start_time + round(start_offset_s * 1e9)
        end_ns = reader.end_time
        if start_ns >= end_ns:
            raise BagError(f"--start-offset {start_offset_s} s is past the end of the bag "
                           f"({(end_ns - reader.start_time) / 1e9:.3f} s long)")
        with ros_session(ros_args) as session:
            return _play(session, reader, selected, classes, types, start_ns, end_ns, rate,
                         loop, clock_hz, wait_for_subscribers, delay_s, log)


def _play(session, reader, selected, classes, types, start_ns, end_ns, rate, loop, clock_hz,
          wait_for_subscribers, delay_s, log) -> ReplayStats:
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rosgraph_msgs.msg import Clock

    from transfer_alignment.ros.convert import stamp_from_ns
    from transfer_alignment.ros.qos import sensor_publisher_qos
    from transfer_alignment.ros.runtime import FLUSH_TIMEOUT_S, flush

    node = session.node("transfer_alignment_replay")
    stop = session.stop
    publishers = {}
    for topic, name in selected.items():
        qos = io.qos_from_bag(io.offered_qos(reader, topic), sensor_publisher_qos())
        publishers[topic] = node.create_publisher(classes[topic], name, qos)
    clock_pub = None
    if clock_hz is not None:
        clock_pub = node.create_publisher(Clock, CLOCK_TOPIC,
                                          QoSProfile(depth=1,
                                                     reliability=ReliabilityPolicy.RELIABLE))
    log(f"replaying {reader.path}: {len(selected)} topics, "
        f"{(end_ns - start_ns) / 1e9:.1f} s at rate {rate:g}"
        + (f", /clock at {clock_hz:g} Hz" if clock_pub else "") + (", looping" if loop else ""))
    for topic, name in sorted(selected.items()):
        log(f"  {topic}  [{types[topic]}]" + (f"  -> {name}" if name != topic else ""))
    if wait_for_subscribers:
        log("waiting for a subscriber on every topic ...")
        while not stop.is_set() and any(p.get_subscription_count() == 0
                                        for p in publishers.values()):
            stop.wait(0.05)
    if delay_s > 0.0:
        stop.wait(delay_s)

    published = passes = 0
    wall_start = time.perf_counter()
    period_ns = None if clock_pub is None else 1e9 / clock_hz
    scale = 1e-9 / rate
    while not stop.is_set():
        wall0 = time.perf_counter()
        tick = 0
        for topic, log_ns, raw in io.messages(reader, list(selected), start_ns=start_ns):
            if clock_pub is not None:
                while (tick_ns := start_ns + round(tick * period_ns)) <= log_ns \
                        and not stop.is_set():
                    _wait_until(wall0 + (tick_ns - start_ns) * scale, stop)
                    clock_pub.publish(Clock(clock=stamp_from_ns(tick_ns)))
                    tick += 1
            _wait_until(wall0 + (log_ns - start_ns) * scale, stop)
            if stop.is_set():
                break
            publishers[topic].publish(raw if type(raw) is bytes else bytes(raw))
            published += 1
        else:
            passes += 1
        if not loop:
            break
    wall = time.perf_counter() - wall_start
    if not flush(node):   # a reliable subscriber gets the last messages before the exit
        log(f"not every subscriber acknowledged the last messages within {FLUSH_TIMEOUT_S} s")
    stats = ReplayStats(published, passes, (end_ns - start_ns) / 1e9, wall,
                        session.signal_name)
    log(f"published {published} messages in {wall:.1f} s ({passes} complete "
        f"pass{'es' if passes != 1 else ''})" + (f"; stopped by {session.signal_name}"
                                                  if session.signal_name else ""))
    return stats


def _wait_until(t_wall: float, stop) -> None:
    """Sleep until ``time.perf_counter()`` reaches ``t_wall`` (or ``stop`` is set)."""
    dt = t_wall - time.perf_counter()
    if dt > 0.0:
        stop.wait(dt)
