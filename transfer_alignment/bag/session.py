"""An rclpy context for the bag commands that stops cleanly on Ctrl-C and SIGTERM.

rclpy's own handlers would shut the context down in the middle of a callback; here SIGINT and
SIGTERM only set :attr:`RosSession.stop`, the command's loop ends, and its ``finally`` closes
the bag before the context goes.  The previous handlers come back on exit.
"""
from __future__ import annotations

import signal
import threading
from contextlib import contextmanager
from typing import Iterator, Sequence


class RosSession:
    """``context``: the rclpy Context; ``stop``: a threading.Event set by SIGINT / SIGTERM;
    ``signal_name``: the name of the signal that set it."""

    def __init__(self, context):
        self.context = context
        self.stop = threading.Event()
        self.signal_name = ""
        self.nodes: list = []

    def node(self, name: str, **kwargs):
        """An rclpy node on this context (destroyed with the session)."""
        from rclpy.node import Node

        node = Node(name, context=self.context, **kwargs)
        self.nodes.append(node)
        return node


@contextmanager
def ros_session(ros_args: Sequence[str] = ()) -> Iterator[RosSession]:
    """``with ros_session(["-p", "use_sim_time:=true"]) as s``: an initialised context
    (``ros_args`` after ``--ros-args``), SIGINT / SIGTERM setting ``s.stop``."""
    import rclpy
    from rclpy.context import Context
    from rclpy.signals import SignalHandlerOptions

    context = Context()
    args = ["transfer-alignment"] + (["--ros-args", *ros_args] if ros_args else [])
    rclpy.init(args=args, context=context, signal_handler_options=SignalHandlerOptions.NO)
    session = RosSession(context)

    def on_signal(signum, _frame):
        session.signal_name = signal.Signals(signum).name
        session.stop.set()

    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield session
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
        for node in session.nodes:
            node.destroy_node()
        if context.ok():
            rclpy.shutdown(context=context)
