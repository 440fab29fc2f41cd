"""How a node process stops (ros/runtime.py): SIGINT and SIGTERM end the spin loop instead of
cutting a callback short, and the node waits for its subscribers' acknowledgements first."""
import os
import signal
import time

from transfer_alignment.ros.runtime import StopSignals, flush


def test_a_signal_inside_stop_signals_only_sets_the_event_and_the_handlers_come_back():
    before = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    with StopSignals() as stop:
        assert not stop.event.is_set() and stop.name == ""
        os.kill(os.getpid(), signal.SIGTERM)
        os.kill(os.getpid(), signal.SIGINT)        # no KeyboardInterrupt
        end = time.monotonic() + 2.0
        while stop.name != "SIGINT" and time.monotonic() < end:
            time.sleep(0.01)
        assert stop.event.is_set() and stop.name == "SIGINT"
    assert {s: signal.getsignal(s) for s in before} == before


def test_flush_returns_once_a_reliable_subscriber_has_acknowledged_everything(make_node):
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Float64

    qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
    writer, reader = make_node("flush_writer"), make_node("flush_reader")
    pub = writer.create_publisher(Float64, "flush_test", qos)
    reader.create_subscription(Float64, "flush_test", lambda _msg: None, qos)
    end = time.monotonic() + 10.0
    while pub.get_subscription_count() < 1 and time.monotonic() < end:
        time.sleep(0.05)
    assert pub.get_subscription_count() == 1
    for i in range(50):
        pub.publish(Float64(data=float(i)))
    assert flush(writer, timeout_s=10.0)          # acknowledged (not taken: nobody spins)
    # Only /parameter_events, which nobody here subscribes to: nothing to wait for.
    assert flush(make_node("flush_lonely"), timeout_s=0.5)
