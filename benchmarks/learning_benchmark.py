#!/usr/bin/env python3
"""
Learning benchmark: train in-process, then drive the greedy policy on unseen tracks.

Trains with a preset (``default`` unless told) for a wall time or a step count, then
evaluates the checkpoint's greedy policy from each track's start pose on the default track
and on procedurally generated tracks whose seeds were never trained on, until one lap is
complete, the line is lost or |error| > 220 px, or a step cap. Prints, per track: laps,
progress, share of steps with |error| <= 100 px, RMSE in px, steps; plus training steps/s.
The image-moment (VNS) baseline is evaluated on the same tracks for comparison.

    python benchmarks/learning_benchmark.py --minutes 30
    python benchmarks/learning_benchmark.py --minutes 2 --set learning_starts=500
    python benchmarks/learning_benchmark.py --evaluate-only runs/bench/last.pt
"""

import argparse
from pathlib import Path
import sys
import time

from dqn_agent.config import preset, PRESETS
from dqn_agent.inprocess import parse_assignment, train_in_process
from dqn_agent.policy import make_controller
from dqn_agent.reward import episode_terminated, FORWARD_STEP_M, REWARDS
from fwmr_sim.simulation import SimConfig
from fwmr_sim.track_specs import resolve_track
from line_camera.vns import VnsController
from line_error_monitor.statistics import TrackingStatistics
from line_error_monitor.task import LineFollowingTask
from line_follow_contract.actions import Action, PAPER_ACTIONS

EVAL_TRACKS = ('default', 'seed:1001', 'seed:1002', 'seed:1003')


def evaluate(controller, spec: str, sim_config: SimConfig, lap_steps_factor: float) -> dict:
    """Drive ``controller`` from the track start for one lap; return its figures."""
    track = resolve_track(spec)
    max_steps = int(lap_steps_factor * track.length / FORWARD_STEP_M)
    statistics = TrackingStatistics()
    ended = 'step cap'
    with LineFollowingTask(track, sim_config) as task:
        observation = task.reset(seed=0, random_start=False)
        controller.reset()
        statistics.start_episode()
        for step in range(max_steps):
            linear_x, angular_z = controller.act(observation)
            observation = task.step(linear_x, angular_z)
            measurement, truth = observation.measurement, observation.ground_truth
            statistics.add(measurement.error_px, measurement.seen,
                           cross_track_m=truth.cross_track_m, progress_m=truth.progress_m,
                           laps=truth.laps)
            if not measurement.seen:
                ended = 'line lost'
                break
            if abs(measurement.error_px) > 220.0:
                ended = '|e| > 220'
                break
            if truth.laps >= 1:
                ended = 'lap done'
                break
    summary = statistics.summary()
    summary.update(track=spec, length_m=track.length, ended=ended,
                   lap_fraction=observation.ground_truth.lap_fraction)
    return summary


# Behaviours that do not drive on, scored beside the VNS dead bands: under a reward where
# parking never pays, each scores below every behaviour that drives.
FIXED_BEHAVIOURS = (Action('parked', 0.0, 0.0), PAPER_ACTIONS[0], PAPER_ACTIONS[2])
# A behaviour drives when most of its actions drive forward (dead band 0 dithers in place).
DRIVING_SHARE = 0.5


def _behaviour_steps(decide, spec: str, sim_config: SimConfig, lap_steps_factor: float,
                     random_start: bool):
    """Yield ``(action, measurement, ground truth, advance m)`` of one lap attempt of ``spec``."""
    track = resolve_track(spec)
    with LineFollowingTask(track, sim_config) as task:
        observation = task.reset(seed=0, random_start=random_start)
        progress = observation.ground_truth.progress_m
        for _ in range(int(lap_steps_factor * track.length / FORWARD_STEP_M)):
            action = decide(observation.measurement)
            observation = task.step(action.linear_x, action.angular_z)
            truth = observation.ground_truth
            yield action, observation.measurement, truth, truth.progress_m - progress
            progress = truth.progress_m
            if (episode_terminated(observation.measurement.error_px, observation.measurement.seen)
                    or truth.laps >= 1):
                return


