"""Every output message of the contract from one AlignmentOutput: used by the alignment node's
publishers and by the offline bag writer, so both write the same messages.

Frames (from the intake's node parameters, see intake.INTAKE_PARAMETERS): the misalignment in
``enu`` (the contract's name), the biases in ``slave_frame`` (FLU), the slave odometry pose in
``world_frame`` with its twist in ``slave_frame``, the slave fix in ``slave_frame``.  The slave
odometry's position is local ENU about ``origin`` (the intake's first master sample, so it
shares the master odometry's origin when the master bridge uses the same one); its
orientation covariance holds the misalignment variances (rotation about the world axes, as
the message defines it), the rest stays zero (unknown).
"""
from __future__ import annotations

from typing import Any, Mapping, NamedTuple, Sequence

import numpy as np
from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import Vector3Stamped
from nav_msgs.msg import Odometry
from sensor_msgs.msg import NavSatFix
from std_msgs.msg import Float64

from transfer_alignment.align.types import AlignmentOutput

from . import convert as C
from .diagnostics import status_from_output
from .intake import INTAKE_PARAMETERS

#: The contract's frame of the misalignment.
MISALIGNMENT_FRAME = "enu"


class OutputMessages(NamedTuple):
    """The messages of one AlignmentOutput, one per output topic (:data:`OUTPUT_TOPICS`)."""

    misalignment: Vector3Stamped
    gyro_bias: Vector3Stamped
    accel_bias: Vector3Stamped
    xi: Float64
    status: DiagnosticStatus
    slave_odometry: Odometry
    slave_fix: NavSatFix


#: Field of OutputMessages -> (topic, message type); ``/diagnostics`` (the status at about
#: 1 Hz) is the DiagnosticsPublisher's.
OUTPUT_TOPICS: dict[str, tuple[str, type]] = {
    "misalignment": ("alignment/misalignment", Vector3Stamped),
    "gyro_bias": ("alignment/gyro_bias", Vector3Stamped),
    "accel_bias": ("alignment/accel_bias", Vector3Stamped),
    "xi": ("alignment/xi", Float64),
    "status": ("alignment/status", DiagnosticStatus),
    "slave_odometry": ("slave/odometry", Odometry),
    "slave_fix": ("slave/fix", NavSatFix),
}


class OutputBuilder:
    """Builds :class:`OutputMessages`.  ``params``: the intake's frame parameters (missing
    ones take their defaults); ``status_name`` / ``hardware_id``: the REP-107 name and id of the
    status (diagnostics.status_name for a node); ``filter_name``: the aligner's filter."""

    def __init__(self, params: Mapping[str, Any] | None, status_name: str, hardware_id: str,
                 filter_name: str):
        defaults = {p.name: p.default for p in INTAKE_PARAMETERS}
        p = {**defaults, **{k: v for k, v in (params or {}).items() if k in defaults}}
        self.world_frame = p["world_frame"]
        self.slave_frame = p["slave_frame"]
        self.status_name = status_name
        self.hardware_id = hardware_id
        self.filter_name = filter_name

    def build(self, out: AlignmentOutput, origin: Sequence[float] | None = None,
              values: Mapping[str, Any] | None = None) -> OutputMessages:
        """The messages of ``out``; ``origin`` (lat rad, lon rad, h m) of the slave odometry's
        local position (zeros if None); ``values``: extra status key/values (input counters)."""
        est = C.alignment_msgs(out, self.slave_frame, MISALIGNMENT_FRAME)
        var = np.asarray(out.phi_std, dtype=float) ** 2
        pose_cov = np.zeros((6, 6))
        pose_cov[3:, 3:] = np.diag(var)
        odom = C.odometry_from_nav(out.nav, self.world_frame, self.slave_frame, origin=origin,
                                   pose_covariance=pose_cov)
        fix = C.fix_from_nav(out.nav, self.slave_frame)
        st = status_from_output(out, self.status_name, self.hardware_id, self.filter_name,
                                values)
        return OutputMessages(est.misalignment, est.gyro_bias, est.accel_bias, est.xi, st,
                              odom, fix)
