#!/usr/bin/env python3
"""
One learner update in isolation: every numerics candidate, and what the choice saves.

Times real ``dqn_agent.learner.Learner.update()`` calls (batch 32, Double DQN, Huber, Adam:
the default preset) on random frames, candidates interleaved in rounds so that a machine that
changes speed slows them all alike, and prints each one's median and spread. It then compares
the candidate that ``numerics: auto`` picks with the rule that came before it (bf16 autocast
with channels_last wherever ``torch.ops.mkldnn._is_mkldnn_bf16_supported()`` says True,
fp32 channels_last elsewhere), on the same machine in the same run.

    python benchmarks/update_benchmark.py --rounds 9
    python benchmarks/update_benchmark.py --set batch_size=64 --threads 2
"""

import argparse
import statistics
import sys

from dqn_agent.calibration import update_timer
from dqn_agent.config import preset
from dqn_agent.inprocess import parse_assignment
from dqn_agent.numerics import BASELINE, candidates, choose, describe_cpu, Numerics
import torch

ACTIONS = 3


def flag_rule() -> Numerics:
    """Return what the capability-flag rule used before timing chose (this torch's flag)."""
    dtype = 'bf16' if torch.ops.mkldnn._is_mkldnn_bf16_supported() else 'fp32'
    return Numerics(dtype, 'channels_last', 'direct')


def main(argv=None) -> int:
    """Time the candidates and print the table."""
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('--rounds', type=int, default=7)
    parser.add_argument('--threads', type=int, default=1, help='torch intra-op threads')
    parser.add_argument('--set', action='append', default=[], metavar='NAME=VALUE',
                        help='override a DQN hyperparameter')
    args = parser.parse_args(argv)
    config = preset('default', **dict(parse_assignment(text) for text in args.set))
    torch.set_num_threads(args.threads)
    device = torch.device('cpu')
    print(f'cpu: {describe_cpu()}; threads {args.threads}; batch {config.batch_size}')
    measure = update_timer(config, ACTIONS, device)
    trials: dict[Numerics, list[float]] = {option: [] for option in candidates(device)}

    def recorded(option: Numerics) -> float:
        seconds = measure(option)
        trials[option].append(seconds * 1e3)
        return seconds

    choice, medians = choose(list(trials), recorded, rounds=args.rounds)
    print(f'{"numerics":<36} {"median ms":>9} {"min":>7} {"max":>7} {"trials":>6}')
    for option, times in sorted(trials.items(), key=lambda item: medians[item[0].name]):
        print(f'{option.name:<36} {medians[option.name]:9.2f} {min(times):7.2f} '
              f'{max(times):7.2f} {len(times):6d}')
    old = flag_rule()
    print(f'chosen (numerics: auto): {choice.name} {medians[choice.name]:.2f} ms')
    print(f'before (flag rule):      {old.name} {medians[old.name]:.2f} ms '
          f'(chosen / before: {medians[choice.name] / medians[old.name]:.2f})')
    print(f'plain fp32:              {BASELINE.name} {medians[BASELINE.name]:.2f} ms '
          f'(chosen / plain: {medians[choice.name] / medians[BASELINE.name]:.2f})')
    spread = statistics.median(max(times) / min(times) for times in trials.values()
                               if len(times) > 1)
    print(f'median max/min of the trials of a candidate: {spread:.2f} (the drift of the '
          'machine itself)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