def _score_behaviour(decide, reset, tracks: list[str], sim_config: SimConfig,
                     lap_steps_factor: float, random_start: bool = False) -> dict:
    """Return a behaviour's mean reward per step under every reward, RMSE, laps, forward share."""
    totals = dict.fromkeys(REWARDS, 0.0)
    steps = laps = forward = 0
    square_sum = seen_steps = 0.0
    for spec in tracks:
        reset()
        for action, measurement, truth, advance_m in _behaviour_steps(
                decide, spec, sim_config, lap_steps_factor, random_start):
            for name, reward in REWARDS.items():
                try:
                    totals[name] += reward(action, measurement.error_px, measurement.seen,
                                           advance_m)
                except ValueError:
                    # No row of an action-keyed reward scores standing still: score what a
                    # robot turning in place where the line stays in view earns, the turn
                    # toward it (how a checkpoint parked on seed:1002).
                    toward = PAPER_ACTIONS[2 if measurement.error_px > 0 else 0]
                    totals[name] += reward(toward, measurement.error_px, measurement.seen,
                                           advance_m)
            steps += 1
            forward += action.linear_x > 0.0
            if measurement.seen:
                square_sum += measurement.error_px ** 2
                seen_steps += 1
            laps += truth.laps >= 1
    return {'rewards': {name: total / steps for name, total in totals.items()},
            'rmse_px': (square_sum / max(seen_steps, 1)) ** 0.5, 'laps': laps,
            'forward_share': forward / steps}


def reward_alignment(tracks: list[str], sim_config: SimConfig, dead_bands: list[float],
                     lap_steps_factor: float) -> None:
    """
    Score VNS dead bands and behaviours that do not drive on, under every reward (no training).

    An agent maximises its reward rate, so a reward that rewards precision must give the
    most reward per step to the dead band that tracks best, and a reward under which parking
    never pays gives standing still and turning in place less than any behaviour that drives.
    Each behaviour drives one lap of each track from its start (VNS acting on the paper's
    rectangle error, as the rewards do), until the line is off (lost or |error| > 220 px), the
    lap is done or a step cap; the table shows the mean reward per step each reward function
    gives that driving, next to its RMSE, laps and share of forward actions. The behaviours
    that do not drive on start from a seeded random pose near the line (as training episodes
    do), not on it; standing still is scored, under rewards keyed on an action that drives or
    turns, as turning in place toward the line while it stays in view.
    """
    print('\nreward alignment: mean reward per step, all tracks')
    names = list(REWARDS)
    print(f'{"behaviour":>12} {"RMSE px":>8} {"laps":>5} {"fwd":>5} '
          + ' '.join(f'{name:>10}' for name in names))
    rows = []
    for dead_band in dead_bands:
        controller = VnsController(dead_band_px=dead_band, feature='rect')
        rows.append((f'VNS {dead_band:.0f} px', _score_behaviour(
            lambda measurement: PAPER_ACTIONS[controller.decide(measurement)],
            controller.reset, tracks, sim_config, lap_steps_factor)))
    for action in FIXED_BEHAVIOURS:
        label = 'parked' if action.name == 'parked' else f'{action.name} always'
        rows.append((label, _score_behaviour(lambda measurement, action=action: action,
                                             lambda: None, tracks, sim_config,
                                             lap_steps_factor, random_start=True)))
    for label, row in rows:
        print(f'{label:>12} {row["rmse_px"]:>8.1f} {row["laps"]:>2}/{len(tracks):<2} '
              f'{row["forward_share"]:>5.0%} '
              + ' '.join(f'{row["rewards"][name]:>10.3f}' for name in names))
    driving = [row for _, row in rows if row['forward_share'] > DRIVING_SHARE]
    idle = [row for _, row in rows if row['forward_share'] <= DRIVING_SHARE]
    for name in names:
        worst_driving = min(row['rewards'][name] for row in driving)
        best_idle = max(row['rewards'][name] for row in idle)
        verdict = 'never pays' if best_idle < worst_driving else 'PAYS'
        print(f'{name}: parking / turning in place {verdict} (best of them {best_idle:.3f}, '
              f'worst driving {worst_driving:.3f})')


