"""
Track suites of ``report --suite NAME`` and their per-controller summary (core: no rclpy).

The ``generalization`` suite holds tracks no training run sees: dqn_agent's default training
drives ``default`` and ``seed:1..3`` (both ways), its held-out evaluation ``seed:901..903``; the
suite's procedural tracks use seeds 1001..1003, and the hand-drawn tracks are map_server files
shipped in ``fwmr_sim/tracks``. It covers procedural kinds, both directions, line widths of
1.2-5 cm, randomized floors, and joins and turns where the line leaves the camera's view.

A procedural kind the installed track resolver does not know yet (``'zigzag:N'`` ...) is
replaced by the shipped track of the same kind, on a randomized floor, so the suite keeps its
size and its kinds; the report names every replacement.
"""

from dataclasses import dataclass, fields, replace
import math
from pathlib import Path
from typing import Dict, List, Optional, Sequence, Tuple

from ament_index_python.packages import get_package_share_directory
from fwmr_sim.simulation import SimConfig
from fwmr_sim.track import Track, TrackError
from fwmr_sim.track_specs import resolve_track
from line_error_monitor.evaluation import EvaluationResult
import numpy as np

SHIPPED_PREFIX = 'shipped:'
REVERSED_PREFIX = 'reversed:'
# A longer patience than a single report's: the VNS search (and a DQN that learned to
# recover) needs time to turn back onto a line that left the view (60 frames at 0.5 rad/s is
# a 170-degree turn).
SUITE_LOST_PATIENCE = 60
# The simulator's randomized parts (those it has) that make a "randomized floor": its look, not
# its geometry or dynamics (the suite sets the line width itself; camera and motion stay
# nominal).
RANDOM_FLOOR_PARTS = ('randomize_floor', 'randomize_shade', 'randomize_texture',
                      'randomize_lighting')


class SuiteError(ValueError):
    """An unknown suite, or a suite track that cannot be built."""


@dataclass(frozen=True)
class SuiteTrack:
    """
    One track of a suite: a track spec and how it is varied.

    ``spec``: a track spec (``resolve_track``), or ``shipped:NAME`` for
    ``share/fwmr_sim/tracks/NAME.yaml``, either one optionally prefixed with ``reversed:``;
    ``line_width``: m, replaces the track's own (only where the floor is rasterized from the
    centreline: a track file's own image keeps the line it shows); ``randomize_floor``: a
    random floor appearance drawn from the episode seed plus ``floor_seed``; ``fallback``: the
    shipped track (``shipped:NAME``) that stands in while ``spec``'s kind is unknown.
    """

    spec: str
    line_width: Optional[float] = None
    randomize_floor: bool = False
    floor_seed: int = 0
    fallback: Optional[str] = None


@dataclass(frozen=True)
class EvaluationTrack:
    """
    A track ready to evaluate: the track, its simulator settings, an episode-seed offset.

    ``note`` says where a suite track came from when a fallback stands in for it.
    """

    track: Track
    sim_config: SimConfig
    seed_offset: int
    note: str = ''


def _both(spec: str, **variation) -> Tuple[SuiteTrack, SuiteTrack]:
    return SuiteTrack(spec, **variation), SuiteTrack(REVERSED_PREFIX + spec, **variation)


# Each procedural kind twice (one each way, differing in seed, width and floor); its fallback
# is the shipped track of that kind on a random floor, so it never repeats a hand-drawn entry.
_PROCEDURAL = tuple(
    SuiteTrack(spec, line_width=width, randomize_floor=True, floor_seed=index + 1,
               fallback=fallback)
    for index, (spec, width, fallback) in enumerate((
        ('zigzag:1001', 0.03, 'shipped:zigzag'),
        ('reversed:zigzag:1002', 0.012, 'reversed:shipped:zigzag'),
        ('hairpin:1001', 0.02, 'shipped:hairpins'),
        ('reversed:hairpin:1002', 0.05, 'reversed:shipped:hairpins'),
        ('schain:1001', 0.015, 'shipped:schain'),
        ('reversed:schain:1003', 0.035, 'reversed:shipped:schain'),
        ('straights:1001', 0.05, 'shipped:long_straights'),
        ('reversed:straights:1002', 0.012, 'reversed:shipped:long_straights'),
        ('acute:1001', 0.02, 'shipped:acute_join'),
        ('reversed:acute:1003', 0.04, 'reversed:shipped:acute_join'))))
