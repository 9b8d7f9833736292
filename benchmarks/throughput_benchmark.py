#!/usr/bin/env python3
"""
Training throughput: the ROS graph in lockstep against the same work serially in one process.

Both runs use the same DQN settings (one batch-32 update per 4 environment steps after the
warm-up) and the same simulator, perception and reward; they run one after the other on the same
machine. The figure is environment steps per second while learning, read from each run's
``episodes.csv`` (steps and wall time at the end of each episode), so start-up and the warm-up
before the first update are left out.

    python benchmarks/throughput_benchmark.py --steps 8000
    python benchmarks/throughput_benchmark.py --set bf16_autocast=true --set learner=sync
"""

import argparse
import csv
from pathlib import Path
import sys
import tempfile

from dqn_agent.config import preset
from dqn_agent.inprocess import parse_assignment, train_in_process
from line_camera.testing import isolate_ros_graph, NodeProcess


def learning_rate_of(run_dir: Path, learning_starts: int) -> tuple:
    """Return (steps/s after ``learning_starts``, steps, seconds) from a run's episodes.csv."""
    with (run_dir / 'episodes.csv').open(newline='') as handle:
        rows = [(int(row['total_steps']), float(row['wall_time_s']))
                for row in csv.DictReader(handle)]
    learning = [row for row in rows if row[0] >= learning_starts]
    if len(learning) < 2:
        raise RuntimeError(f'{run_dir}: too few episodes after the warm-up to measure')
    steps = learning[-1][0] - learning[0][0]
    seconds = learning[-1][1] - learning[0][1]
    return steps / seconds, steps, seconds


def main(argv=None) -> int:
    """Run both trainers and print their throughput."""
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('--steps', type=int, default=8000)
    parser.add_argument('--warmup', type=int, default=1000, help='steps before the first update')
    parser.add_argument('--set', action='append', default=[], metavar='NAME=VALUE',
                        help='override a DQN hyperparameter in both runs')
    args = parser.parse_args(argv)
    overrides = dict(parse_assignment(text) for text in args.set)
    overrides.update(total_steps=args.steps, learning_starts=args.warmup,
                     checkpoint_interval=10**9)
    config = preset('default', **overrides)
    work = Path(tempfile.mkdtemp(prefix='throughput_'))

    isolate_ros_graph()
    graph_dir = work / 'graph'
    train = NodeProcess('dqn_agent', 'train', ['--run-dir', str(graph_dir), '--no-progress'],
                        parameters=overrides, log_dir=work)
    code = train.wait(timeout=3600)
    if code != 0:
        print(train.output(), file=sys.stderr)
        return 1
    graph = learning_rate_of(graph_dir, args.warmup)

    serial_dir = work / 'serial'
    train_in_process(config, serial_dir, report=None)
    serial = learning_rate_of(serial_dir, args.warmup)

    print(f'settings: {", ".join(f"{key}={value}" for key, value in sorted(overrides.items()))}')
    print(f'{"trainer":<44} {"steps/s":>8} {"steps":>7} {"seconds":>8}')
    for name, (rate, steps, seconds) in (
            ('ROS graph, lockstep (4 processes, DDS)', graph),
            ('serial, one process (no ROS)', serial)):
        print(f'{name:<44} {rate:8.1f} {steps:7d} {seconds:8.1f}')
    print(f'graph / serial: {graph[0] / serial[0]:.2f}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
