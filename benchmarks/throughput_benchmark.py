#!/usr/bin/env python3
"""
Training throughput: the ROS graph in lockstep against the same work in one process.

Trainers run one after the other on this machine with the same DQN settings (one batch-32
update per 4 environment steps after the warm-up), simulator, perception and reward. By
default, in each round:

* ``serial``: one process, strictly serially (``learner=sync``: every update inline between two
  steps), the baseline the graph is held to; it runs first and last in the round, and the graph
  is compared with the mean of the two, so a machine whose speed drifts does not favour either;
* ``graph-bare``: the ROS graph of ``ros2 run dqn_agent train --no-monitor``: simulator,
  perception and agent in separate processes talking over DDS in lockstep, learning overlapped
  with acting in the learner process: the same work as ``serial``;
* ``graph``: the whole graph of ``ros2 run dqn_agent train``, line_error_monitor included;
* ``process``: no ROS, simulator, perception and agent in one process and the learner in
  another (as in the graph);
* ``thread`` (on request): one process, learning overlapped in a thread, no ROS.

With ``--robots 1,2,4`` every graph trainer runs once per robot count, side by side in the
round, with the same replay ratio (one update per ``train_frequency`` steps of all robots
together): total environment steps/s, and learner updates/s (the checkpoint's update count
over the training time since the warm-up ended, interpolated between episode ends).
Each process kind's CPU per step is summed over the robots (all ``fwmr_sim`` together, ...).

The figure is environment steps per second while learning, read from each run's
``episodes.csv`` (steps and wall time at the end of each episode), so start-up and the warm-up
before the first update are left out. For the graphs it also prints each process's CPU time per
environment step over the same stretch (from ``/proc``, sampled as episodes end).

A virtual machine's speed can change under a round (its host's other guests), so every run
also shows how fast the machine was: ``probe ms``, the CPU time of one batch-32 forward and
backward pass of the Q-network (in the numerics the runs chose, printed first with the CPU)
just before the run (the same on every run when the machine
holds its speed), and ``steal %``, the share of CPU time the hypervisor gave to others during
the run (``/proc/stat``).

    python benchmarks/throughput_benchmark.py --steps 8000
    python benchmarks/throughput_benchmark.py --set cpu_affinity=none --repeat 2
    python benchmarks/throughput_benchmark.py --trainers serial,graph-bare,thread,serial
    python benchmarks/throughput_benchmark.py --trainers graph-bare --robots 1,2,4
    python benchmarks/throughput_benchmark.py --trainers graph --robots 2 --set batch_wait=0.0
"""

import argparse
import csv
import os
from pathlib import Path
import sys
import tempfile
import time

from dqn_agent.calibration import choose_update_numerics
from dqn_agent.checkpoint import load_checkpoint
from dqn_agent.config import DqnConfig, preset
from dqn_agent.inprocess import parse_assignment, train_in_process
from dqn_agent.network import QNetwork
from dqn_agent.numerics import describe_cpu, Numerics
from dqn_agent.train_node import TrainNodeSettings
from line_follow_contract.runtime import prepare_process
from line_follow_contract.settings import parameter_names
from line_follow_contract.testing import child_process_list, isolate_ros_graph, NodeProcess
import torch

POLL_PERIOD_S = 0.1
PROBE_PASSES = 40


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


def cpu_seconds(processes: list) -> dict:
    """Return ``{name: user + system CPU seconds}`` of ``[(name, pid)]`` alive, summed by name."""
    ticks = os.sysconf('SC_CLK_TCK')
    usage = {}
    for name, pid in processes:
        try:
            fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
        except OSError:
            continue
        usage[name] = usage.get(name, 0.0) + (int(fields[11]) + int(fields[12])) / ticks
    return usage


def updates_per_s(run_dir: Path, learning_starts: int) -> float:
    """Return the learner's updates per second since the warm-up ended (all of its updates)."""
    rows = [(0, 0.0)] + episode_rows(run_dir)
    after = next(index for index, row in enumerate(rows) if row[0] >= learning_starts)
    (steps_0, wall_0), (steps_1, wall_1) = rows[max(after - 1, 0)], rows[after]
    # The wall time at the warm-up's last step, between the episode ends around it.
    started = wall_0 + (wall_1 - wall_0) * (learning_starts - steps_0) / max(steps_1 - steps_0, 1)
    checkpoint = load_checkpoint(run_dir / 'last.pt')  # saved at the run's end
    return checkpoint['agent']['updates'] / (checkpoint['session']['wall_time_s'] - started)


