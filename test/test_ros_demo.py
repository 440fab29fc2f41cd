"""`transfer-alignment demo` leaves nothing behind: Ctrl-C stops the three node processes
cleanly, and a demo killed outright takes its nodes with it."""
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

DEMO = [sys.executable, "-m", "transfer_alignment.cli", "demo", "--rate", "5"]


def node_pids(domain_id: int) -> list[int]:
    """Processes running one of the project's nodes on ``domain_id``."""
    pids = []
    for proc in Path("/proc").iterdir():
        if not proc.name.isdigit():
            continue
        try:
            cmd = (proc / "cmdline").read_bytes()
            env = (proc / "environ").read_bytes().split(b"\0")
        except OSError:
            continue
        if b"transfer_alignment.ros." in cmd and f"ROS_DOMAIN_ID={domain_id}".encode() in env:
            pids.append(int(proc.name))
    return pids


class Demo:
    """The demo as a child process, its stderr collected by a thread."""

    def __init__(self, env):
        self.p = subprocess.Popen(DEMO, env=env, stdout=subprocess.PIPE,
                                  stderr=subprocess.PIPE, text=True, start_new_session=True)
        self.err = ""
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self):
        for chunk in iter(lambda: self.p.stderr.read(64), ""):
            self.err += chunk

    def wait_for(self, condition, timeout_s):
        end = time.monotonic() + timeout_s
        while not condition() and time.monotonic() < end and self.p.poll() is None:
            time.sleep(0.1)
        return condition()


def _wait_gone(domain_id, timeout_s):
    end = time.monotonic() + timeout_s
    while node_pids(domain_id) and time.monotonic() < end:
        time.sleep(0.1)
    return node_pids(domain_id)


def test_ctrl_c_stops_every_node_and_exits_130(ros_env, ros_domain_id):
    demo = Demo(ros_env)
    try:
        assert demo.wait_for(lambda: "ALIGNING" in demo.err or "ALIGNED" in demo.err, 60.0), \
            demo.err
        assert len(node_pids(ros_domain_id)) == 3
        os.killpg(demo.p.pid, signal.SIGINT)        # what Ctrl-C does to the foreground job
        assert demo.p.wait(30) == 130, demo.err
        assert "interrupted" in demo.err and "node exit codes" not in demo.err
        assert _wait_gone(ros_domain_id, 5.0) == []
    finally:
        if demo.p.poll() is None:
            demo.p.kill()


def test_nodes_do_not_outlive_a_killed_demo(ros_env, ros_domain_id):
    demo = Demo(ros_env)
    try:
        assert demo.wait_for(lambda: len(node_pids(ros_domain_id)) == 3, 30.0), demo.err
        os.killpg(demo.p.pid, signal.SIGKILL)
        demo.p.wait(10)
        assert _wait_gone(ros_domain_id, 15.0) == []
    finally:
        for pid in node_pids(ros_domain_id):
            os.kill(pid, signal.SIGKILL)
