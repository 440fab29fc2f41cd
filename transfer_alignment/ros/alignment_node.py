"""The alignment node: subscribes to the contract's inputs, hands every message to the
MessageIntake (the same path as the offline bag command: checks, frames, time order, pairing)
and the Aligner, and publishes every output of the contract for each aligner output.

- Inputs (sensor-data QoS, qos.input_qos): ``slave/imu``, ``master/odometry``, ``master/fix``,
  ``master/imu``.  The aligner itself waits for the master to cover each slave stamp and
  interpolates it there (align/sync.py), so the estimates do not depend on arrival order.
- Outputs (qos.output_qos): ``alignment/misalignment``, ``alignment/gyro_bias``,
  ``alignment/accel_bias``, ``alignment/xi``, ``slave/odometry``, ``slave/fix`` (outputs.py),
  ``alignment/status`` at every output and ``/diagnostics`` every ``diagnostics_period_s``
  (node clock, so ``use_sim_time`` follows ``/clock``).
- Between outputs (waiting for the master, a clock offset, a refused master, a time jump, a
  failure), each change of the aligner's state or reason is published on ``alignment/status``
  with the aligner's counters and the input counters, and again every
  ``diagnostics_period_s`` (wall clock) while no output comes: then WAITING with the reason
  "no <topics> for N s" when required inputs have been silent for ``stale_after_s`` of wall
  time (a stopped driver or a stopped /clock, which also stops the node's sim time); every
  status carries ``outputs_published``.
- ``alignment/reset`` (std_srvs/Trigger): restart the alignment from the master.
- ``shadow_filters`` (e.g. ``kf,hinf``): those filters run beside the main one on the same
  stream (align/shadow.py) and publish their estimates under ``alignment/<filter>/``.
- A model with mounting states: ``alignment/mounting`` and ``alignment/mounting_std``
  (outputs.MOUNTING_TOPICS) at every output.
- Parameters: the aligner's table plus the node's own, declared with descriptions and ranges,
  validated at start-up; live ones go to ``Aligner.set_params`` (a refusal refuses the change).
- Messages go in and out as CDR bytes (ros/wire.py): the inputs decoded, the outputs built and
  encoded as align-bag does it, without rclpy's message objects.

    alignment --ros-args --params-file config/alignment.yaml [-p filter:=kf]
"""
from __future__ import annotations

import sys
import time

from nav_msgs.msg import Odometry
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from sensor_msgs.msg import Imu, NavSatFix
from std_srvs.srv import Trigger

from transfer_alignment.align.shadow import SideBySide, parse_shadow_filters
from transfer_alignment.align.types import AlignmentOutput, AlignmentState

from .diagnostics import DiagnosticsPublisher, status, status_name
from .intake import (MASTER_FIX, MASTER_IMU, MASTER_ODOMETRY, SLAVE_IMU,
                     MessageIntake)
from .outputs import (MODEL_WEIGHTS_TOPIC, MOUNTING_TOPICS, OUTPUT_TOPICS, SHADOW_FIELDS,
                      OutputBuilder, has_mounting, model_weights_msg, shadow_topics)
from .parameters import NodeParameters
from .node_params import NODE_PARAMETERS
from .qos import input_qos, output_qos
from .runtime import run_node
from .wire import CDR_TYPES, WirePublisher, raw_subscription

#: The inputs without which nothing is aligned.
REQUIRED_INPUTS = (SLAVE_IMU, MASTER_ODOMETRY, MASTER_FIX)