def run_graph(run_dir: Path, overrides: dict, learning_starts: int,
              with_monitor: bool) -> tuple:
    """Train through the ROS graph; return (rate tuple, {process: CPU ms per step})."""
    arguments = ['--run-dir', str(run_dir), '--no-progress']
    if not with_monitor:
        arguments.append('--no-monitor')
    train = NodeProcess('dqn_agent', 'train', arguments, parameters=overrides,
                        log_dir=run_dir.parent)
    first = last = None  # (steps, {process: CPU s}) when an episode ended after the warm-up
    seen = 0
    while train.is_running():
        rows = episode_rows(run_dir)
        if len(rows) > seen and rows[-1][0] >= learning_starts:
            # The learner process is a multiprocessing child: its command line names no
            # executable.
            processes = [(name if not name.startswith('-') else 'dqn_agent/train learner', pid)
                         for name, pid in child_process_list(train.pid)]
            processes.append(('dqn_agent/train', train.pid))
            sample = (rows[-1][0], cpu_seconds(processes))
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


def probe_ms(numerics: Numerics) -> float:
    """Return the CPU ms of one batch-32 forward and backward pass of the Q-network."""
    torch.set_num_threads(1)
    net = QNetwork(1, 3).set_numerics(numerics)
    states = torch.randint(0, 256, (32, 1, 84, 84), dtype=torch.uint8)

    def one_pass() -> None:
        with numerics.autocast(torch.device('cpu')):
            loss = net(states).float().square().mean()
        loss.backward()

    for _ in range(5):  # oneDNN picks and caches its kernels on the first passes
        one_pass()
    start = time.process_time()
    for _ in range(PROBE_PASSES):
        one_pass()
    return (time.process_time() - start) * 1e3 / PROBE_PASSES


def cpu_times() -> list:
    """Return the machine's CPU time counters (the ``cpu`` line of ``/proc/stat``)."""
    return [int(field) for field in Path('/proc/stat').read_text().split('\n')[0].split()[1:]]


def steal_percent(before: list, after: list) -> float:
    """Return the share of CPU time stolen by the hypervisor between two ``cpu_times()``."""
    deltas = [end - start for start, end in zip(before, after)]
    steal = deltas[7] if len(deltas) > 7 else 0
    # guest and guest_nice (fields 9 and 10) are already counted in user and nice.
    return 100.0 * steal / max(1, sum(deltas[:8]))


GRAPHS = {'graph-bare': ('ROS graph: simulator, perception, agent', False),
          'graph': ('ROS graph of train, monitor included', True)}
IN_PROCESS = {'process': ('no ROS, learner process', 'process'),
              'thread': ('one process, learner thread (no ROS)', 'thread'),
              'serial': ('one process, serial (no ROS)', 'sync')}


def in_process_overrides(overrides: dict) -> dict:
    """
    Return the hyperparameters among ``overrides``, the learner left out.

    The in-process trainers choose their own learner; the train node's settings (such as
    ``batch_wait``) go to the graph only.
    """
    hyperparameters = set(parameter_names(DqnConfig)) - {'learner'}
    return {key: value for key, value in overrides.items() if key in hyperparameters}


def run_round(work: Path, trainers: list, overrides: dict, learning_starts: int,
              numerics: Numerics, robot_counts: list) -> list:
    """
    Run ``trainers`` in order, each graph once per robot count.

    Return ``[(name, label, rate tuple, CPU ms by process, (probe ms, steal %), updates/s)]``.
    """
    one_process = in_process_overrides(overrides)
    runs = [(name, robots) for name in trainers
            for robots in (robot_counts if name in GRAPHS else [1])]
    results = []
    for index, (name, robots) in enumerate(runs):
        run_dir = work / f'{index}-{name}-{robots}'
        probe = probe_ms(numerics)
        before = cpu_times()
        if name in GRAPHS:
            label, with_monitor = GRAPHS[name]
            label += f', {robots} robot{"s" if robots > 1 else ""}'
            rate, cpu_ms = run_graph(run_dir, {**overrides, 'robots': robots}, learning_starts,
                                     with_monitor)
        else:
            label, learner = IN_PROCESS[name]
            train_in_process(preset('default', **one_process, learner=learner), run_dir,
                             report=None)
            rate, cpu_ms = learning_rate_of(run_dir, learning_starts), {}
        results.append((name, label, rate, cpu_ms, (probe, steal_percent(before, cpu_times())),
                        updates_per_s(run_dir, learning_starts)))
    return results


