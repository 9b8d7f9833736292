# noqa: A005 (the contract names it line_error_monitor.statistics; the package scopes it)
"""
Streaming line-tracking statistics (pure: no ROS, numpy-free hot path).

One step is one camera frame: a signed image error in px (``X_setpoint - X_feedback`` of a
480-px-wide frame, contract ``/line_error``), whether the line was seen, and optionally the
simulator's ground truth for the same frame (signed cross-track distance in m, progress along
the track in m since the episode start, laps completed).

How each figure is computed (the report quotes :data:`METRIC_DEFINITIONS` verbatim):

* Progress and laps come first: error statistics alone flatter a robot that parks on the line.
  The simulator reports cumulative progress since the episode start, so the statistics sum the
  per-step increments (the first step of an episode counts from 0). Call
  :meth:`TrackingStatistics.start_episode` when an episode restarts so the increment does not
  see the reset as a jump backwards.
* Steps where the line is lost (``seen`` false, or a non-finite error) are excluded from every
  px statistic and counted apart (``lost_steps``); shares "within N px" are taken over all
  steps, so a lost step counts as outside.
* The paper's metric: ``error_m = error_px / 3779.52`` (its 1 m = 3779.52 px), and
  ``mse_m2 = mean(error_m ** 2)`` over the seen steps, i.e. ``mse_px2 / 3779.52 ** 2``.

Memory is O(1) without a window (running sums only) and O(window) with one (the last
``window`` steps are kept and folded on :meth:`TrackingStatistics.summary`).
"""

from collections import deque
from dataclasses import dataclass, field
import math
from typing import Deque, Dict, Optional, Tuple

PX_PER_M = 3779.52
WITHIN_THRESHOLDS_PX = (80, 100, 120, 220)
DEFAULT_MOVING_THRESHOLD_M = 0.005

METRIC_DEFINITIONS: Dict[str, str] = {
    'progress_m': 'progress along the track centreline in m: sum over steps of the increase of '
                  'the ground-truth arc length since the episode start (backwards driving '
                  'subtracts)',
    'laps': 'laps completed, summed over episodes (ground truth)',
    'moving_share': 'share of steps with ground truth whose progress increment exceeded the '
                    'moving threshold (default 0.005 m per step)',
    'steps': 'number of camera frames (control steps) counted',
    'lost_steps': 'steps where the line was not seen (or the error was not finite); excluded '
                  'from every px statistic',
    'lost_share': 'lost_steps / steps',
    'mean_error_px': 'mean of the signed error X_setpoint - X_feedback in px (480-px-wide '
                     'frame) over the seen steps',
    'mse_px2': 'mean of error_px ** 2 over the seen steps',
    'rmse_px': 'sqrt(mse_px2)',
    'mse_m2': "the paper's Table 4 metric: mean((error_px / 3779.52) ** 2) over the seen "
              'steps, in m^2 (1 m = 3779.52 px as in the paper)',
    'rmse_m': 'sqrt(mse_m2) = rmse_px / 3779.52, in m',
    'max_abs_error_px': 'largest |error_px| over the seen steps',
    **{f'within_{threshold}px_share': f'share of all steps (lost ones count as outside) with '
                                      f'|error_px| <= {threshold}'
       for threshold in WITHIN_THRESHOLDS_PX},
    'ground_truth_steps': 'steps that came with ground truth',
    'cross_track_mean_abs_m': 'mean |signed distance of the camera footprint centre to the '
                              'line centreline| in m over the steps with ground truth',
    'cross_track_rmse_m': 'sqrt(mean(cross_track_m ** 2)) over the steps with ground truth',
    'cross_track_max_abs_m': 'largest |cross_track_m| over the steps with ground truth',
}
SUMMARY_KEYS: Tuple[str, ...] = tuple(METRIC_DEFINITIONS)


