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

import math
from typing import Any, Mapping, NamedTuple, Sequence

import numpy as np
from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import Vector3Stamped
from nav_msgs.msg import Odometry
from sensor_msgs.msg import NavSatFix
from std_msgs.msg import Float64, Float64MultiArray

from transfer_alignment.align.aligner import ARCMIN, DEG_H, MG
from transfer_alignment.align.params import bank_candidates
from transfer_alignment.align.types import AlignmentOutput, AlignmentState, NavSolution

from transfer_alignment.bag import messages
from transfer_alignment.model.augmented import layout

from . import convert as C
from .diagnostics import status_from_output
from .node_params import INTAKE_PARAMETERS

#: The contract's frame of the misalignment.
MISALIGNMENT_FRAME = "enu"


#: Row-major indices of the rotation variances (about the world x, y, z axes) in the 6x6 pose
#: covariance of nav_msgs/Odometry.
_ORIENTATION_VARIANCES = [21, 28, 35]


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


#: ``model: auto`` (beyond the contract): the bank's weights, Float64MultiArray in candidate
#: order, its one dimension labelled with the candidates' names ("full15,full21").
MODEL_WEIGHTS_TOPIC = ("alignment/model_weights", Float64MultiArray)


def model_weights_msg(out: AlignmentOutput) -> Float64MultiArray:
    """The model weights of ``out`` (``out.model_weights``, align/bank.py) as a message: the
    object of Float64MultiArray's fields of bag/messages.py, for the CDR encoder (rclpy's
    message takes about 10 times longer to build)."""
    names, weights = list(out.model_weights), [float(w) for w in out.model_weights.values()]
    return messages.Float64MultiArray(messages.MultiArrayLayout(
        [messages.MultiArrayDimension(",".join(names), len(names), len(names))]), weights)


#: Models with mounting states (beyond the contract): the mounting estimate ``mu`` (rotation
#: vector, rad, slave body FLU axes, from the configured ``mounting_rpy_deg`` to the estimated
#: slave-to-master mounting: ``C_mount = C_configured exp([mu x])``) and its standard deviation
#: (rad, per axis), Vector3Stamped in the slave body frame.
MOUNTING_TOPICS: dict[str, tuple[str, type]] = {
    "mounting": ("alignment/mounting", Vector3Stamped),
    "mounting_std": ("alignment/mounting_std", Vector3Stamped),
}


def has_mounting(params: Mapping[str, Any]) -> bool:
    """Whether the aligner parameters ``params`` (model, bank_models) estimate the mounting."""
    models = bank_candidates(params) if params["model"] == "auto" else [params["model"]]
    return any(layout(m).mounting is not None for m in models)


#: The estimate topics a shadow filter publishes under alignment/<filter>/.
SHADOW_FIELDS = ("misalignment", "gyro_bias", "accel_bias", "xi")


def shadow_topics(filter_name: str) -> dict[str, tuple[str, type]]:
    """Field -> (topic, message type) of a shadow filter's estimates: the contract's
    ``alignment/<x>`` topics of :data:`SHADOW_FIELDS` as ``alignment/<filter>/<x>``."""
    return {f: (OUTPUT_TOPICS[f][0].replace("alignment/", f"alignment/{filter_name}/", 1),
                OUTPUT_TOPICS[f][1]) for f in SHADOW_FIELDS}


