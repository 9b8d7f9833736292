"""
Signs of a degenerate policy: judged by what the robot does, not by its line error.

A robot that dithers or turns in place keeps the line near the image centre, so its error
statistics look good; its share of forward actions and its progress along the track do not.
"""

from dataclasses import dataclass
import math
from typing import Sequence

import numpy as np

# Episodes judged (the last ones); a verdict needs half of them.
HEALTH_WINDOW = 20
# A policy more random than this is not judged: random exploration is degenerate by nature.
JUDGED_EPSILON = 0.5
MIN_FORWARD_SHARE = 0.2
MIN_PROGRESS_M = 0.5


@dataclass(frozen=True)
class Health:
    """Signs of a degenerate policy over the last episodes (judge by progress, not error)."""

    episodes: int
    forward_share: float
    progress_m: float
    laps: float
    warning: str


def judge_health(recent: Sequence[tuple[float, float, float]], epsilon: float) -> Health:
    """
    Return the mean forward share, progress and laps of ``recent`` episodes, and a warning.

    ``recent``: one ``(forward_share, progress_m, laps)`` per episode (NaN: no ground truth).
    """
    if not recent:
        return Health(0, math.nan, math.nan, math.nan, '')
    shares, progress, laps = (np.array(column, dtype=float) for column in zip(*recent))
    forward_share = float(np.mean(shares))
    mean_progress = float(np.nanmean(progress)) if np.isfinite(progress).any() else math.nan
    mean_laps = float(np.nanmean(laps)) if np.isfinite(laps).any() else math.nan
    warning = ''
    if epsilon <= JUDGED_EPSILON and len(recent) >= HEALTH_WINDOW // 2:
        if forward_share < MIN_FORWARD_SHARE:
            warning = (f'degenerate policy? only {forward_share:.0%} of actions drive '
                       'forward (turning in place)')
        elif math.isfinite(mean_progress) and abs(mean_progress) < MIN_PROGRESS_M:
            warning = (f'degenerate policy? episodes progress only {mean_progress:.2f} m '
                       'along the track')
    return Health(len(recent), forward_share, mean_progress, mean_laps, warning)
