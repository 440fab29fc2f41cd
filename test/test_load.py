"""Load: the alignment node, a process on the session's ROS domain, keeps up in real time with
a 1 kHz slave IMU, losing no message and publishing every epoch (bench/bench_load.py runs the
same graph longer and with several nodes against a 200 Hz master)."""
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))

from bench_load import run_graph  # noqa: E402


def test_the_alignment_node_keeps_up_with_a_1_khz_slave_imu(ros_domain_id, _ros_log_dir):
    (row,) = run_graph(1, 1000.0, 50.0, 8.0, ros_domain_id)
    assert row["lost"] == 0, row
    assert row["estimates"] >= row["expected"], row
    assert row["lag99"] < 50.0, row