@dataclass
class _Totals:
    """Running sums of the steps seen so far; every field merges by addition or max."""

    steps: int = 0
    lost_steps: int = 0
    error_sum: float = 0.0
    error_square_sum: float = 0.0
    max_abs_error: float = 0.0
    within_counts: list = field(default_factory=lambda: [0] * len(WITHIN_THRESHOLDS_PX))
    ground_truth_steps: int = 0
    cross_track_abs_sum: float = 0.0
    cross_track_square_sum: float = 0.0
    cross_track_max_abs: float = 0.0
    progress_steps: int = 0
    progress_sum: float = 0.0
    moving_steps: int = 0
    laps_sum: float = 0.0

    def add(self, step: '_Step', moving_threshold_m: float) -> None:
        error_px, cross_track_m, progress_delta_m, laps_delta = step
        self.steps += 1
        if math.isnan(error_px):
            self.lost_steps += 1
        else:
            abs_error = abs(error_px)
            self.error_sum += error_px
            self.error_square_sum += error_px * error_px
            self.max_abs_error = max(self.max_abs_error, abs_error)
            for index, threshold in enumerate(WITHIN_THRESHOLDS_PX):
                if abs_error <= threshold:
                    self.within_counts[index] += 1
        if not math.isnan(cross_track_m):
            self.ground_truth_steps += 1
            self.cross_track_abs_sum += abs(cross_track_m)
            self.cross_track_square_sum += cross_track_m * cross_track_m
            self.cross_track_max_abs = max(self.cross_track_max_abs, abs(cross_track_m))
        if not math.isnan(progress_delta_m):
            self.progress_steps += 1
            self.progress_sum += progress_delta_m
            if progress_delta_m > moving_threshold_m:
                self.moving_steps += 1
        if not math.isnan(laps_delta):
            self.laps_sum += laps_delta

    def merge(self, other: '_Totals') -> None:
        for name in ('steps', 'lost_steps', 'error_sum', 'error_square_sum', 'ground_truth_steps',
                     'cross_track_abs_sum', 'cross_track_square_sum', 'progress_steps',
                     'progress_sum', 'moving_steps', 'laps_sum'):
            setattr(self, name, getattr(self, name) + getattr(other, name))
        self.max_abs_error = max(self.max_abs_error, other.max_abs_error)
        self.cross_track_max_abs = max(self.cross_track_max_abs, other.cross_track_max_abs)
        self.within_counts = [a + b for a, b in zip(self.within_counts, other.within_counts)]

    def summary(self) -> Dict[str, float]:
        seen = self.steps - self.lost_steps
        mse_px2 = _ratio(self.error_square_sum, seen)
        cross_track_mse = _ratio(self.cross_track_square_sum, self.ground_truth_steps)
        result = {
            'progress_m': self.progress_sum,
            'laps': self.laps_sum,
            'moving_share': _ratio(self.moving_steps, self.progress_steps),
            'steps': self.steps,
            'lost_steps': self.lost_steps,
            'lost_share': _ratio(self.lost_steps, self.steps),
            'mean_error_px': _ratio(self.error_sum, seen),
            'mse_px2': mse_px2,
            'rmse_px': math.sqrt(mse_px2),
            'mse_m2': mse_px2 / PX_PER_M ** 2,
            'rmse_m': math.sqrt(mse_px2) / PX_PER_M,
            'max_abs_error_px': self.max_abs_error if seen else math.nan,
        }
        for threshold, count in zip(WITHIN_THRESHOLDS_PX, self.within_counts):
            result[f'within_{threshold}px_share'] = _ratio(count, self.steps)
        result.update({
            'ground_truth_steps': self.ground_truth_steps,
            'cross_track_mean_abs_m': _ratio(self.cross_track_abs_sum, self.ground_truth_steps),
            'cross_track_rmse_m': math.sqrt(cross_track_mse),
            'cross_track_max_abs_m': (self.cross_track_max_abs if self.ground_truth_steps
                                      else math.nan),
        })
        return result


