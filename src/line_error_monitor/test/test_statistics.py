"""Every tracking statistic on hand-made sequences with answers worked out by hand."""

import math
import tracemalloc

from line_error_monitor.statistics import (METRIC_DEFINITIONS, PX_PER_M, SUMMARY_KEYS,
                                           TrackingStatistics, WITHIN_THRESHOLDS_PX)
import pytest


def test_pixel_statistics_exclude_lost_steps():
    stats = TrackingStatistics()
    for error in (10.0, -30.0, 90.0, -150.0, 230.0):
        stats.add(error, True)
    stats.add(999.0, False)       # lost: value ignored
    stats.add(math.nan, True)     # seen flag but no error: lost
    summary = stats.summary()
    assert summary['steps'] == 7
    assert summary['lost_steps'] == 2
    assert summary['lost_share'] == pytest.approx(2 / 7)
    assert summary['mean_error_px'] == pytest.approx(150.0 / 5)
    squares = 100 + 900 + 8100 + 22500 + 52900
    assert summary['mse_px2'] == pytest.approx(squares / 5)
    assert summary['rmse_px'] == pytest.approx(math.sqrt(squares / 5))
    assert summary['max_abs_error_px'] == 230.0
    # Over all 7 steps, lost ones outside: |e| <= 80: 10, -30; <= 100: +90; <= 120: same;
    # <= 220: +(-150).
    assert summary['within_80px_share'] == pytest.approx(2 / 7)
    assert summary['within_100px_share'] == pytest.approx(3 / 7)
    assert summary['within_120px_share'] == pytest.approx(3 / 7)
    assert summary['within_220px_share'] == pytest.approx(4 / 7)


def test_threshold_is_inclusive():
    stats = TrackingStatistics()
    for threshold in WITHIN_THRESHOLDS_PX:
        stats.add(-float(threshold), True)
    summary = stats.summary()
    assert [summary[f'within_{t}px_share'] for t in WITHIN_THRESHOLDS_PX] == [0.25, 0.5, 0.75, 1.0]


def test_paper_metric_in_square_metres():
    stats = TrackingStatistics()
    stats.add(3779.52, True)      # exactly 1 m
    stats.add(-2 * 3779.52, True)  # exactly -2 m
    summary = stats.summary()
    # error_m = error_px / 3779.52 -> (1, -2); MSE = mean(error_m^2) = 2.5 m^2
    assert summary['mse_m2'] == pytest.approx(2.5)
    assert summary['rmse_m'] == pytest.approx(math.sqrt(2.5))
    assert summary['mse_m2'] == pytest.approx(summary['mse_px2'] / PX_PER_M ** 2)


def test_hundred_px_is_the_papers_2_6_cm():
    stats = TrackingStatistics()
    stats.add(100.0, True)
    assert stats.summary()['rmse_m'] == pytest.approx(0.02646, abs=1e-5)


def test_ground_truth_cross_track_statistics():
    stats = TrackingStatistics()
    stats.add(0.0, True, cross_track_m=0.03)
    stats.add(0.0, False, cross_track_m=-0.04)   # lost steps still have ground truth
    stats.add(0.0, True)                         # no ground truth
    stats.add(0.0, True, cross_track_m=math.inf)  # corrupt ground truth: absent
    summary = stats.summary()
    assert summary['ground_truth_steps'] == 2
    assert summary['cross_track_mean_abs_m'] == pytest.approx(0.035)
    assert summary['cross_track_rmse_m'] == pytest.approx(math.sqrt((0.0009 + 0.0016) / 2))
    assert summary['cross_track_max_abs_m'] == pytest.approx(0.04)


def test_progress_laps_and_moving_share_from_cumulative_ground_truth():
    stats = TrackingStatistics(moving_threshold_m=0.005)
    # cumulative progress since the episode start: +0.02, +0.02, 0 (parked), -0.01 (backwards)
    for progress in (0.02, 0.04, 0.04, 0.03):
        stats.add(5.0, True, cross_track_m=0.0, progress_m=progress, laps=0.0)
    summary = stats.summary()
    assert summary['progress_m'] == pytest.approx(0.03)
    assert summary['moving_share'] == pytest.approx(0.5)
    assert summary['laps'] == 0.0


@pytest.mark.parametrize('between, expected', [
    # A new episode keeps the totals; its cumulative progress counts from zero again.
    ('start_episode', {'steps': 2, 'progress_m': 12.0, 'laps': 1.0, 'mean_error_px': 30.0}),
    ('reset', {'steps': 1, 'progress_m': 2.0, 'laps': 0.0, 'mean_error_px': 10.0})])
def test_episode_restart_keeps_totals_and_reset_forgets_everything(between, expected):
    stats = TrackingStatistics()
    stats.add(50.0, True, progress_m=10.0, laps=1.0)
    getattr(stats, between)()
    stats.add(10.0, True, progress_m=2.0, laps=0.0)
    summary = stats.summary()
    assert {key: summary[key] for key in expected} == pytest.approx(expected)


