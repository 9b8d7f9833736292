"""
Lint the package with flake8 as ament does (99 columns, single quotes).

flake8 lints in a pool of forked processes. Forked from this pytest process, whose earlier
tests started Fast DDS (its threads outlive ``rclpy.shutdown``), a child can wait forever on a
lock one of those threads held at the fork, so the lint runs in an interpreter of its own.
"""

import subprocess
import sys

import pytest


@pytest.mark.flake8
@pytest.mark.linter
def test_flake8():
    result = subprocess.run([sys.executable, '-m', 'ament_flake8.main'], capture_output=True,
                            text=True, timeout=300)
    assert result.returncode == 0, f'code style errors / warnings:\n{result.stdout}{result.stderr}'
