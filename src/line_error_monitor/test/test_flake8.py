"""Lint the package with flake8 as ament does (99 columns, single quotes)."""

from line_follow_contract.testing import flake8_report
import pytest


@pytest.mark.flake8
@pytest.mark.linter
def test_flake8():
    rc, report = flake8_report()
    assert rc == 0, f'code style errors / warnings:\n{report}'