def test_progress_is_reported_first():
    assert SUMMARY_KEYS[:3] == ('progress_m', 'laps', 'moving_share')
    assert list(TrackingStatistics().summary()) == list(SUMMARY_KEYS)
    assert set(METRIC_DEFINITIONS) == set(SUMMARY_KEYS)


def test_parked_robot_has_perfect_error_but_no_progress():
    stats = TrackingStatistics()
    for _ in range(50):
        stats.add(0.0, True, cross_track_m=0.0, progress_m=0.0, laps=0.0)
    summary = stats.summary()
    assert summary['mse_m2'] == 0.0
    assert summary['progress_m'] == 0.0
    assert summary['moving_share'] == 0.0


def test_empty_statistics_are_nan_not_zero():
    summary = TrackingStatistics().summary()
    assert summary['steps'] == 0
    for key in ('mean_error_px', 'mse_m2', 'rmse_px', 'max_abs_error_px', 'lost_share',
                'within_100px_share', 'cross_track_rmse_m', 'moving_share'):
        assert math.isnan(summary[key]), key


def test_all_lost_has_no_pixel_statistics():
    stats = TrackingStatistics()
    stats.add(0.0, False)
    summary = stats.summary()
    assert summary['lost_share'] == 1.0
    assert math.isnan(summary['mse_px2'])
    assert summary['within_220px_share'] == 0.0


def test_window_keeps_only_the_last_steps():
    stats = TrackingStatistics(window=3)
    for step, error in enumerate((100.0, 200.0, 10.0, -20.0, 30.0)):
        stats.add(error, True, progress_m=0.1 * (step + 1), laps=0.0)
    summary = stats.summary()
    assert summary['steps'] == 3
    assert stats.steps == 3
    assert summary['mean_error_px'] == pytest.approx(20.0 / 3)
    assert summary['max_abs_error_px'] == 30.0
    # progress over the window: from 0.2 (before its first step) to 0.5
    assert summary['progress_m'] == pytest.approx(0.3)


def test_window_with_lost_steps_sliding_out():
    stats = TrackingStatistics(window=2)
    stats.add(0.0, False)
    stats.add(0.0, False)
    assert stats.summary()['lost_steps'] == 2
    stats.add(40.0, True)
    stats.add(60.0, True)
    summary = stats.summary()
    assert summary['lost_steps'] == 0
    assert summary['mean_error_px'] == pytest.approx(50.0)


def test_merge_equals_one_stream():
    errors = [(12.0, True, 0.01, 0.02), (-300.0, True, -0.1, 0.04), (0.0, False, 0.2, 0.05),
              (75.0, True, 0.0, 0.07), (-110.0, True, 0.05, 0.07)]
    whole = TrackingStatistics()
    first, second = TrackingStatistics(), TrackingStatistics()
    for index, (error, seen, cross_track, progress) in enumerate(errors):
        whole.add(error, seen, cross_track, progress, 0.0)
        (first if index < 2 else second).add(error, seen, cross_track, progress, 0.0)
    first.merge(second)
    merged, expected = first.summary(), whole.summary()
    # second counted its progress from 0 (its own episode), so progress differs by design
    assert merged['progress_m'] == pytest.approx(expected['progress_m'] + 0.04)
    for key in SUMMARY_KEYS:
        if key == 'progress_m':
            continue
        if isinstance(expected[key], float) and math.isnan(expected[key]):
            assert math.isnan(merged[key]), key
        else:
            assert merged[key] == pytest.approx(expected[key]), key


def test_merge_takes_a_windowed_source_but_not_a_windowed_target():
    windowed = TrackingStatistics(window=1)
    windowed.add(10.0, True)
    windowed.add(20.0, True)
    total = TrackingStatistics()
    total.merge(windowed)
    assert total.summary()['mean_error_px'] == 20.0
    with pytest.raises(ValueError, match='windowed'):
        windowed.merge(total)


def test_memory_does_not_grow_with_steps():
    stats = TrackingStatistics()
    windowed = TrackingStatistics(window=100)

    def feed(count):
        for step in range(count):
            for target in (stats, windowed):
                target.add(float(step % 300), step % 7 != 0, 0.01, step * 0.01, 0.0)

    feed(1000)
    tracemalloc.start()
    before = tracemalloc.get_traced_memory()[0]
    feed(20000)
    grown = tracemalloc.get_traced_memory()[0] - before
    tracemalloc.stop()
    assert grown < 10_000
    assert stats.summary()['steps'] == 21000
    assert windowed.summary()['steps'] == 100


@pytest.mark.parametrize('arguments', [{'window': -1}, {'moving_threshold_m': math.nan}])
def test_bad_configuration_is_rejected(arguments):
    with pytest.raises(ValueError):
        TrackingStatistics(**arguments)
