"""Shared fixtures. Every test session runs ROS on its own domain with discovery kept on this
machine: ROS_DOMAIN_ID from the environment if set, else derived from the pid (0-101, the range
that works for multi-process runs); ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST; HOME and
ROS_LOG_DIR set so that rclpy can initialise. rclpy is imported only by the fixtures that need it.
"""
from __future__ import annotations

import os
import tempfile

import pytest

#: ROS_DOMAIN_ID of this session.
ROS_DOMAIN_ID = int(os.environ.get("ROS_DOMAIN_ID") or os.getpid() % 102)


def pytest_configure(config):
    os.environ["ROS_DOMAIN_ID"] = str(ROS_DOMAIN_ID)
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    os.environ.setdefault("HOME", tempfile.gettempdir())


@pytest.fixture(scope="session", autouse=True)
def _ros_log_dir(tmp_path_factory):
    """ROS logs of the session go to pytest's temporary directory (unless ROS_LOG_DIR is set)."""
    if "ROS_LOG_DIR" not in os.environ:
        os.environ["ROS_LOG_DIR"] = str(tmp_path_factory.mktemp("ros_log"))


@pytest.fixture(scope="session")
def ros_domain_id() -> int:
    return ROS_DOMAIN_ID


@pytest.fixture(scope="session")
def ros_env(_ros_log_dir) -> dict[str, str]:
    """Environment for child processes: the session's domain, localhost discovery, HOME."""
    return dict(os.environ)


@pytest.fixture(scope="session")
def ros_context(_ros_log_dir):
    """An initialised rclpy context shared by the session (one DDS participant)."""
    import rclpy
    from rclpy.context import Context

    context = Context()
    rclpy.init(context=context)
    yield context
    rclpy.shutdown(context=context)


@pytest.fixture
def make_node(ros_context):
    """Factory ``make_node(name, **node_kwargs)`` of rclpy nodes on the session context,
    destroyed after the test."""
    from rclpy.node import Node

    nodes = []

    def make(name: str, node_class=Node, **kwargs):
        node = node_class(name, context=ros_context, **kwargs)
        nodes.append(node)
        return node

    yield make
    for node in nodes:
        node.destroy_node()
