#!/usr/bin/env python3
"""
Q trace: what a checkpoint's greedy policy does, and values, step by step on a suite track.

Drives the checkpoint as ``report --suite generalization`` does (the suite entry's track,
world and seed, its state marks where the checkpoint has them) and prints one line per step:
the action, whether the line is seen, the rectangle's and the image moment's error (px), the
ground-truth cross-track distance (m) and progress (m), and the network's Q-values. It shows
where a policy hovers and how close its values are there (docs/benchmarks.md, 2026-12-24).

    python benchmarks/q_trace.py runs/<run>/best.pt acute:1001 --first 40 --last 120
"""

import argparse
import sys

from dqn_agent.policy import GreedyPolicy
from line_error_monitor.suite import resolve_suite_track, SUITES
from line_error_monitor.task import LineFollowingTask


def main(argv: list[str] | None = None) -> int:
    """Print the trace; exit 2 on a track spec that is not in the suite."""
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('checkpoint')
    parser.add_argument('track', help="a spec of the generalization suite, e.g. 'acute:1001'")
    parser.add_argument('--first', type=int, default=0, help='first step printed')
    parser.add_argument('--last', type=int, default=300, help='steps driven')
    args = parser.parse_args(argv)
    entries = [entry for entry in SUITES['generalization'] if entry.spec == args.track]
    if not entries:
        parser.error(f'{args.track!r} is not a track of the generalization suite')
    suite_track = resolve_suite_track(entries[0])
    policy = GreedyPolicy.from_checkpoint(args.checkpoint)
    values = []
    policy.network.register_forward_hook(
        lambda module, inputs, output: values.append(output[0].float().tolist()))
    print(f'join_s {suite_track.track.join_s}  length {suite_track.track.length:.2f} m')
    with LineFollowingTask(suite_track.track, suite_track.sim_config) as task:
        observation = task.reset(seed=suite_track.seed_offset)
        policy.reset()
        for step in range(args.last):
            measurement, truth = observation.measurement, observation.ground_truth
            action = policy.decide(observation.state, measurement)
            if step >= args.first:
                print(f'{step:5d} {policy.names[action]:>5} seen {int(measurement.seen)} '
                      f'rect {measurement.error_px:7.1f} moment '
                      f'{measurement.centroid_error_px:7.1f} cross-track '
                      f'{truth.cross_track_m:6.3f} progress {truth.progress_m:5.2f} Q '
                      + ' '.join(f'{value:.2f}' for value in values[-1]))
            observation = task.step(*policy.commands[action])
    return 0


if __name__ == '__main__':
    sys.exit(main())