# (error_px or NaN when lost, cross_track_m, progress increment m, laps increment; NaN = absent)
_Step = Tuple[float, float, float, float]


class TrackingStatistics:
    """
    Streaming statistics of a line follower's tracking, whole-run or over a bounded window.

    ``window`` > 0 keeps only the last ``window`` steps (a moving window); ``None`` or 0
    accumulates everything in O(1) memory. See the module docstring for the definitions.
    """

    def __init__(self, window: Optional[int] = None,
                 moving_threshold_m: float = DEFAULT_MOVING_THRESHOLD_M):
        if window is not None and window < 0:
            raise ValueError(f'window must be >= 0 (0 = whole run), got {window}')
        if not math.isfinite(moving_threshold_m) or moving_threshold_m < 0.0:
            raise ValueError(f'moving_threshold_m must be finite and >= 0, got '
                             f'{moving_threshold_m}')
        self.window = window or None
        self.moving_threshold_m = moving_threshold_m
        self._totals = _Totals()
        self._recent: Optional[Deque[_Step]] = (deque(maxlen=self.window) if self.window
                                                else None)
        self._last_progress_m = 0.0
        self._last_laps = 0.0

    def add(self, error_px: float, seen: bool = True, cross_track_m: Optional[float] = None,
            progress_m: Optional[float] = None, laps: Optional[float] = None) -> None:
        """
        Count one step.

        ``error_px`` is ignored when ``seen`` is false; a non-finite error counts as lost.
        ``progress_m`` and ``laps`` are the simulator's cumulative values since the episode
        start; non-finite or ``None`` ground-truth values count as absent.
        """
        error = float(error_px) if seen and _finite(error_px) else math.nan
        cross_track = float(cross_track_m) if _finite(cross_track_m) else math.nan
        progress_delta = math.nan
        if _finite(progress_m):
            progress_delta = float(progress_m) - self._last_progress_m
            self._last_progress_m = float(progress_m)
        laps_delta = math.nan
        if _finite(laps):
            laps_delta = float(laps) - self._last_laps
            self._last_laps = float(laps)
        step = (error, cross_track, progress_delta, laps_delta)
        if self._recent is None:
            self._totals.add(step, self.moving_threshold_m)
        else:
            self._recent.append(step)

    def start_episode(self) -> None:
        """Mark an episode restart: progress and laps count again from 0, totals are kept."""
        self._last_progress_m = 0.0
        self._last_laps = 0.0

    def reset(self) -> None:
        """Forget every step (and start a new episode)."""
        self._totals = _Totals()
        if self._recent is not None:
            self._recent.clear()
        self.start_episode()

    def merge(self, other: 'TrackingStatistics') -> None:
        """
        Add the steps of ``other`` (its window, if it has one) to these whole-run totals.

        A windowed instance cannot take merges: its meaning is "the last N steps".
        """
        if self._recent is not None:
            raise ValueError('cannot merge into windowed statistics (window='
                             f'{self.window}); merge into whole-run statistics instead')
        self._totals.merge(other._current_totals())

    def summary(self) -> Dict[str, float]:
        """
        Return the figures keyed as :data:`SUMMARY_KEYS` (progress first); NaN where undefined.

        Counts are ints, everything else floats.
        """
        return self._current_totals().summary()

    @property
    def steps(self) -> int:
        """Return the number of steps currently counted (at most ``window`` when windowed)."""
        return len(self._recent) if self._recent is not None else self._totals.steps

    def _current_totals(self) -> _Totals:
        if self._recent is None:
            return self._totals
        totals = _Totals()
        for step in self._recent:
            totals.add(step, self.moving_threshold_m)
        return totals


def _finite(value) -> bool:
    return value is not None and math.isfinite(value)


def _ratio(numerator: float, denominator: int) -> float:
    return numerator / denominator if denominator else math.nan
