"""
``ros2 run line_error_monitor report``: evaluate controllers, write the paper's table, figures.

Every controller drives every track in lockstep with fixed seeds (see
:mod:`line_error_monitor.evaluation`); the output directory gets ``report.md`` (the paper's
Table 4, MSE in m^2 DQN vs VNS, extended with the tracking metrics per track and controller,
how each one is computed, and the figures), ``results.csv`` (the same numbers, every metric),
and PNG plots (:mod:`line_error_monitor.report_figures`): the signed error over time per
controller (the paper's Figure 10a/b), the driven trajectories over the track raster (Figure
10c) and, from a training log, the training curves (Figure 9). ``--suite generalization``
drives the tracks of :mod:`line_error_monitor.suite` instead and adds the suite's
per-controller summary (completion, progress, lap time, px and cross-track errors, the median
and worst track) and a figure of the per-track outcomes.
"""

import argparse
import csv
import math
from pathlib import Path
import re
import shlex
import sys
from typing import Dict, List, Optional, Sequence

from fwmr_sim.simulation import SimConfig
from fwmr_sim.track import TrackError
from fwmr_sim.track_specs import resolve_track
from line_error_monitor.evaluation import (DEFAULT_LOST_PATIENCE, evaluate, EvaluationError,
                                           EvaluationResult, load_controller,
                                           parse_controller_spec)
from line_error_monitor.report_figures import (plot_errors, plot_suite, plot_training,
                                               plot_trajectory)
from line_error_monitor.statistics import (METRIC_DEFINITIONS, PX_PER_M, SUMMARY_KEYS,
                                           WITHIN_THRESHOLDS_PX)
from line_error_monitor.suite import (EvaluationTrack, resolve_suite, SUITE_LOST_PATIENCE,
                                      SuiteError, SUITES, summarize, SUMMARY_COLUMNS,
                                      track_outcome)
from line_follow_contract.csv_cells import csv_cell
import numpy as np

# The default track set: the complex built-in plus three held-out generated tracks whose seeds
# are fixed here, so every report compares the same runs (dqn_agent's default training uses
# default and seed:1..3, each both ways: 1001..1003 are never trained on).
DEFAULT_TRACKS = ('default', 'seed:1001', 'seed:1002', 'seed:1003')
DEFAULT_STEPS = 3000
DEFAULT_LAPS = 1
DEFAULT_SEEDS = (0,)
TRAINING_COLUMNS = ('episode', 'n_step', 'reward', 'average_reward')
# The paper's Table 4 (Gazebo, its own track); quoted for comparison, not reproduced.
PAPER_TABLE4_MSE = {'dqn': 0.0264, 'vns': 0.0406}

# Columns of the extended Markdown table: (summary key, header, format).
TABLE_COLUMNS = (
    ('progress_m', 'progress m', '.2f'),
    ('laps', 'laps', 'g'),
    ('moving_share', 'moving', '.0%'),
    ('steps', 'steps', 'd'),
    ('lost_episodes', 'lost episodes', 'd'),
    ('lost_steps', 'lost steps', 'd'),
    ('mse_m2', 'MSE m^2', '.3e'),
    ('rmse_px', 'RMSE px', '.1f'),
    ('mean_error_px', 'mean px', '.1f'),
    ('max_abs_error_px', 'max abs px', '.0f'),
    *((f'within_{threshold}px_share', f'<= {threshold} px', '.0%')
      for threshold in WITHIN_THRESHOLDS_PX),
    ('cross_track_mean_abs_m', 'cross-track MAE m', '.4f'),
    ('cross_track_rmse_m', 'cross-track RMSE m', '.4f'),
    ('cross_track_max_abs_m', 'cross-track max m', '.3f'),
    ('lap_time_s', 'lap time s', '.1f'),
)


class ReportError(ValueError):
    """Bad report input: a missing checkpoint or training log, a malformed log, a bad option."""


class _Parser(argparse.ArgumentParser):
    """Argument errors as one line and exit status 1, like every other bad input."""

    def error(self, message: str) -> None:
        print(f'{self.prog}: error: {message}', file=sys.stderr)
        sys.exit(1)