_MIXED = (
    SuiteTrack('seed:1001', line_width=0.012),
    SuiteTrack('reversed:seed:1002', line_width=0.05),
    SuiteTrack('seed:1003', randomize_floor=True, floor_seed=11),
    SuiteTrack('reversed:seed:1001', line_width=0.015, randomize_floor=True, floor_seed=12),
)
_HAND_DRAWN = (*_both('shipped:bean_thin'), *_both('shipped:zigzag'),
               *_both('shipped:hairpins'), *_both('shipped:acute_join'),
               SuiteTrack('shipped:schain'), SuiteTrack('reversed:shipped:long_straights'))

SUITES: Dict[str, Tuple[SuiteTrack, ...]] = {
    'generalization': _HAND_DRAWN + _PROCEDURAL + _MIXED,
}


def shipped_track_path(name: str) -> Path:
    """Return ``share/fwmr_sim/tracks/NAME.yaml`` of the installed fwmr_sim."""
    return Path(get_package_share_directory('fwmr_sim')) / 'tracks' / f'{name}.yaml'


def _resolve_spec(spec: str) -> Track:
    if spec.startswith(REVERSED_PREFIX):
        return _resolve_spec(spec[len(REVERSED_PREFIX):]).reversed()
    if spec.startswith(SHIPPED_PREFIX):
        return resolve_track(str(shipped_track_path(spec[len(SHIPPED_PREFIX):])))
    return resolve_track(spec)


def _label(spec: str, track: Track, entry: SuiteTrack) -> str:
    base = spec.replace(SHIPPED_PREFIX, '')
    width = f'{track.line_width * 100:.1f} cm'
    return f'{base} {width}' + (' rnd floor' if entry.randomize_floor else '')


def resolve_suite_track(entry: SuiteTrack, sim_config: Optional[SimConfig] = None
                        ) -> EvaluationTrack:
    """Build one suite track (raises SuiteError when neither it nor its fallback resolves)."""
    note = ''
    spec = entry.spec
    try:
        track = _resolve_spec(spec)
    except TrackError as error:
        if entry.fallback is None or not str(error).startswith('unknown track'):
            raise SuiteError(f'suite track {spec!r}: {error}') from None
        note = f'{spec} is not a known track kind here: {entry.fallback} stands in'
        spec = entry.fallback
        try:
            track = _resolve_spec(spec)
        except TrackError as fallback_error:
            raise SuiteError(f'suite track {spec!r}: {fallback_error}') from None
    if entry.line_width is not None and getattr(track, 'floor', None) is None:
        track = replace(track, line_width=entry.line_width)
    track = replace(track, name=_label(spec, track, entry))
    return EvaluationTrack(track, suite_sim_config(entry.randomize_floor, sim_config),
                           entry.floor_seed, note)


def suite_sim_config(randomize_floor: bool, sim_config: Optional[SimConfig] = None
                     ) -> SimConfig:
    """Return ``sim_config`` with every randomized part off but, if asked, the floor's look."""
    switches = {item.name: randomize_floor and item.name in RANDOM_FLOOR_PARTS
                for item in fields(SimConfig) if item.name.startswith('randomize_')}
    return replace(sim_config or SimConfig(), **switches)


def resolve_suite(name: str, sim_config: Optional[SimConfig] = None
                  ) -> List[EvaluationTrack]:
    """Build every track of the suite ``name`` (raises SuiteError)."""
    if name not in SUITES:
        raise SuiteError(f'unknown suite {name!r} (known: {", ".join(SUITES)})')
    return [resolve_suite_track(entry, sim_config) for entry in SUITES[name]]


@dataclass(frozen=True)
class TrackOutcome:
    """One controller's outcome on one track, as the suite summary ranks it."""

    track: str
    track_length_m: float
    episodes: int
    laps_finished: int
    progress_m: float
    lap_time_s: float
    rmse_px: float
    within_100px_share: float
    cross_track_mean_abs_m: float
    cross_track_rmse_m: float

    @property
    def progress_share(self) -> float:
        """Return progress over the distance of one lap per episode, at most 1."""
        target = self.track_length_m * self.episodes
        return max(0.0, min(1.0, self.progress_m / target)) if target > 0.0 else math.nan

    def rank_key(self) -> Tuple[float, float, float]:
        """Return a sort key, best first: more laps, more progress, lower RMSE px."""
        rmse = self.rmse_px if math.isfinite(self.rmse_px) else math.inf
        return (-self.laps_finished / self.episodes, -_finite_or(self.progress_share, 0.0),
                rmse)


