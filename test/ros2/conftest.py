"""The conformance suite: boom_slope driven by the real upstream `ros2` tools (run, launch, param,
lifecycle, service, topic), built on top of the venv by tools/ros2_install.py (`make ros2-check`).

Only `make ros2-check` runs it (it sets BOOM_SLOPE_ROS2_ENV to the install's env.json); in the rest
of the suite these tests are skipped with that reason. Every command runs in the environment the
install wrote (what `source install/setup.bash` gives), on the test run's own ROS domain, and
every process a test starts is stopped at its end.
"""
from __future__ import annotations

import json
import os
from pathlib import Path

import pytest
from ros2_harness import Tool

ENV_FILE = os.environ.get("BOOM_SLOPE_ROS2_ENV", "")


def pytest_collection_modifyitems(config, items):
    if ENV_FILE and Path(ENV_FILE).is_file():
        return
    why = ("the ROS 2 conformance suite runs with `make ros2-check`" if not ENV_FILE
           else f"no ROS install at {ENV_FILE} (tools/ros2_install.py writes it)")
    here = Path(__file__).parent
    for item in items:
        if here in Path(str(item.fspath)).parents:
            item.add_marker(pytest.mark.skip(reason=why))


@pytest.fixture(scope="session")
def ros2_install() -> dict:
    return json.loads(Path(ENV_FILE).read_text())


@pytest.fixture(scope="session")
def ros2_env(ros2_install) -> dict[str, str]:
    env = dict(os.environ)   # ROS_DOMAIN_ID and the discovery range come from test/conftest.py
    env.update(ros2_install["env"])
    env["PYTHONUNBUFFERED"] = "1"
    env["RCUTILS_COLORIZED_OUTPUT"] = "0"
    return env


@pytest.fixture(scope="session", autouse=True)
def _stop_the_ros2_daemon(ros2_env, tmp_path_factory):
    """The ros2 commands start a daemon (a graph cache) on the test domain: stop it at the end."""
    yield
    Tool(ros2_env, tmp_path_factory.mktemp("daemon"))("ros2", "daemon", "stop", timeout=60)


@pytest.fixture
def tool(ros2_env, tmp_path):
    t = Tool(ros2_env, tmp_path)
    yield t
    t.stop_all()