class OutputBuilder:
    """Builds :class:`OutputMessages`.  ``params``: the intake's frame parameters (missing
    ones take their defaults); ``status_name`` / ``hardware_id``: the REP-107 name and id of the
    status (diagnostics.status_name for a node); ``filter_name``: the aligner's filter;
    ``types``: the message classes (rclpy's, or align-bag's plain objects for its CDR
    encoders: the same fields filled by the same code)."""

    def __init__(self, params: Mapping[str, Any] | None, status_name: str, hardware_id: str,
                 filter_name: str, types: C.MessageTypes = C.ROS_TYPES):
        defaults = {p.name: p.default for p in INTAKE_PARAMETERS}
        p = {**defaults, **{k: v for k, v in (params or {}).items() if k in defaults}}
        self.world_frame = p["world_frame"]
        self.slave_frame = p["slave_frame"]
        self.status_name = status_name
        self.hardware_id = hardware_id
        self.filter_name = filter_name
        self.types = types

    def estimates(self, out: AlignmentOutput) -> C.AlignmentMessages:
        """The estimate messages of ``out`` (misalignment, gyro and accelerometer bias, xi)."""
        return C.alignment_msgs(out, self.slave_frame, MISALIGNMENT_FRAME, self.types)

    def mounting(self, out: AlignmentOutput) -> tuple[Vector3Stamped, Vector3Stamped] | None:
        """The mounting estimate and its std of ``out`` (:data:`MOUNTING_TOPICS`, frame
        ``slave_frame``), or None when ``out`` has no mounting estimate."""
        if "mounting_rad_flu" not in out.extra:
            return None
        value, std = out.extra["mounting_rad_flu"]
        stamp = C.stamp_parts(out.t)
        return (C.vector3_stamped(self.types.Vector3Stamped, stamp, self.slave_frame, value),
                C.vector3_stamped(self.types.Vector3Stamped, stamp, self.slave_frame, std))

    def solution(self, out: AlignmentOutput, origin: Sequence[float] | None = None,
                 values: Mapping[str, Any] | None = None
                 ) -> tuple[Odometry, NavSatFix, DiagnosticStatus]:
        """The slave odometry, slave fix and status of ``out``; ``origin`` (lat rad, lon rad,
        h m) of the odometry's local position (zeros if None); ``values``: extra status
        key/values (input counters)."""
        pose_cov = np.zeros(36)
        pose_cov[_ORIENTATION_VARIANCES] = np.square(out.phi_std)
        odom = C.odometry_from_nav(out.nav, self.world_frame, self.slave_frame, origin=origin,
                                   pose_covariance=pose_cov, types=self.types)
        fix = C.fix_from_nav(out.nav, self.slave_frame, types=self.types)
        st = status_from_output(out, self.status_name, self.hardware_id, self.filter_name,
                                values, self.types)
        return odom, fix, st

    def build(self, out: AlignmentOutput, origin: Sequence[float] | None = None,
              values: Mapping[str, Any] | None = None) -> OutputMessages:
        """Every message of ``out`` (:meth:`estimates` and :meth:`solution`)."""
        est = self.estimates(out)
        odom, fix, st = self.solution(out, origin, values)
        return OutputMessages(est.misalignment, est.gyro_bias, est.accel_bias, est.xi, st,
                              odom, fix)


def _numbers(text: str) -> np.ndarray:
    """A diagnostics value '[a, b, c]' (or 'a') as floats."""
    return np.array([float(v) for v in text.strip("[]").split(",") if v.strip()])


def alignment_output_from_msgs(msgs: OutputMessages, t_offset_s: float = 0.0) -> AlignmentOutput:
    """The AlignmentOutput behind one epoch's messages (the inverse of
    :meth:`OutputBuilder.build`, for evaluating a live run or an output bag): estimates and
    the slave solution exact, standard deviations and innovation at the status' 6 significant
    digits; ``t`` is the stamp minus ``t_offset_s``; ``diagnostics`` holds the status
    key/values as text."""
    values = {kv.key: kv.value for kv in msgs.status.values}

    def vec(m) -> np.ndarray:
        return np.array([m.vector.x, m.vector.y, m.vector.z])

    o = msgs.slave_odometry
    q = o.pose.pose.orientation
    q_xyzw = (q.x, q.y, q.z, q.w)
    lin, ang = o.twist.twist.linear, o.twist.twist.angular
    t = C.stamp_to_s(msgs.misalignment.header.stamp) - t_offset_s
    fix = msgs.slave_fix
    nav = NavSolution(t, np.array(q_xyzw), np.array(C.quat_rotate(q_xyzw, (lin.x, lin.y, lin.z))),
                      math.radians(fix.latitude), math.radians(fix.longitude), fix.altitude,
                      np.array([ang.x, ang.y, ang.z]))
    return AlignmentOutput(
        t=t, state=AlignmentState(msgs.status.message), phi_enu=vec(msgs.misalignment),
        gyro_bias_flu=vec(msgs.gyro_bias), accel_bias_flu=vec(msgs.accel_bias),
        phi_std=_numbers(values["misalignment_std_enu_arcmin"]) * ARCMIN,
        gyro_bias_std_flu=_numbers(values["gyro_bias_std_flu_deg_h"]) * DEG_H,
        accel_bias_std_flu=_numbers(values["accel_bias_std_flu_mg"]) * MG,
        xi=float(msgs.xi.data), innovation=_numbers(values["innovation"]), nav=nav,
        reason=values.get("reason", ""), diagnostics=values)
