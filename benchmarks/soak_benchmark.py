#!/usr/bin/env python3
"""
Soak: lockstep training through the ROS graph for a long time, sampling resident memory.

Starts ``ros2 run dqn_agent train`` (supervisor + fwmr_sim + line_camera + monitor) in a private
ROS domain, samples the resident memory (VmRSS) of every process of the run every
``--period`` s, and prints the samples and, per process, the growth over the second half of the
run: memory that levels off shows a growth near zero there.

    python benchmarks/soak_benchmark.py --minutes 20 [--preset paper]

The run is stopped with SIGINT at the end, so it also leaves a checkpoint to evaluate.
"""

import argparse
from pathlib import Path
import sys
import tempfile
import time

from line_follow_contract.testing import child_processes, isolate_ros_graph, NodeProcess


def resident_mib(pid: int) -> float:
    """Return a process's resident memory in MiB (NaN once it is gone)."""
    try:
        for line in Path(f'/proc/{pid}/status').read_text().splitlines():
            if line.startswith('VmRSS:'):
                return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return float('nan')


def main(argv=None) -> int:
    """Run the soak and print the memory figures."""
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('--minutes', type=float, default=20.0)
    parser.add_argument('--period', type=float, default=15.0, help='seconds between samples')
    parser.add_argument('--run-dir', type=Path, default=None)
    parser.add_argument('--preset', default='default', help='training preset (default, paper)')
    args = parser.parse_args(argv)
    isolate_ros_graph()
    run_dir = args.run_dir or Path(tempfile.mkdtemp(prefix='soak_')) / 'run'
    train = NodeProcess('dqn_agent', 'train', ['--run-dir', str(run_dir), '--no-progress',
                                               '--preset', args.preset],
                        parameters={'total_steps': 10**8}, log_dir=run_dir.parent)
    samples = []
    started = time.monotonic()
    try:
        time.sleep(10.0)
        tree = {'train': train.pid, **child_processes(train.pid)}
        print('minute  ' + '  '.join(f'{name:>18}' for name in tree))
        while time.monotonic() - started < args.minutes * 60.0 and train.is_running():
            row = {name: resident_mib(pid) for name, pid in tree.items()}
            samples.append((time.monotonic() - started, row))
            print(f'{samples[-1][0] / 60.0:6.1f}  '
                  + '  '.join(f'{row[name]:15.1f} MiB' for name in tree), flush=True)
            time.sleep(args.period)
    finally:
        code = train.stop(timeout=60.0)
    print(f'train exit code: {code}; log: {train.log_path}')
    if len(samples) < 4:
        print('too few samples', file=sys.stderr)
        return 1
    half = samples[len(samples) // 2:]
    minutes = (half[-1][0] - half[0][0]) / 60.0
    print(f'\nresident memory growth over the second half ({minutes:.1f} min):')
    for name in half[0][1]:
        growth = half[-1][1][name] - half[0][1][name]
        print(f'  {name:>18}: {half[0][1][name]:8.1f} -> {half[-1][1][name]:8.1f} MiB '
              f'({growth / max(minutes, 1e-9):+.2f} MiB/min)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