def print_round(results: list) -> None:
    """Print a round's rates, the graphs' CPU per step and their ratio to the serial runs."""
    for _, label, (rate, steps, seconds), _, (probe, steal), updates in results:
        print(f'{label:<48} {rate:8.1f} {updates:9.2f} {steps:7d} {seconds:8.1f} {probe:9.2f} '
              f'{steal:7.1f}')
    serial = [rate for name, _, (rate, _, _), _, _, _ in results if name == 'serial']
    for name, label, (rate, _, _), cpu_ms, _, _ in results:
        if name not in GRAPHS:
            continue
        if cpu_ms:
            print(f'  {name} CPU per step: ' + ', '.join(
                f'{process} {ms:.2f} ms' for process, ms in sorted(cpu_ms.items()))
                + f' (total {sum(cpu_ms.values()):.2f} ms)')
        if serial:
            print(f'  {label} / serial (mean of {len(serial)} runs): '
                  f'{rate / (sum(serial) / len(serial)):.2f}')


def main(argv=None) -> int:
    """Run the rounds of trainers and print their throughput."""
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('--steps', type=int, default=8000)
    parser.add_argument('--warmup', type=int, default=1000, help='steps before the first update')
    parser.add_argument('--repeat', type=int, default=1, help='rounds of the trainers')
    parser.add_argument('--trainers', default='serial,graph-bare,graph,process,serial',
                        help='comma-separated, in order: ' + ', '.join([*GRAPHS, *IN_PROCESS]))
    parser.add_argument('--set', action='append', default=[], metavar='NAME=VALUE',
                        help='override a DQN hyperparameter (or a train node setting: the graph '
                             'runs only) in every run')
    parser.add_argument('--robots', default='1', metavar='N,N,...',
                        help='robot counts each graph trainer runs with (robots sweep)')
    args = parser.parse_args(argv)
    robot_counts = [int(count) for count in args.robots.split(',')]
    trainers = args.trainers.split(',')
    unknown = sorted(set(trainers) - set(GRAPHS) - set(IN_PROCESS))
    if unknown:
        parser.error(f'unknown trainer(s): {", ".join(unknown)}')
    overrides = dict(parse_assignment(text, (DqnConfig, TrainNodeSettings))
                     for text in args.set)
    overrides.update(total_steps=args.steps, learning_starts=args.warmup,
                     checkpoint_interval=10**9)
    work = Path(tempfile.mkdtemp(prefix='throughput_'))
    isolate_ros_graph()
    # The graph's nodes do the same for themselves (line_follow_contract.runtime).
    prepare_process()

    print(f'settings: {", ".join(f"{key}={value}" for key, value in sorted(overrides.items()))}')
    print(f'cpu: {describe_cpu()}')
    # The choice every run makes (cached by the first): the probe computes the same way.
    config = preset('default', **in_process_overrides(overrides))
    torch.set_num_threads(config.torch_threads)
    numerics = choose_update_numerics(config.numerics, config, 3, torch.device('cpu'))
    print(f'numerics of the {numerics.summary()}')
    for round_index in range(args.repeat):
        print(f'{"trainer (round " + str(round_index + 1) + ")":<48} {"steps/s":>8} '
              f'{"updates/s":>9} {"steps":>7} {"seconds":>8} {"probe ms":>9} {"steal %":>7}')
        try:
            results = run_round(work / f'round{round_index}', trainers, overrides,
                                args.warmup, numerics.numerics, robot_counts)
        except RuntimeError as error:
            print(error, file=sys.stderr)
            return 1
        print_round(results)
        sys.stdout.flush()  # a round takes minutes: show it when it is done
    return 0


if __name__ == '__main__':
    sys.exit(main())
