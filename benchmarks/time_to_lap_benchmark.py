#!/usr/bin/env python3
"""
Time to lap: how many steps and minutes of training until every held-out track is lapped.

Trains the ``default`` preset in one process (``dqn_agent.inprocess``, learner process as in
the graph) once per seed, with the held-out evaluation of ``train`` (``eval_interval``,
``eval_tracks``), and reads each run's ``eval.csv``. Prints per seed and as the median over
the seeds: the first evaluation at which every held-out track was lapped, in environment steps
and minutes of training; the first at which it also tracked the line at least as closely as
the image-moment baseline (VNS, 20 px dead band, mean RMSE over the same tracks, measured here
first); and the first from which every later evaluation did so too.

    python benchmarks/time_to_lap_benchmark.py --seeds 0,1,2 --steps 60000
    python benchmarks/time_to_lap_benchmark.py --seeds 0 --steps 20000 --set eval_interval=2000
    python benchmarks/time_to_lap_benchmark.py --read /tmp/learn/s0 /tmp/learn/s1
"""

import argparse
import csv
import math
from pathlib import Path
import statistics
import sys
import tempfile

from dqn_agent.config import preset
from dqn_agent.inprocess import parse_assignment, train_in_process
from fwmr_sim.track_specs import resolve_track
from line_error_monitor.evaluation import evaluate, load_controller


def vns_rmse(tracks: list[str], max_steps: int) -> float:
    """Return the VNS baseline's mean RMSE (px) over one lap of each track."""
    values = [evaluate(load_controller('vns'), resolve_track(spec), seeds=(0,),
                       steps=max_steps, laps=1).summary['rmse_px'] for spec in tracks]
    return sum(values) / len(values)


def evaluations(run_dir: Path) -> list[tuple[int, float, int, int, float]]:
    """Return ``[(steps, minutes, tracks lapped, tracks, mean RMSE px)]`` from eval.csv."""
    rounds: dict[int, list[dict]] = {}
    with (run_dir / 'eval.csv').open(newline='') as handle:
        for row in csv.DictReader(handle):
            rounds.setdefault(int(row['total_steps']), []).append(row)
    result = []
    for steps, rows in sorted(rounds.items()):
        # No RMSE (nan; empty in eval.csv of earlier versions): never on the line.
        rmse = [float(row['rmse_px'] or 'nan') for row in rows]
        rmse = [math.inf if math.isnan(value) else value for value in rmse]
        result.append((steps, float(rows[0]['wall_time_s']) / 60.0,
                       sum(int(row['laps']) >= 1 for row in rows), len(rows),
                       sum(rmse) / len(rmse)))
    return result


def first(rounds: list, bar_rmse: float = float('inf'),
          sustained: bool = False) -> tuple[int, float] | None:
    """
    Return (steps, minutes) of the first evaluation lapping every track at the RMSE bar.

    ``sustained``: the first such evaluation that every later one matches too.
    """
    found = None
    for steps, minutes, lapped, tracks, rmse in rounds:
        if lapped == tracks and rmse <= bar_rmse:
            found = found or (steps, minutes)
            if not sustained:
                return found
        else:
            found = None
    return found


def show(label: str, found: list) -> None:
    """Print per-seed figures and their median (a seed that never got there counts as such)."""
    cells = ['never' if item is None else f'{item[0]:,} steps / {item[1]:.1f} min'
             for item in found]
    reached = [item for item in found if item is not None]
    median = (f'median {statistics.median(item[0] for item in reached):,.0f} steps, '
              f'{statistics.median(item[1] for item in reached):.1f} min'
              if len(reached) == len(found) else f'{len(reached)}/{len(found)} seeds reached it')
    print(f'{label}: ' + '; '.join(cells) + f' ({median})')


def main(argv=None) -> int:
    """Train the seeds (or read finished runs) and print the time to lap."""
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('--seeds', default='0,1,2')
    parser.add_argument('--steps', type=int, default=60_000)
    parser.add_argument('--set', action='append', default=[], metavar='NAME=VALUE',
                        help='override a DQN hyperparameter in every run')
    parser.add_argument('--read', nargs='+', type=Path, metavar='RUN_DIR',
                        help='only read the eval.csv of finished runs')
    args = parser.parse_args(argv)
    overrides = dict(parse_assignment(text) for text in args.set)
    config = preset('default', **overrides)
    bar = vns_rmse(config.eval_tracks, config.eval_max_steps)
    print(f'held-out tracks: {", ".join(config.eval_tracks)}; VNS mean RMSE {bar:.1f} px')
    run_dirs = args.read
    if run_dirs is None:
        work = Path(tempfile.mkdtemp(prefix='time_to_lap_'))
        run_dirs = []
        for seed in (int(text) for text in args.seeds.split(',')):
            run_dir = work / f'seed{seed}'
            summary = train_in_process(preset('default', **overrides, seed=seed,
                                              total_steps=args.steps), run_dir, report=None)
            print(f'seed {seed}: {summary.steps:,} steps in {summary.wall_time_s / 60:.1f} '
                  f'min ({summary.steps_per_s:.0f} steps/s), {run_dir}')
            run_dirs.append(run_dir)
    all_rounds = [evaluations(run_dir) for run_dir in run_dirs]
    for run_dir, rounds in zip(run_dirs, all_rounds):
        print(f'{run_dir}: ' + ', '.join(f'{steps // 1000}k {lapped}/{tracks} {rmse:.0f}px'
                                         for steps, _, lapped, tracks, rmse in rounds))
    show('every held-out track lapped', [first(rounds) for rounds in all_rounds])
    show(f'lapped and mean RMSE <= VNS ({bar:.1f} px)',
         [first(rounds, bar) for rounds in all_rounds])
    show('lapped at the VNS bar in that and every later evaluation',
         [first(rounds, bar, sustained=True) for rounds in all_rounds])
    return 0


if __name__ == '__main__':
    sys.exit(main())
