"""Pairing of line-error samples with ground truth by stamp, and episode restart detection."""

from line_error_monitor.pairing import EpisodeWatcher, StampPairer
import pytest


def test_without_ground_truth_every_sample_is_released_at_once():
    pairer = StampPairer()
    assert pairer.add_sample(1, 'a') == [(1, 'a', None)]
    assert pairer.add_sample(2, 'b') == [(2, 'b', None)]


def test_ground_truth_first_pairs_immediately():
    pairer = StampPairer()
    assert pairer.add_ground_truth(10, 'gt10') == []
    assert pairer.add_sample(10, 'e10') == [(10, 'e10', 'gt10')]


def test_sample_first_waits_for_its_ground_truth():
    pairer = StampPairer()
    pairer.add_ground_truth(10, 'gt10')
    pairer.add_sample(10, 'e10')
    assert pairer.add_sample(20, 'e20') == []
    assert pairer.add_sample(30, 'e30') == []
    assert pairer.add_ground_truth(20, 'gt20') == [(20, 'e20', 'gt20')]
    # ground truth for 30 never comes; a later one settles it unpaired
    assert pairer.add_ground_truth(40, 'gt40') == [(30, 'e30', None)]
    assert pairer.add_sample(40, 'e40') == [(40, 'e40', 'gt40')]


def test_sample_older_than_the_latest_ground_truth_is_released_unpaired():
    pairer = StampPairer()
    pairer.add_ground_truth(50, 'gt50')
    assert pairer.add_sample(40, 'e40') == [(40, 'e40', None)]


def test_release_stale_frees_samples_after_one_full_period():
    pairer = StampPairer()
    pairer.add_ground_truth(1, 'gt1')
    pairer.add_sample(5, 'e5')
    assert pairer.release_stale() == []  # it arrived during this period: give it time
    pairer.add_sample(6, 'e6')
    assert pairer.release_stale() == [(5, 'e5', None)]
    assert pairer.release_stale() == [(6, 'e6', None)]
    assert pairer.flush() == []


def test_buffers_are_bounded():
    pairer = StampPairer(max_buffered=2)
    pairer.add_ground_truth(0, 'gt0')
    assert pairer.add_sample(1, 'e1') == []
    assert pairer.add_sample(2, 'e2') == []
    assert pairer.add_sample(3, 'e3') == [(1, 'e1', None)]
    assert pairer.flush() == [(2, 'e2', None), (3, 'e3', None)]
    for stamp in range(10, 20):
        pairer.add_ground_truth(stamp, stamp)
    assert pairer.add_sample(10, 'old') == [(10, 'old', None)]  # evicted
    assert pairer.add_sample(19, 'new') == [(19, 'new', 19)]


def test_episode_watcher_sees_progress_reset_and_lap_drop():
    watcher = EpisodeWatcher(jump_m=0.5)
    assert not watcher.is_restart(0.0, 0.0)
    assert not watcher.is_restart(0.02, 0.0)
    assert not watcher.is_restart(0.0, 0.0)   # a small step back is driving, not a reset
    assert not watcher.is_restart(0.4, 0.0)
    assert watcher.is_restart(12.0, 0.0)      # jump
    assert not watcher.is_restart(12.02, 1.0)
    assert watcher.is_restart(12.03, 0.0)     # lap count dropped


def test_bad_arguments():
    with pytest.raises(ValueError):
        StampPairer(max_buffered=0)
    with pytest.raises(ValueError):
        EpisodeWatcher(jump_m=0.0)
