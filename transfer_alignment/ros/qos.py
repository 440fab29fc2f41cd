"""QoS profiles of the graph, after REP-2003 (sensor data).

- Inputs (``master/*``, ``slave/imu`` subscriptions): the sensor-data profile, best effort,
  volatile, with a keep-last depth of 200 (1 s at 200 Hz) instead of 5 so that bursts of a
  busy executor are absorbed.  A best-effort reader matches both reliable and best-effort
  writers, so every driver connects.
- Inputs published by the project's own bridges and replay: reliable (system default,
  REP-2003's advice for drivers), keep-last 200: any subscriber matches, and reliable ones
  (recorders) lose nothing.
- Outputs (estimates, status, slave solution, ``/diagnostics``): reliable, transient local,
  keep-last 50 (5 s of 10 Hz estimates for a slow reader).  Transient local so that a
  reader that matches a (re)started node late, as a recorder does with a node started again,
  still gets its first outputs; volatile readers match as well.
"""
from __future__ import annotations

from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy,
                       qos_profile_sensor_data)

from .node_params import SENSOR_DEPTH

#: Keep-last depth of the outputs.
OUTPUT_DEPTH = 50


def input_qos(depth: int = SENSOR_DEPTH) -> QoSProfile:
    """Subscriptions to sensor inputs: qos_profile_sensor_data (best effort, volatile) with
    keep-last ``depth``."""
    s = qos_profile_sensor_data
    return QoSProfile(history=s.history, depth=depth, reliability=s.reliability,
                      durability=s.durability)


def sensor_publisher_qos(depth: int = SENSOR_DEPTH) -> QoSProfile:
    """Publishers of sensor streams (bridges, replay): reliable, volatile, keep-last ``depth``."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)


def output_qos(depth: int = OUTPUT_DEPTH) -> QoSProfile:
    """Publishers of the outputs: reliable, transient local, keep-last ``depth``."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)
