"""The mounting topics (ros/outputs.py MOUNTING_TOPICS): which models publish them, and the
messages of an output's mounting estimate (value and std, rad, slave body frame)."""
import dataclasses

import numpy as np
import pytest

from test_ros_diagnostics import _output
from transfer_alignment.align.params import defaults
from transfer_alignment.ros.outputs import OutputBuilder, has_mounting


@pytest.mark.parametrize("model, bank, expected", [
    ("auto", "full15,full21", True), ("auto", "paper12,full15", True),
    ("paper12", "full15,full21", False), ("mount15", "", True), ("full21", "", True)])
def test_models_with_mounting_states_publish_the_mounting(model, bank, expected):
    assert has_mounting({**defaults(), "model": model, "bank_models": bank}) is expected


def test_mounting_messages_carry_the_estimate_and_its_std_in_the_slave_frame():
    builder = OutputBuilder({"slave_frame": "wing_imu"}, "a: alignment", "wing_imu", "achinf")
    out = _output()
    assert builder.mounting(out) is None
    mu, sd = np.array([1e-3, -2e-3, 3e-3]), np.array([1e-5, 2e-5, 4e-5])
    value, std = builder.mounting(dataclasses.replace(out, extra={"mounting_rad_flu": (mu, sd)}))
    for msg, v in ((value, mu), (std, sd)):
        assert msg.header.frame_id == "wing_imu"
        assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (3, 500_000_000)
        np.testing.assert_array_equal([msg.vector.x, msg.vector.y, msg.vector.z], v)
