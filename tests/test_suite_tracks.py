"""
The generalization suite's tracks: redrawn exactly by their tool, and never trained on.

tools/draw_suite_tracks.py redraws the committed suite tracks of src/fwmr_sim/tracks exactly.

The YAML files are compared byte for byte and the PNGs pixel for pixel (their bytes depend on
the PNG encoder's build), so the drawing stays the one source of the shipped tracks: a hand
edit of a committed file, or a change to the tool that moves a pixel, fails here.
"""

from pathlib import Path
import subprocess
import sys

import cv2
from dqn_agent.config import DqnConfig
from fwmr_sim.track_specs import resolve_track
from line_error_monitor.suite import resolve_suite, SUITES
import numpy as np

ROOT = Path(__file__).resolve().parent.parent
TOOL = ROOT / 'tools' / 'draw_suite_tracks.py'
TRACKS_DIR = ROOT / 'src' / 'fwmr_sim' / 'tracks'
SUITE_TRACKS = ('bean_thin', 'zigzag', 'hairpins', 'acute_join', 'schain', 'long_straights')


def _same_content(written: Path, committed: Path) -> bool:
    if written.suffix == '.png':
        return np.array_equal(cv2.imread(str(written), cv2.IMREAD_UNCHANGED),
                              cv2.imread(str(committed), cv2.IMREAD_UNCHANGED))
    return written.read_bytes() == committed.read_bytes()


def test_the_tool_redraws_every_committed_suite_track_exactly(tmp_path):
    result = subprocess.run([sys.executable, str(TOOL), str(tmp_path)], capture_output=True,
                            text=True, timeout=120)
    assert result.returncode == 0, result.stdout + result.stderr
    expected = sorted(f'{name}.{suffix}' for name in SUITE_TRACKS for suffix in ('png', 'yaml'))
    assert sorted(path.name for path in tmp_path.iterdir()) == expected
    differing = [name for name in expected
                 if not _same_content(tmp_path / name, TRACKS_DIR / name)]
    assert not differing, f'differ from src/fwmr_sim/tracks: {differing}'


def _line_signature(track) -> tuple:
    """Length and extent to the millimetre: the same centreline either way, any name or width."""
    extent = (*track.centreline.min(axis=0), *track.centreline.max(axis=0))
    return tuple(round(float(value), 3) for value in (track.length, *extent))


def test_no_suite_track_is_one_the_default_training_or_its_evaluation_drives():
    config = DqnConfig()
    driven = {spec.removeprefix('reversed:') for spec in config.train_tracks + config.eval_tracks}
    suite = SUITES['generalization']
    assert not driven & {entry.spec.removeprefix('reversed:') for entry in suite}
    driven_lines = {_line_signature(resolve_track(spec)) for spec in driven}
    assert not driven_lines & {_line_signature(item.track)
                               for item in resolve_suite('generalization')}