def track_outcome(result: EvaluationResult) -> TrackOutcome:
    """Return the outcome of one evaluation (one lap target per episode)."""
    summary = result.summary
    lap_times = [episode.lap_time_s for episode in result.episodes]
    return TrackOutcome(
        track=result.track.name, track_length_m=result.track.length,
        episodes=len(result.episodes),
        laps_finished=sum(episode.laps >= 1 for episode in result.episodes),
        progress_m=summary['progress_m'], lap_time_s=_median(lap_times),
        rmse_px=summary['rmse_px'], within_100px_share=summary['within_100px_share'],
        cross_track_mean_abs_m=summary['cross_track_mean_abs_m'],
        cross_track_rmse_m=summary['cross_track_rmse_m'])


# Columns of the suite summary table: (key, header, format).
SUMMARY_COLUMNS = (
    ('completion_rate', 'completion (laps / tracks)', '.0%'),
    ('progress_share', 'progress (mean share of a lap)', '.0%'),
    ('lap_time_s', 'lap time s (median of lapped)', '.1f'),
    ('rmse_px', 'RMSE px (median)', '.1f'),
    ('worst_rmse_px', 'RMSE px (worst)', '.1f'),
    ('within_100px_share', 'within +-100 px (mean)', '.0%'),
    ('worst_within_100px_share', 'within +-100 px (worst)', '.0%'),
    ('cross_track_mean_abs_m', 'cross-track MAE m (median)', '.4f'),
    ('cross_track_rmse_m', 'cross-track RMSE m (median)', '.4f'),
    ('median_track', 'median track', 's'),
    ('worst_track', 'worst track', 's'),
)


def summarize(outcomes: Sequence[TrackOutcome]) -> Dict[str, object]:
    """
    Return one controller's suite summary, keyed as :data:`SUMMARY_COLUMNS`.

    Completion rate: laps finished (one lap target per episode) over episodes; px and metre
    figures are medians over tracks, and worst values across tracks; tracks are ranked by
    laps finished, then progress, then RMSE px, and the median and worst tracks name the
    middle and the last of that order.
    """
    if not outcomes:
        raise SuiteError('a suite summary needs at least one track')
    ranked = sorted(outcomes, key=TrackOutcome.rank_key)
    episodes = sum(outcome.episodes for outcome in outcomes)
    lap_times = [outcome.lap_time_s for outcome in outcomes if math.isfinite(outcome.lap_time_s)]
    rmse = [outcome.rmse_px if math.isfinite(outcome.rmse_px) else math.inf
            for outcome in outcomes]
    within = [outcome.within_100px_share for outcome in outcomes]
    return {
        'tracks': len(outcomes),
        'completion_rate': sum(outcome.laps_finished for outcome in outcomes) / episodes,
        'progress_share': _mean([outcome.progress_share for outcome in outcomes]),
        'lap_time_s': _median(lap_times),
        'rmse_px': float(np.median(rmse)),
        'worst_rmse_px': max(rmse),
        'within_100px_share': _mean(within),
        'worst_within_100px_share': min(within),
        'cross_track_mean_abs_m': _median([outcome.cross_track_mean_abs_m
                                           for outcome in outcomes]),
        'cross_track_rmse_m': _median([outcome.cross_track_rmse_m for outcome in outcomes]),
        'median_track': _describe(ranked[(len(ranked) - 1) // 2]),
        'worst_track': _describe(ranked[-1]),
    }


def _describe(outcome: TrackOutcome) -> str:
    return (f'{outcome.track} ({outcome.laps_finished}/{outcome.episodes} laps, '
            f'{outcome.progress_share:.0%}, {outcome.rmse_px:.1f} px)')


def _finite_or(value: float, default: float) -> float:
    return value if math.isfinite(value) else default


def _mean(values: Sequence[float]) -> float:
    finite = [value for value in values if math.isfinite(value)]
    return sum(finite) / len(finite) if finite else math.nan


def _median(values: Sequence[float]) -> float:
    finite = [value for value in values if math.isfinite(value)]
    return float(np.median(finite)) if finite else math.nan
