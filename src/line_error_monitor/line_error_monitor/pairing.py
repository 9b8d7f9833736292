"""
Pair line-error samples with the ground truth of the same frame, and spot episode restarts.

Pure (no ROS): stamps are integer nanoseconds, samples are opaque objects. The simulator
publishes the ground truth before the frame that perception turns into ``/line_error``, so a
sample usually finds its ground truth waiting; one that arrives first waits until ground
truth with that stamp or a later one arrives, or until the caller declares it stale. When no
ground truth was ever received every sample is released at once, so the monitor works
without a simulator's ground truth.
"""

from collections import deque, OrderedDict
import math
from typing import Any, Deque, List, Optional, Tuple

# (stamp_ns, sample, ground truth or None)
Pair = Tuple[int, Any, Optional[Any]]


class StampPairer:
    """Match samples to ground truth by exact stamp, releasing pairs in arrival order."""

    def __init__(self, max_buffered: int = 256):
        if max_buffered < 1:
            raise ValueError(f'max_buffered must be >= 1, got {max_buffered}')
        self.max_buffered = max_buffered
        self._ground_truth: 'OrderedDict[int, Any]' = OrderedDict()
        self._latest_ground_truth_stamp: Optional[int] = None
        # (stamp_ns, sample, generation of release_stale calls when it arrived)
        self._pending: Deque[Tuple[int, Any, int]] = deque()
        self._generation = 0

    def add_ground_truth(self, stamp_ns: int, ground_truth: Any) -> List[Pair]:
        """Store ground truth; return the waiting samples it settles (paired or not)."""
        self._ground_truth[stamp_ns] = ground_truth
        self._ground_truth.move_to_end(stamp_ns)
        while len(self._ground_truth) > self.max_buffered:
            self._ground_truth.popitem(last=False)
        self._latest_ground_truth_stamp = stamp_ns
        released = []
        kept: Deque[Tuple[int, Any, int]] = deque()
        for stamp, sample, generation in self._pending:
            if stamp <= stamp_ns:
                released.append((stamp, sample, self._ground_truth.pop(stamp, None)))
            else:
                kept.append((stamp, sample, generation))
        self._pending = kept
        return released

    def add_sample(self, stamp_ns: int, sample: Any) -> List[Pair]:
        """Offer a sample; return it paired, unpaired, or nothing while it waits."""
        ground_truth = self._ground_truth.pop(stamp_ns, None)
        if ground_truth is not None:
            return [(stamp_ns, sample, ground_truth)]
        latest = self._latest_ground_truth_stamp
        if latest is None or stamp_ns <= latest:
            return [(stamp_ns, sample, None)]
        self._pending.append((stamp_ns, sample, self._generation))
        released = []
        while len(self._pending) > self.max_buffered:
            stamp, oldest, _ = self._pending.popleft()
            released.append((stamp, oldest, None))
        return released

    def release_stale(self) -> List[Pair]:
        """Release, unpaired, the samples already waiting at the previous call (call it often)."""
        released = [(stamp, sample, None) for stamp, sample, generation in self._pending
                    if generation < self._generation]
        self._pending = deque(entry for entry in self._pending if entry[2] >= self._generation)
        self._generation += 1
        return released

    def flush(self) -> List[Pair]:
        """Release every waiting sample unpaired (at shutdown)."""
        released = [(stamp, sample, None) for stamp, sample, _ in self._pending]
        self._pending.clear()
        return released


class EpisodeWatcher:
    """
    Spot an episode restart in the ground-truth stream.

    A restart is a drop of the lap count or a jump of the cumulative progress larger than
    ``jump_m`` between consecutive steps (the robot cannot cover that in one control period,
    the reset to 0 does).
    """

    def __init__(self, jump_m: float = 0.5):
        if not math.isfinite(jump_m) or jump_m <= 0.0:
            raise ValueError(f'jump_m must be finite and > 0, got {jump_m}')
        self.jump_m = jump_m
        self._progress_m: Optional[float] = None
        self._laps: Optional[float] = None

    def is_restart(self, progress_m: float, laps: float) -> bool:
        """Feed one step's ground truth; tell whether a new episode began with it."""
        restart = (self._progress_m is not None
                   and (abs(progress_m - self._progress_m) > self.jump_m
                        or laps < self._laps))
        self._progress_m = progress_m
        self._laps = laps
        return restart
