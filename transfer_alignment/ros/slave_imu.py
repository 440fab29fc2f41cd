"""The slave IMU node: the slave IMU into the graph as ``slave/imu`` from the source its
``source`` parameter names (sources.py: the same simulated flight as the master bridge,
following its ``/clock``, or a driver's Imu converted to FLU and rotated into the slave body).

    slave_imu --ros-args --params-file config/alignment.yaml [-p source:=topic]
"""
from __future__ import annotations

import sys

from .runtime import run_node
from .sources import SLAVE, BridgeNode


class SlaveImu(BridgeNode):
    """Bridge of the slave role."""

    def __init__(self, **kwargs):
        super().__init__("slave_imu", SLAVE, **kwargs)


def main(args=None) -> int:
    return run_node(SlaveImu, "slave_imu", args)


if __name__ == "__main__":
    sys.exit(main())
