"""Running one node as a process: rclpy start-up, the executor, refused parameters, shutdown.

The executor is driven by ``spin_once`` in a loop until the context shuts down: the
EventsExecutor of these rclpy builds (7.1, PyPI wheels) never runs a callback inside
``spin()`` and ignores signals there, while ``spin_once`` works (measured).

``run_node`` returns the process exit code: 0 after a clean shutdown, 2 when the node refuses a
parameter at start-up (the message, naming the parameter, on stderr).  SIGINT and SIGTERM are
the node's own (not rclpy's, which shut the context down at once and lose what is still on its
way): they end the loop, then the node waits up to :data:`FLUSH_TIMEOUT_S` for its subscribers
to acknowledge everything it published, and only then goes; a recorder beside it keeps the
node's last messages.
"""
from __future__ import annotations

import gc
import signal
import sys
import threading
import time
from typing import Callable, Sequence

import rclpy
from rclpy.duration import Duration
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from transfer_alignment.align.params import ParameterError

from .node_params import EXECUTOR_PARAMETER

#: Wall seconds a stopping node waits for its reliable subscribers' acknowledgements: a
#: subscriber acknowledges on the writer's heartbeat, every 3 s by Fast DDS's default
#: (measured: up to 1.7 s after the last message).
FLUSH_TIMEOUT_S = 3.5


def make_executor(kind: str, context=None):
    """The executor named by the ``executor`` parameter."""
    if kind == "events":
        from rclpy.experimental import EventsExecutor

        return EventsExecutor(context=context)
    return SingleThreadedExecutor(context=context)


def spin_once(executor, context, timeout_s: float) -> bool:
    """One ``spin_once`` of ``executor``; False once ``context`` has shut down.  A RuntimeError
    of the executor once the shutdown has begun (a signal may cut short the message the
    executor was taking: "Unable to convert call argument") counts as the shutdown itself."""
    try:
        executor.spin_once(timeout_sec=timeout_s)
    except RuntimeError:
        if context.ok():
            raise
    return context.ok()


def flush(node: Node, timeout_s: float = FLUSH_TIMEOUT_S) -> bool:
    """Wait (at most ``timeout_s`` in all) until every reliable subscriber has acknowledged
    every message ``node`` published; False if some acknowledgement did not come in time."""
    end = time.monotonic() + timeout_s
    for publisher in node.publishers:
        left = end - time.monotonic()
        if left <= 0.0 or not publisher.wait_for_all_acked(Duration(seconds=left)):
            return False
    return True


class StopSignals:
    """``with StopSignals() as stop``: while inside, SIGINT and SIGTERM only set ``stop.event``
    (a threading.Event) and ``stop.name`` (the signal's name, "" until one came), so the loop
    that checks them ends in order; the previous handlers come back on exit."""

    def __init__(self) -> None:
        self.event = threading.Event()
        self.name = ""
        self._previous: dict = {}

    def _handle(self, signum: int, frame) -> None:
        self.name = signal.Signals(signum).name
        self.event.set()

    def __enter__(self) -> "StopSignals":
        self._previous = {sig: signal.signal(sig, self._handle)
                          for sig in (signal.SIGINT, signal.SIGTERM)}
        return self

    def __exit__(self, *exc) -> None:
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)


def run_node(make_node: Callable[[], Node], name: str,
             args: Sequence[str] | None = None) -> int:
    """Initialise rclpy with ``args`` (sys.argv if None), build the node, spin it until
    shutdown; the exit code (module docstring).  ``name`` prefixes start-up errors."""
    rclpy.init(args=list(sys.argv if args is None else args),
               signal_handler_options=SignalHandlerOptions.NO)
    try:
        try:
            node = make_node()
        except ParameterError as err:
            print(f"{name}: error: {err}", file=sys.stderr)
            return 2
        # Start-up objects (modules, the flight of a sim source) never become garbage: moved
        # out of the collector's sight, later collections stay short (latency).
        gc.collect()
        gc.freeze()
        executor = make_executor(node.get_parameter(EXECUTOR_PARAMETER.name).value)
        executor.add_node(node)
        with StopSignals() as stop:
            try:
                while not stop.event.is_set() and spin_once(executor, node.context, 0.1):
                    pass
            except ExternalShutdownException:
                pass
            finally:
                if node.context.ok() and not flush(node):
                    node.get_logger().warning(
                        f"stopping without every subscriber's acknowledgement after "
                        f"{FLUSH_TIMEOUT_S} s: a subscriber may miss the last messages")
                executor.shutdown()
                node.destroy_node()
        return 0
    finally:
        rclpy.try_shutdown()
