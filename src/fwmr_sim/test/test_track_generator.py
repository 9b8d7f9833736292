"""Tests of the seeded generator, the built-in tracks and track specs."""

import math

from fwmr_sim.builtin_tracks import builtin_track, BUILTIN_TRACKS
from fwmr_sim.track import TrackError
from fwmr_sim.track_generator import generate_track
from fwmr_sim.track_specs import resolve_track
from fwmr_sim.track_yaml import save_track_yaml
import numpy as np
import pytest
from track_checks import has_crossing, min_clearance, turning_angles


def test_same_seed_same_track_and_seeds_differ():
    first = generate_track(42)
    again = generate_track(42)
    assert first.centreline.tobytes() == again.centreline.tobytes()
    assert first.start == again.start
    assert first.name == 'seed:42'
    other = generate_track(43)
    assert other.centreline.shape != first.centreline.shape or not np.allclose(
        other.centreline, first.centreline)


@pytest.mark.parametrize('seed', range(20))
def test_generated_tracks_are_followable(seed):
    track = generate_track(seed)
    points = track.centreline
    steps = np.hypot(*(np.roll(points, -1, axis=0) - points).T)
    assert steps == pytest.approx(np.full(len(steps), 0.005), abs=2e-4)
    xmin, ymin, xmax, ymax = track.bounds()
    assert -2.05 < xmin and xmax < 2.05 and -1.55 < ymin and ymax < 1.55
    assert not has_crossing(points[::4])
    assert min_clearance(track, window=0.6) >= 0.28
    turns = turning_angles(points)
    assert np.sum(turns) == pytest.approx(2.0 * math.pi)
    # Sharp corners turn fast, right turns make S-bends; 'mixed' has both.
    curvature = turns / 0.005
    assert curvature.max() > 15.0
    assert np.sum(turns[turns < 0.0]) < -math.radians(20.0)
    assert track.start == pytest.approx((points[0, 0], points[0, 1], track.start[2]))
    assert track.pose_at(0.15)[2] == pytest.approx(track.start[2], abs=1e-6)


@pytest.mark.parametrize('kind', ['smooth', 'sharp'])
def test_generator_kinds(kind):
    track = generate_track(5, kind=kind, size=(3.0, 3.0), line_width=0.04, clearance=0.25)
    curvature = np.abs(turning_angles(track.centreline)) / 0.005
    assert track.line_width == 0.04
    assert (curvature.max() < 6.0) if kind == 'smooth' else (curvature.max() > 15.0)
    assert min_clearance(track, window=0.5) >= 0.23


@pytest.mark.parametrize('options, message', [
    ({'kind': 'wavy'}, 'unknown track kind'),
    ({'size': (0.5, 3.0)}, 'size'),
    ({'corner_sharpness': 1.5}, 'corner_sharpness'),
    ({'line_width': -0.01}, 'line_width'),
])
def test_generator_rejects_bad_options(options, message):
    with pytest.raises(TrackError, match=message):
        generate_track(1, **options)
    with pytest.raises(TrackError, match='non-negative integer'):
        generate_track(-3)


@pytest.mark.parametrize('name', list(BUILTIN_TRACKS))
def test_builtin_tracks(name):
    track = builtin_track(name)
    assert track.name == name
    assert not has_crossing(track.centreline[::4])
    assert min_clearance(track, window=0.6) >= 0.3
    assert np.sum(turning_angles(track.centreline)) == pytest.approx(2.0 * math.pi)
    assert track.pose_at(0.0)[:2] == pytest.approx(track.start[:2])


def test_default_track_is_complex():
    track = builtin_track('default')
    turns = turning_angles(track.centreline)
    assert track.length > 10.0
    assert np.sum(turns[turns < 0.0]) < -math.radians(100.0)
    # The zero-radius corners: one sample spacing cuts them in two turns of ~45 deg.
    assert np.max(np.abs(turns)) > math.radians(40.0)
    with pytest.raises(TrackError, match='default, oval, square'):
        builtin_track('moebius')


def test_resolve_track_specs(tmp_path):
    assert resolve_track('default').centreline.tobytes() == \
        builtin_track('default').centreline.tobytes()
    assert resolve_track(' oval ').name == 'oval'
    assert resolve_track('seed:3').centreline.tobytes() == \
        generate_track(3).centreline.tobytes()
    back = resolve_track('reversed:seed:3')
    assert back.name == 'reversed:seed:3'
    assert back.start[2] == pytest.approx(generate_track(3).reversed().start[2])
    saved = save_track_yaml(builtin_track('oval'), tmp_path / 'my_oval.yaml', resolution=0.01)
    assert resolve_track(str(saved)).name == 'my_oval'
    assert resolve_track('reversed:' + str(saved)).name == 'reversed:my_oval'
    for spec, message in [('moebius', 'built-in name'), ('seed:x', 'seed:N'),
                          ('seed:-2', 'seed:N'), (str(tmp_path / 'nope.yaml'), 'not found')]:
        with pytest.raises(TrackError, match=message):
            resolve_track(spec)
