#!/usr/bin/env python3
"""
Training throughput: the ROS graph in lockstep against the same work in one process.

Four trainers run one after the other on this machine with the same DQN settings (one batch-32
update per 4 environment steps after the warm-up), simulator, perception and reward:

* the ROS graph of ``ros2 run dqn_agent train``: simulator, perception, monitor and agent in
  separate processes, talking over DDS in lockstep, learning overlapped with acting (in the
  learner process by default; ``--set learner=thread`` to compare);
* no ROS, simulator, perception and agent in one process and the learner in another
  (``learner=process``, as in the graph);
* one process with learning overlapped in a thread (``learner=thread``), no ROS;
* one process strictly serially (``learner=sync``: every update inline between two steps), the
  baseline the graph is held to.

The figure is environment steps per second while learning, read from each run's
``episodes.csv`` (steps and wall time at the end of each episode), so start-up and the warm-up
before the first update are left out. For the graph it also prints each process's CPU time per
environment step over the same stretch (from ``/proc``, sampled as episodes end).

    python benchmarks/throughput_benchmark.py --steps 8000
    python benchmarks/throughput_benchmark.py --set bf16_autocast=false --repeat 2
"""

import argparse
import csv
import os
from pathlib import Path
import sys
import tempfile
import time

from dqn_agent.config import preset
from dqn_agent.inprocess import parse_assignment, train_in_process
from line_camera.node_runner import prepare_process
from line_camera.testing import child_processes, isolate_ros_graph, NodeProcess

POLL_PERIOD_S = 0.1


def episode_rows(run_dir: Path) -> list:
    """Return ``[(total_steps, wall_time_s), ...]`` of the episodes logged so far."""
    try:
        with (run_dir / 'episodes.csv').open(newline='') as handle:
            return [(int(row['total_steps']), float(row['wall_time_s']))
                    for row in csv.DictReader(handle)]
    except (OSError, KeyError, ValueError):
        return []


def learning_rate_of(run_dir: Path, learning_starts: int) -> tuple:
    """Return (steps/s after ``learning_starts``, steps, seconds) from a run's episodes.csv."""
    learning = [row for row in episode_rows(run_dir) if row[0] >= learning_starts]
    if len(learning) < 2:
        raise RuntimeError(f'{run_dir}: too few episodes after the warm-up to measure')
    steps = learning[-1][0] - learning[0][0]
    seconds = learning[-1][1] - learning[0][1]
    return steps / seconds, steps, seconds


def cpu_seconds(pids: dict) -> dict:
    """Return ``{name: user + system CPU seconds}`` of the processes still alive."""
    ticks = os.sysconf('SC_CLK_TCK')
    usage = {}
    for name, pid in pids.items():
        try:
            fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
        except OSError:
            continue
        usage[name] = (int(fields[11]) + int(fields[12])) / ticks
    return usage


def run_graph(work: Path, overrides: dict, learning_starts: int) -> tuple:
    """Train through the ROS graph; return (rate tuple, {process: CPU ms per step})."""
    run_dir = work / 'graph'
    train = NodeProcess('dqn_agent', 'train', ['--run-dir', str(run_dir), '--no-progress'],
                        parameters=overrides, log_dir=work)
    first = last = None  # (steps, {process: CPU s}) when an episode ended after the warm-up
    seen = 0
    while train.is_running():
        rows = episode_rows(run_dir)
        if len(rows) > seen and rows[-1][0] >= learning_starts:
            # The learner process is a multiprocessing child: its command line names no
            # executable.
            pids = {name if not name.startswith('-') else 'dqn_agent/train learner': pid
                    for name, pid in child_processes(train.pid).items()}
            pids['dqn_agent/train'] = train.pid
            sample = (rows[-1][0], cpu_seconds(pids))
            first = first or sample
            last = sample
        seen = len(rows)
        time.sleep(POLL_PERIOD_S)
    if train.wait(timeout=60) != 0:
        raise RuntimeError(f'the graph run failed:\n{train.output()}')
    cpu_ms = {}
    if first is not None and last is not None and last[0] > first[0]:
        cpu_ms = {name: (last[1][name] - first[1].get(name, 0.0)) * 1e3 / (last[0] - first[0])
                  for name in last[1]}
    return learning_rate_of(run_dir, learning_starts), cpu_ms


def main(argv=None) -> int:
    """Run the four trainers and print their throughput."""
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('--steps', type=int, default=8000)
    parser.add_argument('--warmup', type=int, default=1000, help='steps before the first update')
    parser.add_argument('--repeat', type=int, default=1, help='rounds of the four runs')
    parser.add_argument('--set', action='append', default=[], metavar='NAME=VALUE',
                        help='override a DQN hyperparameter in every run')
    args = parser.parse_args(argv)
    overrides = dict(parse_assignment(text) for text in args.set)
    overrides.update(total_steps=args.steps, learning_starts=args.warmup,
                     checkpoint_interval=10**9)
    one_process = {key: value for key, value in overrides.items() if key != 'learner'}
    work = Path(tempfile.mkdtemp(prefix='throughput_'))
    isolate_ros_graph()
    # The graph's nodes do the same for themselves (line_camera.node_runner).
    prepare_process()

    print(f'settings: {", ".join(f"{key}={value}" for key, value in sorted(overrides.items()))}')
    print(f'{"trainer":<48} {"steps/s":>8} {"steps":>7} {"seconds":>8}')
    for round_index in range(args.repeat):
        try:
            graph, cpu_ms = run_graph(work / f'round{round_index}', overrides, args.warmup)
        except RuntimeError as error:
            print(error, file=sys.stderr)
            return 1
        results = [('ROS graph, lockstep (4 processes, DDS)', graph)]
        for learner, name in (('process', 'no ROS, learner process'),
                              ('thread', 'one process, learner thread (no ROS)'),
                              ('sync', 'one process, serial (no ROS)')):
            config = preset('default', **one_process, learner=learner)
            run_dir = work / f'round{round_index}' / learner
            train_in_process(config, run_dir, report=None)
            results.append((name, learning_rate_of(run_dir, args.warmup)))
        for name, (rate, steps, seconds) in results:
            print(f'{name:<48} {rate:8.1f} {steps:7d} {seconds:8.1f}')
        print('  graph CPU per step: ' + ', '.join(
            f'{name} {ms:.2f} ms' for name, ms in sorted(cpu_ms.items()))
            + f' (total {sum(cpu_ms.values()):.2f} ms)')
        print('  graph / ' + ', graph / '.join(
            f'{name}: {graph[0] / rate:.2f}' for name, (rate, _, _) in results[1:]))
    return 0


if __name__ == '__main__':
    sys.exit(main())
