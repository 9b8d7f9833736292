"""The README's node reference is generated from the node classes and must be current."""

from pathlib import Path
import subprocess
import sys

ROOT = Path(__file__).resolve().parent.parent


def test_node_reference_in_readme_is_up_to_date():
    result = subprocess.run([sys.executable, str(ROOT / 'tools' / 'node_reference.py'), '--check'],
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stdout + result.stderr


def test_readme_gives_the_two_commands_and_ci_runs_the_test_one():
    readme = (ROOT / 'README.md').read_text()
    assert './workspace train' in readme and './workspace test' in readme
    assert 'exec ./workspace test' in (ROOT / '.ci' / 'run').read_text()
