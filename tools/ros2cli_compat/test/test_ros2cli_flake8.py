"""Lint this package with flake8 as ament does (99 columns, single quotes, import order)."""

from pathlib import Path
import subprocess
import sys

import pytest

PACKAGE_DIR = Path(__file__).resolve().parents[1]
# flake8 forks its workers: a fork of a test process that earlier tests filled with torch and
# DDS threads can crash in the child and leave flake8's pool waiting forever, so it runs in an
# interpreter of its own.
FLAKE8 = 'import sys; from ament_flake8.main import main; sys.exit(main(sys.argv[1:]))'


@pytest.mark.flake8
@pytest.mark.linter
def test_flake8():
    result = subprocess.run(
        [sys.executable, '-c', FLAKE8, str(PACKAGE_DIR), '--exclude', str(PACKAGE_DIR / 'build')],
        capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stdout + result.stderr
