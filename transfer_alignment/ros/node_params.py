"""The node-side parameter tables and the params-file reader, without rclpy: ``align-bag``
reads the alignment node's parameters from here (bag/align.py) without loading ROS, and the
nodes declare the same tables (parameters.NodeParameters).  The aligner's own table is
align/params.py."""
from __future__ import annotations

import re
from pathlib import Path
from typing import Any

from transfer_alignment.align.params import Param
from transfer_alignment.overrides import load_yaml

#: Keep-last depth of the sensor streams: 1 s at 200 Hz.
SENSOR_DEPTH = 200

#: Parameters every rclpy node declares or reads itself; never reported as unknown.
ROS_BUILTIN = ("use_sim_time", "start_type_description_service")

#: The graph's frame names, declared by every node (the bridges publish in them, the alignment
#: node writes its outputs in them and, with ``frame_id_check`` strict, expects them on its
#: inputs).
FRAME_PARAMETERS: tuple[Param, ...] = (
    Param("world_frame", "enu", "str", "local ENU world frame: frame of slave/odometry; with "
          "frame_id_check strict, the expected header.frame_id of master/odometry (empty "
          "accepts any)"),
    Param("master_frame", "master_body", "str", "master body frame: with frame_id_check "
          "strict, the expected child_frame_id of master/odometry and frame_id of master/fix "
          "and master/imu (empty accepts any)"),
    Param("slave_frame", "slave_imu", "str", "slave IMU body frame: frame of the bias "
          "estimates, slave/odometry child and slave/fix; with frame_id_check strict, the "
          "expected frame_id of slave/imu (empty accepts any)"),
)

#: Node-only parameters of the intake (the alignment node and align-bag declare them).
INTAKE_PARAMETERS: tuple[Param, ...] = (
    *FRAME_PARAMETERS,
    Param("frame_id_check", "first_seen", "str", "input frame ids: 'first_seen' accepts the "
          "ids each input topic first carries and refuses a later change (until "
          "alignment/reset); 'strict' requires world_frame / master_frame / slave_frame",
          choices=("first_seen", "strict")),
    Param("master_ned", False, "bool", "master/odometry is NED world and FRD body, master/imu "
          "FRD (converted to ENU / FLU on intake)"),
    Param("slave_frd", False, "bool", "slave/imu is in FRD axes (converted to FLU on intake)"),
)

#: Every node's executor choice (the bench measures both).
EXECUTOR_PARAMETER = Param(
    "executor", "events", "str", "executor that runs the node: rclpy.experimental's "
    "EventsExecutor or the SingleThreadedExecutor", choices=("events", "single_threaded"))

#: The node's own parameters (beside the aligner's table).
NODE_PARAMETERS: tuple[Param, ...] = (
    *INTAKE_PARAMETERS,
    Param("diagnostics_period_s", 1.0, "float", "period of the /diagnostics array, s (node "
          "clock)", 0.01, 3600.0),
    Param("input_queue_depth", SENSOR_DEPTH, "int", "keep-last depth of each input "
          "subscription: messages a busy node can fall behind before the oldest are dropped "
          "(raise it for recordings played faster than real time)", 1, 100000),
    Param("stale_after_s", 3.0, "float", "/diagnostics reports WAITING / STALE when no "
          "alignment output came for this long, s (node clock); 0 never", 0.0, 3600.0),
    Param("shadow_filters", "", "str", "filters to run side by side with the main one on the "
          "same input stream, comma-separated (e.g. 'kf,hinf'): each publishes its estimates "
          "under alignment/<filter>/ (misalignment, gyro_bias, accel_bias, xi) and costs as "
          "much CPU as the main one; the contract's outputs stay the main filter's"),
    EXECUTOR_PARAMETER,
)


def _node_pattern(key: str) -> re.Pattern:
    """rcl's node-name patterns: '/**' any namespaces, '*' one token; no leading '/' = root."""
    key = key if key.startswith("/") else "/" + key
    regex = ""
    for token in key.split("/")[1:]:
        regex += "(/[^/]+)*" if token == "**" else "/" + re.escape(token).replace(r"\*", "[^/]+")
    return re.compile(regex)


def _flatten(tree: dict, prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in tree.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            out.update(_flatten(value, name + "."))
        else:
            out[name] = value
    return out


def read_params_file(path: str | Path, node_name: str | None = None) -> dict[str, Any]:
    """The ``ros__parameters`` of a params file that apply to ``node_name`` (fully qualified,
    e.g. '/alignment'; None: only the '/**' sections), merged in file order (later wins),
    nested names joined with '.'.  Values are as written (validate them with
    align.params.validate); ValueError for a file not in the params-file format."""
    data = load_yaml(Path(path).read_text()) or {}
    if not isinstance(data, dict):
        raise ValueError(f"{path}: not a ROS 2 params file (expected '<node>: ros__parameters:')")
    out: dict[str, Any] = {}
    for key, section in data.items():
        if not isinstance(section, dict) or not isinstance(section.get("ros__parameters"), dict):
            raise ValueError(f"{path}: '{key}' has no 'ros__parameters' mapping")
        if (key == "/**" if node_name is None else _node_pattern(str(key)).fullmatch(node_name)):
            out.update(_flatten(section["ros__parameters"]))
    return out
