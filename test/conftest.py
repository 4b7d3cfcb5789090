"""Shared test set-up: an isolated ROS graph for this test run, and helpers to start real nodes
as separate processes and to probe them from the test process."""
from __future__ import annotations

import os

# Before rclpy is imported anywhere: a domain of our own, discovery on this host only, so that
# parallel runs (and other sessions on the machine) never see each other's nodes.
os.environ["ROS_DOMAIN_ID"] = str(os.environ.get("BOOM_SLOPE_TEST_DOMAIN") or 10 + os.getpid() % 90)
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.pop("ROS_LOCALHOST_ONLY", None)
os.environ.setdefault("MPLBACKEND", "Agg")

import pytest
from rosgraph_harness import NodeProcess, ProbeNode


@pytest.fixture
def probe():
    """An rclpy node in the test process (own context), shut down after the test."""
    node = ProbeNode()
    try:
        yield node
    finally:
        node.close()


@pytest.fixture
def start_node(tmp_path):
    """Start an executable of the venv as its own process: `start_node("roll_estimator", *ros_args)`.
    Every process still running at the end is stopped with SIGINT and must exit cleanly."""
    started: list[NodeProcess] = []

    def start(executable: str, *args: str, **kwargs) -> NodeProcess:
        proc = NodeProcess(executable, list(args), log_dir=tmp_path, **kwargs)
        started.append(proc)
        return proc

    yield start
    for proc in started:
        proc.stop()


def pytest_collection_modifyitems(config, items):
    """`acceptance` runs only when asked for by name (-m acceptance: `make test-acceptance`)."""
    if "acceptance" in (config.getoption("markexpr") or ""):
        return
    keep = [item for item in items if item.get_closest_marker("acceptance") is None]
    if len(keep) != len(items):
        config.hook.pytest_deselected(items=[item for item in items if item not in keep])
        items[:] = keep
