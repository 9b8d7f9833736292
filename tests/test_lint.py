"""Lint the top-level tests, benchmarks and tools as ament lints the packages."""

from pathlib import Path
import subprocess
import sys

from ament_pep257.main import main as pep257_main
import pytest

ROOT = Path(__file__).resolve().parent.parent
PATHS = [str(ROOT / 'tests'), str(ROOT / 'benchmarks'), str(ROOT / 'tools' / 'node_reference.py'),
         str(ROOT / 'tools' / 'draw_suite_tracks.py')]
# flake8 forks its workers: a fork of a test process that other tests filled with torch and DDS
# threads can crash in the child and leave flake8's pool waiting forever, so it runs in an
# interpreter of its own.
FLAKE8 = 'import sys; from ament_flake8.main import main; sys.exit(main(sys.argv[1:]))'


@pytest.mark.flake8
@pytest.mark.linter
def test_flake8():
    result = subprocess.run([sys.executable, '-c', FLAKE8, *PATHS], capture_output=True,
                            text=True, timeout=300)
    assert result.returncode == 0, result.stdout + result.stderr


@pytest.mark.linter
@pytest.mark.pep257
def test_pep257():
    assert pep257_main(argv=PATHS) == 0, 'Found code style errors / warnings'