def build_parser() -> argparse.ArgumentParser:
    """Return the command-line parser of ``report``."""
    parser = _Parser(prog='report', description=(
        'Evaluate line-following controllers in lockstep with fixed seeds and write the '
        "paper's Table 4 (extended), Figures 9 and 10 and results.csv into a directory."))
    parser.add_argument('--controller', action='append', metavar='NAME[:k=v,...]',
                        help='controller plugin to evaluate (repeatable; default: vns)')
    parser.add_argument('--checkpoint', help='also evaluate this DQN checkpoint (dqn controller)')
    parser.add_argument('--track', action='append', metavar='SPEC',
                        help='track: built-in name, seed:N, YAML path, reversed:... '
                             f'(repeatable; default: {" ".join(DEFAULT_TRACKS)})')
    parser.add_argument('--both-directions', action='store_true',
                        help='also drive every track reversed')
    parser.add_argument('--suite', choices=sorted(SUITES),
                        help='drive the tracks of this suite instead of --track, and add its '
                             'summary table and outcome figure')
    parser.add_argument('--steps', type=int, default=DEFAULT_STEPS,
                        help=f'control steps per episode at most (default: {DEFAULT_STEPS})')
    parser.add_argument('--laps', type=int, default=DEFAULT_LAPS,
                        help='end an episode after this many laps (0: run the step budget; '
                             f'default: {DEFAULT_LAPS})')
    parser.add_argument('--seed', type=int, action='append', dest='seeds', metavar='N',
                        help=f'episode seed (repeatable; default: {DEFAULT_SEEDS[0]})')
    parser.add_argument('--lost-patience', type=int,
                        help='consecutive frames without the line that end an episode as lost '
                             f'(default: {DEFAULT_LOST_PATIENCE}, with --suite '
                             f'{SUITE_LOST_PATIENCE})')
    parser.add_argument('--training-log', metavar='EPISODES_CSV',
                        help="the agent's episodes.csv, for Figure 9")
    parser.add_argument('--out', default='report', help='output directory (default: report)')
    return parser


def read_training_log(path: str) -> Dict[str, np.ndarray]:
    """Read the numeric columns of a ``dqn_agent`` ``episodes.csv`` (raises ReportError)."""
    try:
        with open(path, newline='') as stream:
            rows = list(csv.DictReader(stream))
    except OSError as error:
        raise ReportError(f'cannot read training log {path}: {error.strerror}') from None
    if not rows:
        raise ReportError(f'training log {path} has no episodes')
    missing = [name for name in TRAINING_COLUMNS if name not in rows[0]]
    if missing:
        raise ReportError(f'training log {path} lacks column(s) {", ".join(missing)}')
    columns = {}
    for name in rows[0]:
        try:
            # nan (empty in logs of earlier versions): a value the agent could not know.
            columns[name] = np.array([float(row[name]) if row[name] else math.nan
                                      for row in rows])
        except (TypeError, ValueError):
            if name in TRAINING_COLUMNS:
                raise ReportError(f'training log {path}: column {name} is not numeric') from None
    return columns


def result_row(result: EvaluationResult) -> Dict[str, object]:
    """Return the CSV/table row of one evaluation: identifiers, every metric, episode counts."""
    row = {'track': result.track.name, 'controller': result.controller,
           'track_length_m': result.track.length, 'episodes': len(result.episodes),
           'lost_episodes': result.lost_episodes}
    row.update(result.summary)
    row['lap_time_s'] = track_outcome(result).lap_time_s
    row['wall_time_s'] = result.wall_time_s
    return row


def write_results_csv(results: Sequence[EvaluationResult], path: Path) -> None:
    """Write one row per (track, controller) with every metric."""
    rows = [result_row(result) for result in results]
    with open(path, 'w', newline='') as stream:
        writer = csv.DictWriter(stream, fieldnames=list(rows[0]))
        writer.writeheader()
        for row in rows:
            writer.writerow({key: csv_cell(value) for key, value in row.items()})


def _cell(value, spec: str) -> str:
    if isinstance(value, float) and math.isnan(value):
        return 'n/a'
    return format(int(value) if spec == 'd' else value, spec)


def _table_head(labels: Sequence[str], figures: Sequence[str]) -> List[str]:
    """Return a Markdown table's header and rule: label columns, then right-aligned figures."""
    return ['| ' + ' | '.join([*labels, *figures]) + ' |',
            '|' + '---|' * len(labels) + '---:|' * len(figures)]


