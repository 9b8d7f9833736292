"""The report's track suites: what the generalization suite covers, fallbacks, the summary."""

from dataclasses import fields
import math

from fwmr_sim.simulation import SimConfig
from line_error_monitor.suite import (RANDOM_FLOOR_PARTS, resolve_suite, resolve_suite_track,
                                      shipped_track_path, SuiteError, SUITES, SuiteTrack,
                                      summarize, TrackOutcome)
import pytest


def random_floor(config: SimConfig) -> bool:
    return any(getattr(config, name, False) for name in RANDOM_FLOOR_PARTS)


@pytest.fixture(scope='module')
def generalization():
    return resolve_suite('generalization')


def test_generalization_suite_covers_what_issue_16_asks(generalization):
    entries = SUITES['generalization']
    assert len(generalization) >= 20
    names = [item.track.name for item in generalization]
    assert len(set(names)) == len(names), 'every suite track differs from the others'
    widths = [item.track.line_width for item in generalization]
    assert min(widths) == pytest.approx(0.012) and max(widths) == pytest.approx(0.05)
    assert sum(entry.spec.startswith('reversed:') for entry in entries) >= 8
    assert sum(random_floor(item.sim_config) for item in generalization) >= 4
    shipped = {entry.spec.split('shipped:')[1] for entry in entries if 'shipped:' in entry.spec}
    assert len(shipped) >= 2 and all(shipped_track_path(name).is_file() for name in shipped)
    bean = next(item.track for item in generalization if item.track.name.startswith('bean'))
    assert bean.line_width == pytest.approx(0.015)
    assert all(item.track.length > 5.0 for item in generalization)


def test_a_kind_the_resolver_lacks_falls_back_to_its_shipped_track():
    entry = SuiteTrack('nosuchkind:1', randomize_floor=True, floor_seed=4,
                       fallback='reversed:shipped:zigzag')
    item = resolve_suite_track(entry)
    assert item.track.name == 'reversed:zigzag 2.5 cm rnd floor'
    assert random_floor(item.sim_config) and item.seed_offset == 4
    geometry_and_dynamics = {item.name for item in fields(SimConfig)
                             if item.name.startswith('randomize_')} - set(RANDOM_FLOOR_PARTS)
    assert not any(getattr(item.sim_config, name) for name in geometry_and_dynamics)
    assert 'nosuchkind:1' in item.note and 'reversed:shipped:zigzag' in item.note
    with pytest.raises(SuiteError, match="suite track 'nosuchkind:1'.*unknown track"):
        resolve_suite_track(SuiteTrack('nosuchkind:1'))
    with pytest.raises(SuiteError, match='no_such_file.yaml'):
        resolve_suite_track(SuiteTrack('shipped:no_such_file'))
    with pytest.raises(SuiteError, match="unknown suite 'easy'.*generalization"):
        resolve_suite('easy')


def test_line_width_replaces_a_rasterized_line_only():
    thin = resolve_suite_track(SuiteTrack('seed:1001', line_width=0.012)).track
    assert thin.line_width == pytest.approx(0.012) and thin.name == 'seed:1001 1.2 cm'
    # a track file's own image shows its own line: the label says the drawn width
    drawn = resolve_suite_track(SuiteTrack('shipped:bean_thin', line_width=0.05)).track
    assert drawn.line_width == pytest.approx(0.015) and drawn.name == 'bean_thin 1.5 cm'


def outcome(track, laps, progress_m, rmse_px, within=0.99, lap_time_s=60.0, length=10.0):
    return TrackOutcome(track=track, track_length_m=length, episodes=1, laps_finished=laps,
                        progress_m=progress_m, lap_time_s=lap_time_s if laps else math.nan,
                        rmse_px=rmse_px, within_100px_share=within,
                        cross_track_mean_abs_m=rmse_px / 4000.0,
                        cross_track_rmse_m=rmse_px / 3000.0)


def test_summary_ranks_laps_then_progress_then_rmse():
    summary = summarize([outcome('a', 1, 10.0, 30.0, lap_time_s=50.0),
                         outcome('b', 1, 10.0, 40.0, lap_time_s=70.0),
                         outcome('parked', 0, 0.5, 12.0, within=1.0),
                         outcome('c', 1, 10.0, 20.0, within=0.9, lap_time_s=55.0),
                         outcome('lost', 0, 6.0, 60.0, within=0.5)])
    assert summary['tracks'] == 5
    assert summary['completion_rate'] == pytest.approx(3 / 5)
    assert summary['progress_share'] == pytest.approx((1 + 1 + 0.05 + 1 + 0.6) / 5)
    assert summary['lap_time_s'] == pytest.approx(55.0)
    assert summary['rmse_px'] == pytest.approx(30.0) and summary['worst_rmse_px'] == 60.0
    assert summary['worst_within_100px_share'] == 0.5
    assert summary['cross_track_rmse_m'] == pytest.approx(30.0 / 3000.0)
    # order: c, a, b (lapped, by RMSE), lost (60% of a lap), parked (5%); a low RMSE on a
    # parked robot never makes it a good track
    assert summary['median_track'].startswith('b (1/1 laps, 100%, 40.0 px)')
    assert summary['worst_track'].startswith('parked (0/1 laps, 5%, 12.0 px)')
    with pytest.raises(SuiteError):
        summarize([])


def test_at_the_acute_join_a_vns_without_search_loses_the_line_for_good():
    from line_camera.vns import VnsController
    from line_error_monitor.evaluation import evaluate

    track = resolve_suite_track(SuiteTrack('shipped:acute_join')).track
    standing = evaluate(VnsController(search_lost_line=False), track, steps=400,
                        lost_patience=60)
    assert standing.episodes[0].ended == 'lost'
    assert standing.trace.seen[-60:] == [False] * 60


@pytest.mark.parametrize('spec', ['shipped:acute_join', 'reversed:shipped:acute_join'])
def test_the_vns_search_finds_the_new_leg_of_an_acute_join_and_laps(spec):
    from line_camera.vns import VnsController
    from line_error_monitor.evaluation import evaluate

    track = resolve_suite_track(SuiteTrack(spec)).track
    searching = evaluate(VnsController(), track, steps=3000, lost_patience=60)
    # The line comes back within the patience each time it leaves the view, on the new leg
    # (not the one the robot came along, which it would follow backwards): a lap.
    assert searching.episodes[0].ended == 'laps'
    assert searching.episodes[0].progress_m >= track.length
    assert searching.summary['lost_steps'] > 0
