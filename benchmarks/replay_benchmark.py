#!/usr/bin/env python3
"""
What one minibatch costs the replay memory: uniform against prioritized sampling.

Fills a ``dqn_agent.replay.ReplayBuffer`` of the default size (100,000 84x84 frames, 3-step
returns) with episodes of random actions, then times ``sample(32)`` (and, when prioritized,
``update_priorities`` with random TD errors, as every learner update does), and prints the
median and the 90th percentile of each. Compare the figures with one update
(``benchmarks/update_benchmark.py``).

    python benchmarks/replay_benchmark.py
    python benchmarks/replay_benchmark.py --alphas 0,0.6,1 --samples 1000
"""

import argparse
import statistics
import time

from dqn_agent.config import DqnConfig
from dqn_agent.numerics import describe_cpu
from dqn_agent.replay import ReplayBuffer
import numpy as np

EPISODE_STEPS = 1_000


def filled_replay(config: DqnConfig, alpha: float) -> ReplayBuffer:
    """Return a full replay memory of ``config``'s size, sampling with ``alpha``."""
    replay = ReplayBuffer(config.replay_capacity, frame_shape=config.state_shape,
                          frame_stack=config.frame_stack, n_step=config.n_step,
                          gamma=config.gamma, seed=0, priority_alpha=alpha)
    rng = np.random.default_rng(0)
    frame = np.zeros(config.state_shape, dtype=np.uint8)
    while len(replay) < config.replay_capacity:
        replay.start_episode(frame)
        for step in range(EPISODE_STEPS):
            replay.append(int(rng.integers(3)), 1.0, frame, False, step == EPISODE_STEPS - 1)
    return replay


def sample_times_ms(replay: ReplayBuffer, batch_size: int, samples: int) -> list[float]:
    """Time ``samples`` draws of one batch (with its priority update when prioritized)."""
    rng = np.random.default_rng(1)
    times = []
    for _ in range(samples):
        start = time.perf_counter()
        batch = replay.sample(batch_size, beta=0.5)
        if replay.priority_alpha > 0:
            replay.update_priorities(batch, rng.exponential(size=batch_size))
        times.append((time.perf_counter() - start) * 1e3)
    return times


def main(argv=None) -> int:
    """Time each alpha and print the table."""
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('--alphas', default='0,0.6', help='comma-separated priority exponents')
    parser.add_argument('--samples', type=int, default=300)
    args = parser.parse_args(argv)
    config = DqnConfig()
    print(f'cpu: {describe_cpu()}; replay {config.replay_capacity} frames, batch '
          f'{config.batch_size}, n_step {config.n_step}')
    print(f'{"prioritized_replay_alpha":>24} {"median ms":>9} {"p90 ms":>7}')
    for alpha in (float(text) for text in args.alphas.split(',')):
        replay = filled_replay(config, alpha)
        sample_times_ms(replay, config.batch_size, 20)  # priorities spread out, caches warm
        times = sample_times_ms(replay, config.batch_size, args.samples)
        print(f'{alpha:24g} {statistics.median(times):9.3f} '
              f'{np.percentile(times, 90):7.3f}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
