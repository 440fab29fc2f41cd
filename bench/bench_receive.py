"""The floor of a live node's CPU: what rclpy and Fast DDS cost to deliver one message to a
callback that does nothing, against which the alignment node's own share is read.

A publisher process sends ``sensor_msgs/Imu`` at each ``--rates`` (Hz, wall-clock paced) for
``--duration`` s to a subscriber process: the alignment node's set-up (EventsExecutor driven
by ``spin_once``, ros/runtime.py; CDR bytes taken as ros/wire.py does) with an empty
callback.  Per rate: the messages received, the subscriber's CPU time per message (all its
threads, the scheduler's account: the DDS receive threads included) and that of its main
thread (the executor and the callback), µs, and the share of a core at 350 messages/s (the
alignment node's inputs: 200 Hz slave IMU, 50 Hz master odometry, fix and IMU).

    python bench/bench_receive.py [--rates 350 1000] [--duration 10]
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time

from transfer_alignment.ros.graph import graph_env

PUBLISHER = """
import sys, time, rclpy
from rclpy.node import Node
from sensor_msgs.msg import Imu
rclpy.init()
node = Node("bench_receive_publisher")
pub = node.create_publisher(Imu, "bench_receive", 1000)
while pub.get_subscription_count() == 0:
    time.sleep(0.01)
rate, duration = float(sys.argv[1]), float(sys.argv[2])
msg, t0, k = Imu(), time.monotonic(), 0
while k < rate * duration:
    k += 1
    msg.header.stamp.sec = k
    pub.publish(msg)
    time.sleep(max(0.0, t0 + k / rate - time.monotonic()))
time.sleep(0.5)
node.destroy_node()
rclpy.shutdown()
"""

SUBSCRIBER = """
import sys, threading, time, rclpy
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from sensor_msgs.msg import Imu

def cpu_s(task):
    return int(open(f"/proc/self/task/{task}/schedstat").read().split()[0]) * 1e-9

rclpy.init()
node = Node("bench_receive_subscriber")
count = [0]
first = []
def callback(raw):
    if not count[0]:
        first.append((time.process_time(), cpu_s(threading.get_native_id())))
    count[0] += 1
node.create_subscription(Imu, "bench_receive", callback, 1000, raw=True)
executor = EventsExecutor()
executor.add_node(node)
end = None
while end is None or time.monotonic() < end:
    executor.spin_once(timeout_sec=0.1)
    if count[0] and end is None:
        end = time.monotonic() + float(sys.argv[1])
process, main = time.process_time(), cpu_s(threading.get_native_id())
print(count[0], process - first[0][0], main - first[0][1])
node.destroy_node()
rclpy.shutdown()
"""


def run(rate_hz: float, duration_s: float, env: dict) -> tuple[int, float, float]:
    """(messages received, subscriber CPU s, its main thread's CPU s) over ``duration_s`` of
    messages at ``rate_hz``."""
    sub = subprocess.Popen([sys.executable, "-c", SUBSCRIBER, str(duration_s)], env=env,
                           stdout=subprocess.PIPE, text=True)
    time.sleep(1.0)
    subprocess.run([sys.executable, "-c", PUBLISHER, str(rate_hz), str(duration_s + 1.0)],
                   env=env, check=True)
    out, _ = sub.communicate(timeout=60)
    n, process_s, main_s = out.split()
    return int(n), float(process_s), float(main_s)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rates", type=float, nargs="+", default=[350.0, 1000.0])
    parser.add_argument("--duration", type=float, default=10.0)
    parser.add_argument("--domain", type=int,
                        default=int(os.environ.get("ROS_DOMAIN_ID", "0")) or 57)
    args = parser.parse_args(argv)
    env = graph_env(args.domain)
    print(f"{'rate Hz':>8}{'received':>10}{'us/msg':>9}{'main us/msg':>13}"
          f"{'% core at 350/s':>17}")
    for rate in args.rates:
        n, process_s, main_s = run(rate, args.duration, env)
        per = process_s / max(n, 1)
        print(f"{rate:8.0f}{n:10d}{per * 1e6:9.1f}{main_s / max(n, 1) * 1e6:13.1f}"
              f"{per * 350 * 100:17.2f}")
    print(f"load average: {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
    return 0


if __name__ == "__main__":
    sys.exit(main())
