"""cpu_placement: the learner's CPUs are split off the end, pinning covers every thread."""

import threading

from dqn_agent.cpu_placement import pin_process, process_cpus, split_cpus, thread_cpu_sets
import pytest


def test_split_gives_the_learner_the_last_cpus_and_acting_the_rest():
    assert split_cpus({0, 1}, 1) == ({0}, {1})
    assert split_cpus({2, 5, 3, 7}, 2) == ({2, 3}, {5, 7})
    assert split_cpus({0}, 1) is None  # nothing would be left for acting
    assert split_cpus({0, 1}, 2) is None


@pytest.mark.skipif(process_cpus() is None or len(process_cpus()) < 2, reason='needs 2 CPUs')
def test_pin_process_moves_threads_started_before_and_after():
    available = process_cpus()
    release = threading.Event()
    earlier = threading.Thread(target=release.wait)
    earlier.start()
    try:
        assert pin_process({min(available)})
        later = threading.Thread(target=release.wait)
        later.start()
        assert thread_cpu_sets() == {frozenset({min(available)})}
    finally:
        release.set()
        assert pin_process(available)
    earlier.join()
    later.join()
    assert thread_cpu_sets() == {frozenset(available)}


def test_a_refused_placement_is_a_warning_and_changes_nothing():
    before = thread_cpu_sets()
    with pytest.warns(UserWarning, match='cannot run this process on CPUs'):
        assert not pin_process({100_000})
    assert thread_cpu_sets() == before
