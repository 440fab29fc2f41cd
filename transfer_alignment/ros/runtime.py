"""Running one node as a process: rclpy start-up, the executor, refused parameters, shutdown.

The executor is driven by ``spin_once`` in a loop until the context shuts down: the
EventsExecutor of these rclpy builds (7.1, PyPI wheels) never runs a callback inside
``spin()`` and ignores signals there, while ``spin_once`` works (measured).

``run_node`` returns the process exit code: 0 after a clean shutdown (SIGINT or SIGTERM: rclpy's
signal handlers shut the context down and the executor returns), 2 when the node refuses a
parameter at start-up (the message, naming the parameter, on stderr).
"""
from __future__ import annotations

import gc
import sys
from typing import Callable, Sequence

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node

from transfer_alignment.align.params import Param, ParameterError

#: Every node's executor choice (the bench measures both).
EXECUTOR_PARAMETER = Param(
    "executor", "events", "str", "executor that runs the node: rclpy.experimental's "
    "EventsExecutor or the SingleThreadedExecutor", choices=("events", "single_threaded"))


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


def spin(executor, context, timeout_s: float = 0.1) -> None:
    """Run ``executor`` until ``context`` shuts down (module docstring)."""
    while spin_once(executor, context, timeout_s):
        pass


def run_node(make_node: Callable[[], Node], name: str,
             args: Sequence[str] | None = None) -> int:
    """Initialise rclpy with ``args`` (sys.argv if None), build the node, spin it until
    shutdown; the exit code (module docstring).  ``name`` prefixes start-up errors."""
    rclpy.init(args=list(sys.argv if args is None else args))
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
        try:
            spin(executor, node.context)
        except (KeyboardInterrupt, ExternalShutdownException):
            pass
        finally:
            executor.shutdown()
            node.destroy_node()
        return 0
    finally:
        rclpy.try_shutdown()