def suite_section(name: str, results: Sequence[EvaluationResult], notes: Sequence[str],
                  figure: str) -> List[str]:
    """Return the Markdown of a suite's summary: one row per controller, notes, the figure."""
    controllers = list(dict.fromkeys(result.controller for result in results))
    summaries = {controller: summarize([track_outcome(result) for result in results
                                        if result.controller == controller])
                 for controller in controllers}
    tracks = next(iter(summaries.values()))['tracks']
    lines = [f'## Suite `{name}`: {tracks} tracks never trained on', '',
             *_table_head(['controller'], [header for _, header, _ in SUMMARY_COLUMNS])]
    for controller, summary in summaries.items():
        lines.append(f'| {controller} | ' + ' | '.join(
            str(summary[key]) if spec == 's' else _cell(summary[key], spec)
            for key, _, spec in SUMMARY_COLUMNS) + ' |')
    lines += ['', 'Completion: laps finished (one per episode) over episodes; progress: the '
              'mean over tracks of the progress share of one lap; lap time: the median over '
              'the lapped tracks; px and m figures: medians over tracks (the worst one '
              'beside); tracks rank by laps finished, then progress, then RMSE px, and the '
              'median and worst track are the middle and the last of that order. Every track '
              'is in the extended table below.']
    lines += [''] + [f'- {note}' for note in notes] + ['', f'![suite outcomes]({figure})', '']
    return lines


def markdown_report(results: Sequence[EvaluationResult], figures: Dict[str, List[str]],
                    settings: Dict[str, object], command: str,
                    suite: Sequence[str] = ()) -> str:
    """Return report.md: setup, a suite's summary, Table 4, the extended table, definitions."""
    controllers = list(dict.fromkeys(result.controller for result in results))
    tracks = list(dict.fromkeys(result.track.name for result in results))
    by_key = {(result.track.name, result.controller): result for result in results}
    lines = ['# Line-following evaluation', '', f'Command: `{command}`', '', '## Setup', '']
    lines += [f'- {key}: {value}' for key, value in settings.items()]
    lines += ['- tracks: ' + ', '.join(
        f'`{name}` ({by_key[(name, controllers[0])].track.length:.2f} m)' for name in tracks)]
    lines += ['', *suite]
    lines += ['', "## Table 4 (the paper's metric): MSE in m^2", '',
              *_table_head(['track'], controllers)]
    for track in tracks:
        lines.append(f'| {track} | ' + ' | '.join(
            _cell(by_key[(track, name)].summary['mse_m2'], '.3e') for name in controllers)
            + ' |')
    lines += ['', f"The paper reports MSE {PAPER_TABLE4_MSE['dqn']} (DQN) and "
              f"{PAPER_TABLE4_MSE['vns']} (VNS) on its Gazebo track. It converts px to m with "
              f'1 m = {PX_PER_M} px ("100 px is around 2.6 cm"); at that scale an MSE of 0.0264 '
              'm^2 would be a 16 cm RMS error, wider than the whole 480-px frame (12.7 cm), '
              'while its error plots stay within +-200 px: its numbers read like RMS errors in '
              'm (0.0264 m = 100 px). We report `mse_m2` exactly as defined below, and '
              '`rmse_m` next to it in results.csv.', '',
              '## Extended results (progress first: error statistics alone flatter a robot '
              'that parks on the line)', '',
              *_table_head(['track', 'controller'],
                           [header for _, header, _ in TABLE_COLUMNS])]
    for result in results:
        row = result_row(result)
        lines.append(f'| {result.track.name} | {result.controller} | ' + ' | '.join(
            _cell(row[key], spec) for key, _, spec in TABLE_COLUMNS) + ' |')
    lines += ['', '## How each metric is computed', '',
              '- One step is one control period: the controller commands, the simulator '
              'advances, the camera frame is rendered and measured. The signed error is '
              '`X_setpoint - X_feedback` in px of a 480-px-wide frame (positive: the line is '
              'right of the image centre), the same number as `/line_error`.',
              '- An episode starts at the track start pose and ends after the step budget, the '
              'lap target, or `lost_patience` consecutive frames without the line (a lost '
              'episode; its steps still count).',
              '- `lost_episodes`: episodes that ended with the line lost.']
    lines += [f'- `{key}`: {METRIC_DEFINITIONS[key]}' for key in SUMMARY_KEYS]
    lines += ['', '## Figures', '']
    for caption, paths in figures.items():
        lines += [f'### {caption}', ''] + [f'![{caption}]({path})' for path in paths] + ['']
    return '\n'.join(lines)


def _slug(index: int, name: str) -> str:
    return f'{index:02d}_' + (re.sub(r'[^A-Za-z0-9_.-]+', '_', name).strip('_') or 'track')


def _controller_specs(args) -> List[str]:
    if args.checkpoint is not None and not Path(args.checkpoint).is_file():
        raise ReportError(f'checkpoint {args.checkpoint} does not exist')
    specs = list(args.controller or ['vns'])
    if args.checkpoint is not None:
        specs.insert(0, f'dqn:checkpoint={args.checkpoint}')
    return specs


