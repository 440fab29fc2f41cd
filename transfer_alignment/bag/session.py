"""An rclpy context for the bag commands that stops cleanly on Ctrl-C and SIGTERM.

rclpy's own handlers would shut the context down in the middle of a callback; here SIGINT and
SIGTERM only set :attr:`RosSession.stop`, the command's loop ends, and its ``finally`` closes
the bag before the context goes.  The previous handlers come back on exit.
"""
from __future__ import annotations

from contextlib import contextmanager
from typing import Iterator, Sequence


class RosSession:
    """``context``: the rclpy Context; ``stop``: a threading.Event set by SIGINT / SIGTERM;
    ``signal_name``: the name of the signal that set it."""

    def __init__(self, context, signals):
        self.context = context
        self._signals = signals
        self.stop = signals.event
        self.nodes: list = []

    @property
    def signal_name(self) -> str:
        return self._signals.name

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

    from transfer_alignment.ros.runtime import StopSignals

    context = Context()
    args = ["transfer-alignment"] + (["--ros-args", *ros_args] if ros_args else [])
    rclpy.init(args=args, context=context, signal_handler_options=SignalHandlerOptions.NO)
    with StopSignals() as signals:
        session = RosSession(context, signals)
        try:
            yield session
        finally:
            for node in session.nodes:
                node.destroy_node()
            if context.ok():
                rclpy.shutdown(context=context)
