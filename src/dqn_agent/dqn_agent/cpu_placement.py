"""
Where the learner process and the acting process run: separate CPUs when there are enough.

On a 2-core machine the learner process is busy most of the time, and every node of the
lockstep graph that wakes on its core preempts it and evicts its caches. Measured there with
the graph of simulator, perception and agent: 137 and 124 steps/s with the OS placing the
processes, 154 and 137 with the learner alone on one core and the rest on the other.
"""

import os
import warnings


def split_cpus(available: set[int], learner_threads: int) -> tuple[set[int], set[int]] | None:
    """
    Return ``(acting CPUs, learner CPUs)``: the learner on the last ``learner_threads`` CPUs.

    None when ``available`` does not leave at least one CPU for acting.
    """
    cpus = sorted(available)
    if learner_threads < 1 or len(cpus) <= learner_threads:
        return None
    return set(cpus[:-learner_threads]), set(cpus[-learner_threads:])


def process_cpus() -> set[int] | None:
    """Return the CPUs this process may run on; None where placement is not supported."""
    if not hasattr(os, 'sched_setaffinity') or not os.path.isdir('/proc/self/task'):
        return None
    return os.sched_getaffinity(0)


def thread_cpu_sets(pid: int | str = 'self') -> set[frozenset[int]]:
    """Return the distinct CPU sets that the threads of process ``pid`` may run on."""
    sets = set()
    for thread_id in os.listdir(f'/proc/{pid}/task'):
        try:
            sets.add(frozenset(os.sched_getaffinity(int(thread_id))))
        except ProcessLookupError:
            pass  # the thread ended meanwhile
    return sets


def pin_process(cpus: set[int]) -> bool:
    """
    Run every thread of this process on ``cpus`` (threads started later inherit it).

    Return False, with a warning, where the system refuses (e.g. a cpuset without them).
    """
    try:
        for thread_id in os.listdir('/proc/self/task'):
            try:
                os.sched_setaffinity(int(thread_id), cpus)
            except ProcessLookupError:
                pass  # the thread ended meanwhile
    except OSError as error:
        warnings.warn(f'cannot run this process on CPUs {sorted(cpus)}: {error}')
        return False
    return True
