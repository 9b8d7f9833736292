"""
Fixtures of the ros2cli_compat tests: the reference graph publisher and a demo ament prefix.

Each pytest process works in a ROS domain of its own: the workspace's
``line_follow_contract.testing`` allocates one (and one per test module) when it is installed;
without it a domain is derived from the process id.
"""

import os
from pathlib import Path
import subprocess
import sys

import pytest
from ros2cli_support import make_package, read_line, stop, TEST_DIR

try:
    from line_follow_contract.testing import (isolate_ros_graph,  # noqa: F401
                                              pytest_report_header, ros_domain_per_module)
except ImportError:  # the tool tested on its own, without the workspace
    isolate_ros_graph = None

GRAPH_START_TIMEOUT_S = 20.0


def pytest_configure(config) -> None:
    """Register the ament linter mark; isolate the ROS graph of this pytest process."""
    config.addinivalue_line('markers', 'linter: a code style check (ament convention)')
    if isolate_ros_graph is not None:
        isolate_ros_graph()
    else:
        os.environ['ROS_DOMAIN_ID'] = str(1 + os.getpid() % 100)
        os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'


@pytest.fixture(scope='module')
def reference_graph():
    """Run the reference graph's publisher for one test module (each has its own domain)."""
    process = subprocess.Popen(
        [sys.executable, str(TEST_DIR / 'reference_graph.py')], stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT, text=True, stdin=subprocess.DEVNULL,
        env={**os.environ, 'PYTHONUNBUFFERED': '1'})
    try:
        assert read_line(process, GRAPH_START_TIMEOUT_S).strip() == 'ready', \
            'the reference publisher did not start'
        yield process
    finally:
        stop(process)


@pytest.fixture
def demo_prefix(tmp_path: Path) -> Path:
    """Make the workspace of the reference capture: ``demo_pkg`` with executable ``talker``."""
    return make_package(tmp_path / 'install', 'demo_pkg', {'talker': 'echo talker up'})