def print_table(title: str, rows: list[dict]) -> None:
    """Print one line per track."""
    print(f'\n{title}')
    print(f'{"track":<12} {"laps":>5} {"lap%":>6} {"progress m":>10} {"|e|<=100":>9} '
          f'{"RMSE px":>8} {"steps":>6}  ended')
    for row in rows:
        print(f'{row["track"]:<12} {row["laps"]:>5.0f} {100 * row["lap_fraction"]:>5.0f}% '
              f'{row["progress_m"]:>10.2f} {100 * row["within_100px_share"]:>8.1f}% '
              f'{row["rmse_px"]:>8.1f} {row["steps"]:>6}  {row["ended"]}')


def build_parser() -> argparse.ArgumentParser:
    """Return the command-line parser."""
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('--preset', choices=sorted(PRESETS), default='default')
    parser.add_argument('--minutes', type=float, default=30.0,
                        help='training wall time (default: %(default)s)')
    parser.add_argument('--steps', type=int, default=None,
                        help="training steps (default: the preset's total_steps); training "
                             'stops at whichever of --minutes and steps comes first')
    parser.add_argument('--set', action='append', default=[], metavar='NAME=VALUE',
                        help='override a hyperparameter; repeatable')
    parser.add_argument('--run-dir', type=Path, default=None)
    parser.add_argument('--tracks', default=','.join(EVAL_TRACKS),
                        help='comma-separated evaluation track specs (default: %(default)s)')
    parser.add_argument('--lap-steps-factor', type=float, default=3.0,
                        help='step cap = factor x (track length / 2 cm per forward step)')
    parser.add_argument('--evaluate-only', type=Path, default=None, metavar='CHECKPOINT',
                        help='skip training, evaluate this checkpoint')
    parser.add_argument('--no-baseline', action='store_true', help='skip the VNS baseline')
    parser.add_argument('--reward-alignment', action='store_true',
                        help='only score VNS dead bands with every reward (no training)')
    return parser


def main(argv=None) -> int:
    """Train, evaluate, print the figures."""
    args = build_parser().parse_args(argv)
    sim_config = SimConfig()
    tracks = [spec.strip() for spec in args.tracks.split(',') if spec.strip()]
    if args.reward_alignment:
        reward_alignment(tracks, sim_config, [0, 10, 20, 30, 40, 60, 80, 120],
                         args.lap_steps_factor)
        return 0
    checkpoint = args.evaluate_only
    if checkpoint is None:
        overrides = dict(parse_assignment(text) for text in args.set)
        if args.steps is not None:
            overrides['total_steps'] = args.steps
        config = preset(args.preset, **overrides)
        trained_on = set(config.train_tracks)
        unseen = [spec for spec in tracks if spec.startswith('seed:')]
        leaked = [spec for spec in unseen if spec in trained_on
                  or f'reversed:{spec}' in trained_on]
        if leaked:
            print(f'evaluation tracks {leaked} are among the training tracks', file=sys.stderr)
            return 2
        run_dir = args.run_dir or Path('runs') / time.strftime('bench-%Y%m%d-%H%M%S')
        print(f'training preset {args.preset} for {args.minutes:g} min '
              f'({config.total_steps} steps max) in {run_dir}')
        summary = train_in_process(config, run_dir, sim_config=sim_config,
                                   time_limit_s=args.minutes * 60.0, report_every_s=30.0)
        print(f'trained {summary.steps} steps, {summary.episodes} episodes in '
              f'{summary.wall_time_s:.0f} s: {summary.steps_per_s:.1f} steps/s')
        if summary.health_warning:
            print(f'health: {summary.health_warning}')
        checkpoint = run_dir / 'last.pt'
    controller = make_controller(checkpoint=str(checkpoint))
    rows = [evaluate(controller, spec, sim_config, args.lap_steps_factor) for spec in tracks]
    print_table(f'greedy DQN policy of {checkpoint}', rows)
    if not args.no_baseline:
        for dead_band in (20.0, 80.0):
            baseline = VnsController(dead_band_px=dead_band)
            print_table(f'VNS baseline, dead band {dead_band:g} px',
                        [evaluate(baseline, spec, sim_config, args.lap_steps_factor)
                         for spec in tracks])
    laps_ok = all(row['laps'] >= 1 for row in rows)
    precise = all(row['within_100px_share'] >= 0.95 and row['rmse_px'] <= 50.0 for row in rows)
    print(f'\ntargets: full laps on every track: {"yes" if laps_ok else "no"}; '
          f'|e|<=100 on >=95% and RMSE <= 50 px on every track: {"yes" if precise else "no"}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
