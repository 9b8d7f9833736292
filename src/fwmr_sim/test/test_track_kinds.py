"""Tests of the procedural track kinds: zigzag, hairpin, schain, straights, acute."""

import math

from fwmr_sim.track import TrackError
from fwmr_sim.track_kinds import kind_track, MIN_RADIUS, TRACK_KINDS
from fwmr_sim.track_specs import resolve_track, track_spec_file
import numpy as np
import pytest
from track_checks import has_crossing, min_clearance, turning_angles

SEEDS = range(4)


@pytest.fixture(scope='module')
def tracks():
    return {(kind, seed): kind_track(kind, seed) for kind in TRACK_KINDS for seed in SEEDS}


def corners(track):
    """Return the turns (rad) sharper than an arc of MIN_RADIUS, one per corner."""
    turns = turning_angles(track.centreline)
    spacing = track.length / len(track.centreline)
    sharp = np.abs(turns) > 1.1 * spacing / MIN_RADIUS
    # A corner between two samples shows as one or two sharp vertices: sum each run.
    found, run = [], 0.0
    for turn, is_sharp in zip(np.roll(turns, 1), np.roll(sharp, 1)):
        if is_sharp:
            run += turn
        elif run:
            found.append(run)
            run = 0.0
    return found + ([run] if run else [])


@pytest.mark.parametrize('kind', list(TRACK_KINDS))
def test_kinds_are_seeded_closed_laps_without_crossings(tracks, kind):
    for seed in SEEDS:
        track = tracks[kind, seed]
        assert track.name == f'{kind}:{seed}' and track.closed
        assert np.array_equal(kind_track(kind, seed).centreline, track.centreline)
        assert not has_crossing(track.centreline[::4])
        assert abs(np.sum(turning_angles(track.centreline))) == pytest.approx(2.0 * math.pi)
        s, lateral = track.nearest(track.centreline[:, 0], track.centreline[:, 1])
        # Ground truth and progress see the lap as one line: every point is its own nearest.
        assert np.abs(lateral).max() < 1e-9
        assert np.all(np.diff(s) > 0.0)
    assert not np.array_equal(tracks[kind, 0].centreline[:50], tracks[kind, 1].centreline[:50])


@pytest.mark.parametrize('kind', list(TRACK_KINDS))
def test_every_turn_is_drivable_an_arc_or_a_true_corner(tracks, kind):
    for seed in SEEDS:
        for turn in corners(tracks[kind, seed]):
            # Whatever an arc of MIN_RADIUS cannot take is a corner of a clear angle.
            assert abs(turn) > math.radians(80.0)


def test_zigzags_turn_true_right_angles_both_ways(tracks):
    for seed in SEEDS:
        turns = np.degrees(corners(tracks['zigzag', seed]))
        assert np.sum(np.abs(turns - 90.0) < 1.0) >= 3
        assert np.sum(np.abs(turns + 90.0) < 1.0) >= 2


def test_hairpins_have_close_parallel_lines(tracks):
    for seed in SEEDS:
        # The lines 0.55-0.65 m apart, or the hairpins' bulbs a little closer.
        clearance = min_clearance(tracks['hairpin', seed], window=1.0)
        assert 0.3 <= clearance <= 0.65


def test_schains_bend_both_ways(tracks):
    for seed in SEEDS:
        turns = turning_angles(tracks['schain', seed].centreline)
        assert turns.min() < -0.005 / 0.7 and turns.max() > 0.005 / 0.7


def test_straights_are_long(tracks):
    for seed in SEEDS:
        track = tracks['straights', seed]
        straight = np.abs(turning_angles(track.centreline)) < 1e-9
        # The longest run of straight vertices, the lap's seam included.
        runs = np.diff(np.flatnonzero(np.concatenate([~straight, ~straight])))
        spacing = track.length / len(track.centreline)
        assert runs.max() * spacing >= 4.0


def test_acute_joins_turn_over_135_degrees(tracks):
    for seed in SEEDS:
        turns = np.degrees(np.abs(corners(tracks['acute', seed])))
        assert turns.max() >= 135.0 and np.sum(turns >= 100.0) >= 2


def test_kind_specs_resolve_and_name_no_file():
    assert resolve_track('hairpin:2').centreline.tobytes() == \
        kind_track('hairpin', 2).centreline.tobytes()
    assert resolve_track('reversed:acute:1').name == 'reversed:acute:1'
    assert track_spec_file('reversed:zigzag:3') is None
    for spec, message in [('zigzag:x', 'zigzag:N'), ('schain:-1', 'schain:N'),
                          ('spiral:3', 'straights:N')]:
        with pytest.raises(TrackError, match=message):
            resolve_track(spec)
    with pytest.raises(TrackError, match='unknown track kind'):
        kind_track('spiral', 1)
