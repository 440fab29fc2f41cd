"""The master bridge node: the master SINS into the graph as ``master/odometry``, ``master/fix``
and ``master/imu`` from the source its ``source`` parameter names (sources.py: a simulated
flight driving ``/clock``, or a vendor driver's topics converted to ENU / FLU).

    master_bridge --ros-args --params-file config/alignment.yaml [-p source:=topic]
"""
from __future__ import annotations

import sys

from .runtime import run_node
from .sources import MASTER, BridgeNode


class MasterBridge(BridgeNode):
    """Bridge of the master role."""

    def __init__(self, **kwargs):
        super().__init__("master_bridge", MASTER, **kwargs)


def main(args=None) -> int:
    return run_node(MasterBridge, "master_bridge", args)


if __name__ == "__main__":
    sys.exit(main())