class AlignmentNode(Node):
    """The live aligner (module docstring).  ParameterError at construction for a refused
    start-up parameter."""

    def __init__(self, **kwargs):
        super().__init__("alignment", **kwargs)
        self.parameters = NodeParameters(self, extra=NODE_PARAMETERS,
                                         on_change=self._on_change)
        v = self.parameters.values
        shadows = parse_shadow_filters(v["shadow_filters"], v["filter"])
        self.aligner = SideBySide(self.parameters.aligner_values, shadows)
        self.intake = MessageIntake(self.aligner, v)
        name, hardware_id = status_name(self), v["slave_frame"]
        self.builder = OutputBuilder(v, name, hardware_id, v["filter"], CDR_TYPES)
        self.diagnostics = DiagnosticsPublisher(
            self, name, hardware_id, v["diagnostics_period_s"],
            stale_after_s=v["stale_after_s"] or None)
        qos = output_qos()
        #: field -> publish(message) (WirePublisher.publish) of the outputs but the status.
        self._output_pubs = {field: WirePublisher(self, kind, topic, qos).publish
                             for field, (topic, kind) in OUTPUT_TOPICS.items()
                             if field != "status"}
        self._shadow_pubs = {
            name: {f: WirePublisher(self, kind, topic, qos).publish
                   for f, (topic, kind) in shadow_topics(name).items()}
            for name in shadows}
        #: Models with mounting states: the publishers of MOUNTING_TOPICS (empty otherwise).
        self._mounting_pubs = ({f: WirePublisher(self, kind, topic, qos).publish
                                for f, (topic, kind) in MOUNTING_TOPICS.items()}
                               if has_mounting(self.parameters.aligner_values) else {})
        #: ``model: auto``: the publisher of the bank's weights (None otherwise).
        self._weights_pub = (WirePublisher(self, MODEL_WEIGHTS_TOPIC[1], MODEL_WEIGHTS_TOPIC[0],
                                           qos).publish
                             if self.parameters.aligner_values["model"] == "auto" else None)
        sensor = input_qos(v["input_queue_depth"])
        raw_subscription(self, Imu, SLAVE_IMU, self._on_slave_imu, sensor)
        raw_subscription(self, Odometry, MASTER_ODOMETRY, self._on_master_odometry, sensor)
        raw_subscription(self, NavSatFix, MASTER_FIX, self._on_master_fix, sensor)
        raw_subscription(self, Imu, MASTER_IMU, self._on_master_imu, sensor)
        self.create_service(Trigger, "alignment/reset", self._on_reset)
        #: aligner outputs published so far.
        self.outputs_published = 0
        self._status_key = (AlignmentState.WAITING, "")
        self._outputs_at_tick = 0
        #: wall time (monotonic s) of the latest message of each required input.
        self._arrival = dict.fromkeys(REQUIRED_INPUTS, time.monotonic())
        self.create_timer(v["diagnostics_period_s"], self._on_idle_tick,
                          clock=Clock(clock_type=ClockType.STEADY_TIME))

    # ------------------------------------------------------------------ inputs
    # Each takes a message object (bag/cdr.py's from the subscriptions, or rclpy's).
    def _on_slave_imu(self, msg: Imu) -> None:
        self._arrival[SLAVE_IMU] = time.monotonic()
        outs = self.intake.on_slave_imu(msg)
        if outs:
            self._publish(outs)
        elif (self.aligner.state, self.aligner.reason) != self._status_key:
            self._publish_state()

    def _on_master_odometry(self, msg: Odometry) -> None:
        self._arrival[MASTER_ODOMETRY] = time.monotonic()
        outs = self.intake.on_master_odometry(msg)
        if outs:
            self._publish(outs)
        elif (self.aligner.state, self.aligner.reason) != self._status_key:
            self._publish_state()

    def _on_master_fix(self, msg: NavSatFix) -> None:
        self._arrival[MASTER_FIX] = time.monotonic()
        outs = self.intake.on_master_fix(msg)
        if outs:
            self._publish(outs)
        elif (self.aligner.state, self.aligner.reason) != self._status_key:
            self._publish_state()

    def _on_master_imu(self, msg: Imu) -> None:
        outs = self.intake.on_master_imu(msg)
        if outs:
            self._publish(outs)
        elif (self.aligner.state, self.aligner.reason) != self._status_key:
            self._publish_state()

    # ------------------------------------------------------------------ outputs
    def _publish(self, outs: list[AlignmentOutput]) -> None:
        """Every output topic for each aligner output, the estimates first (built and sent
        before the rest is built)."""
        now_s = self.get_clock().now().nanoseconds * 1e-9
        pubs = self._output_pubs
        for out in outs:
            est = self.builder.estimates(out)
            for field in est._fields:
                pubs[field](getattr(est, field))
            self.outputs_published += 1
            odom, fix, st = self.builder.solution(out, self.intake.origin, {
                **self.intake.values(now_s), "outputs_published": self.outputs_published})
            pubs["slave_odometry"](odom)
            pubs["slave_fix"](fix)
            mounting = self.builder.mounting(out) if self._mounting_pubs else None
            if mounting is not None:
                for field, msg in zip(MOUNTING_TOPICS, mounting):
                    self._mounting_pubs[field](msg)
            if self._weights_pub is not None and out.model_weights:
                self._weights_pub(model_weights_msg(out))
            self.diagnostics.update(st)
            self._status_key = (out.state, out.reason)
        for name, shadow_outs in self.aligner.take_shadow_outputs().items():
            for out in shadow_outs:
                est = self.builder.estimates(out)
                for field in SHADOW_FIELDS:
                    self._shadow_pubs[name][field](getattr(est, field))

    def _on_idle_tick(self) -> None:
        """No output since the last tick: the state status again, with current counters, or
        WAITING when required inputs have gone silent."""
        if self.outputs_published == self._outputs_at_tick:
            now, limit = time.monotonic(), self.parameters.values["stale_after_s"]
            silent = [t for t, at in self._arrival.items() if limit and now - at > limit]
            if silent:
                longest = max(now - self._arrival[t] for t in silent)
                self._publish_state(AlignmentState.WAITING,
                                    f"no {', '.join(silent)} for {longest:.0f} s (wall clock)")
            else:
                self._publish_state()
        self._outputs_at_tick = self.outputs_published

    def _publish_state(self, state: AlignmentState | None = None, reason: str | None = None):
        """The aligner's state, reason and counters (or the given state and reason) as a
        status without an output."""
        if state is None:
            state, reason = self.aligner.state, self.aligner.reason
        self._status_key = (state, reason)
        now_s = self.get_clock().now().nanoseconds * 1e-9
        self.diagnostics.update(status(
            self.diagnostics.name, self.diagnostics.hardware_id, state,
            {"filter": self.builder.filter_name, "reason": reason,
             **self.aligner.diagnostics(), **self.intake.values(now_s),
             "outputs_published": self.outputs_published}, CDR_TYPES))

    # ------------------------------------------------------------------ control
    def _on_change(self, changes: dict) -> None:
        """Live table parameters -> the running aligner (ParameterError refuses them)."""
        self.aligner.set_params(changes)
        self.get_logger().info("live change: " + ", ".join(f"{k} = {v}"
                                                           for k, v in changes.items()))

    def destroy_node(self) -> None:
        self.get_logger().info(f"{self.outputs_published} outputs published")
        super().destroy_node()

    def _on_reset(self, request: Trigger.Request, response: Trigger.Response):
        self.intake.reset()
        self._publish_state()
        self.get_logger().info("alignment reset")
        response.success = True
        response.message = "alignment restarted; it starts again from the master"
        return response


def main(args=None) -> int:
    return run_node(AlignmentNode, "alignment", args)


if __name__ == "__main__":
    sys.exit(main())
