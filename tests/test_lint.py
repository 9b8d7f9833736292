"""Lint the top-level tests, benchmarks and tools as ament lints the packages."""

from pathlib import Path

from ament_flake8.main import main_with_errors
from ament_pep257.main import main as pep257_main
import pytest

ROOT = Path(__file__).resolve().parent.parent
PATHS = [str(ROOT / 'tests'), str(ROOT / 'benchmarks'), str(ROOT / 'tools' / 'node_reference.py')]


@pytest.mark.flake8
@pytest.mark.linter
def test_flake8():
    rc, errors = main_with_errors(argv=PATHS)
    assert rc == 0, 'Found %d code style errors / warnings:\n' % len(errors) + '\n'.join(errors)


@pytest.mark.linter
@pytest.mark.pep257
def test_pep257():
    assert pep257_main(argv=PATHS) == 0, 'Found code style errors / warnings'