def _labels(specs: Sequence[str]) -> List[str]:
    names = [parse_controller_spec(spec)[0] for spec in specs]
    return [name if names.count(name) == 1 else spec for name, spec in zip(names, specs)]


def _evaluation_tracks(args) -> List[EvaluationTrack]:
    if args.suite is not None:
        if args.track or args.both_directions:
            raise ReportError('--suite drives its own tracks: give no --track or '
                              '--both-directions with it')
        return resolve_suite(args.suite)
    track_specs = list(args.track or DEFAULT_TRACKS)
    if args.both_directions:
        track_specs += [f'reversed:{spec}' for spec in track_specs]
    return [EvaluationTrack(resolve_track(spec), SimConfig(), 0) for spec in track_specs]


def run(args, command: str) -> Path:
    """Check every input, evaluate, and write the report; return the report path."""
    if args.lost_patience is None:
        args.lost_patience = DEFAULT_LOST_PATIENCE if args.suite is None else SUITE_LOST_PATIENCE
    if args.steps < 1 or args.laps < 0 or args.lost_patience < 1:
        raise ReportError('--steps and --lost-patience must be >= 1 and --laps >= 0')
    specs = _controller_specs(args)
    tracks = _evaluation_tracks(args)
    training_log = read_training_log(args.training_log) if args.training_log else None
    controllers = [load_controller(spec) for spec in specs]
    labels = _labels(specs)
    seeds = args.seeds or list(DEFAULT_SEEDS)
    out = Path(args.out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise ReportError(f'cannot create output directory {out}: {error.strerror}') from None

    results = []
    figures: Dict[str, List[str]] = {'Figure 10a/b: signed error over time': [],
                                     'Figure 10c: driven trajectory': []}
    for index, item in enumerate(tracks):
        track = item.track
        track_results = []
        for label, controller in zip(labels, controllers):
            result = evaluate(controller, track, seeds=[seed + item.seed_offset for seed in seeds],
                              steps=args.steps, laps=args.laps or None,
                              lost_patience=args.lost_patience, sim_config=item.sim_config,
                              controller_name=label)
            summary = result.summary
            print(f'[report] {label} on {track.name}: {summary["progress_m"]:.2f} m, '
                  f'{summary["laps"]:g} laps, {summary["steps"]} steps, RMSE '
                  f'{summary["rmse_px"]:.1f} px, lost episodes {result.lost_episodes} '
                  f'({result.wall_time_s:.1f} s)', file=sys.stderr, flush=True)
            track_results.append(result)
        slug = _slug(index, track.name)
        plot_errors(track.name, track_results, out / f'fig10_error_{slug}.png')
        plot_trajectory(track, track_results, out / f'fig10_trajectory_{slug}.png')
        figures['Figure 10a/b: signed error over time'].append(f'fig10_error_{slug}.png')
        figures['Figure 10c: driven trajectory'].append(f'fig10_trajectory_{slug}.png')
        results += track_results
    if training_log is not None:
        plot_training(training_log, out / 'fig9_training.png')
        figures['Figure 9: training (n_step, reward and average reward per episode)'] = [
            'fig9_training.png']
    write_results_csv(results, out / 'results.csv')
    suite = []
    if args.suite is not None:
        plot_suite({label: [track_outcome(result) for result in results
                            if result.controller == label] for label in labels},
                   out / 'suite_outcomes.png')
        suite = suite_section(args.suite, results, [item.note for item in tracks if item.note],
                              'suite_outcomes.png')
    settings = {'controllers': ', '.join(f'`{label}` = `{spec}`'
                                         for label, spec in zip(labels, specs)),
                'seeds': ', '.join(map(str, seeds)) + (
                    '' if args.suite is None else " (plus each suite track's floor seed)"),
                'step budget per episode': args.steps,
                'lap target': args.laps or 'none',
                'lost patience (frames)': args.lost_patience,
                'training log': args.training_log or 'none'}
    report = out / 'report.md'
    report.write_text(markdown_report(results, figures, settings, command, suite))
    return report


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Run the report CLI; bad inputs print one error line and return 1."""
    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(argv)
    try:
        report = run(args, shlex.join(['report', *argv]))
    except (ReportError, EvaluationError, TrackError, SuiteError) as error:
        print(f'report: error: {error}', file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print('report: interrupted', file=sys.stderr)
        return 130
    print(f'[report] wrote {report}', file=sys.stderr)
    return 0


if __name__ == '__main__':
    sys.exit(main())
