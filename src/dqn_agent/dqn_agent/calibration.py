"""
The numerics of the DQN's two workloads, chosen by timing them on the machine that runs.

The two workloads are one learner update (a batch of ``batch_size``: forward, Double-DQN
targets, backward, Adam) and one acting pass (a batch of one, no gradient). The ``numerics``
parameter is ``auto`` (a cached measurement of this machine, CPU model and flags, torch
version and threads, else a new one), ``measure`` (always a new one) or one
``dqn_agent.numerics`` name, which forces it for both.
"""

from dataclasses import dataclass, field
import threading
import time
from typing import Callable

from line_camera.perception import STATE_SIZE
import numpy as np
import torch

from .config import DqnConfig
from .learner import Learner
from .network import QNetwork
from .numerics import (candidates, choose, machine_key, Numerics, read_cached,
                       write_cached)
from .replay import ReplayBuffer

AUTO = 'auto'
MEASURE = 'measure'
UPDATES_PER_TRIAL = 1
ACTING_PASSES_PER_TRIAL = 20
# Rounds of trials of each candidate (a candidate far slower than the others stops after one).
ROUNDS = 5
# Frames in the replay memory that timed updates sample from.
TIMING_FRAMES = 256


@dataclass(frozen=True)
class NumericsChoice:
    """The numerics of one workload, where the choice came from and the timings behind it."""

    role: str
    numerics: Numerics
    source: str
    timings_ms: dict[str, float] = field(default_factory=dict)
    key: dict[str, str] = field(default_factory=dict)

    def summary(self) -> str:
        """Return one line for the run log, e.g. 'update: fp32/... (measured; 28.1 ms, ...)'."""
        if not self.timings_ms:
            return f'{self.role}: {self.numerics.name} ({self.source})'
        chosen = self.timings_ms[self.numerics.name]
        others = ', '.join(f'{name} {ms:.2f}' for name, ms in sorted(
            self.timings_ms.items(), key=lambda item: item[1]) if name != self.numerics.name)
        return (f'{self.role}: {self.numerics.name} {chosen:.2f} ms ({self.source}; '
                f'others ms: {others})')

    def to_dict(self) -> dict:
        """Return the choice as plain data (for the run directory and checkpoints)."""
        return {'role': self.role, 'numerics': self.numerics.name, 'source': self.source,
                'timings_ms': dict(self.timings_ms), 'key': dict(self.key)}


def _clock(device: torch.device) -> Callable[[], float]:
    """Return a clock for timing one workload on ``device``."""
    if device.type == 'cuda':
        def synchronized() -> float:
            torch.cuda.synchronize(device)
            return time.perf_counter()
        return synchronized
    # One compute thread: its own CPU time, which other processes on the core do not inflate.
    return time.thread_time if torch.get_num_threads() == 1 else time.perf_counter


def update_timer(config: DqnConfig, n_actions: int,
                 device: torch.device) -> Callable[[Numerics], float]:
    """Return ``measure(numerics) -> seconds`` of one real learner update on random frames."""
    rng = np.random.default_rng(0)
    replay = ReplayBuffer(TIMING_FRAMES, frame_shape=config.state_shape,
                          frame_stack=config.frame_stack, n_step=config.n_step,
                          gamma=config.gamma, seed=0)
    replay.start_episode(rng.integers(0, 256, config.state_shape, dtype=np.uint8))
    for step in range(TIMING_FRAMES - 1):
        replay.append(int(rng.integers(n_actions)), float(rng.normal()),
                      rng.integers(0, 256, config.state_shape, dtype=np.uint8), False,
                      step == TIMING_FRAMES - 2)
    learners: dict[Numerics, Learner] = {}
    clock = _clock(device)

    def measure(numerics: Numerics) -> float:
        if numerics not in learners:
            torch.manual_seed(0)
            net = QNetwork(config.frame_stack, n_actions, config.state_size).to(device)
            learners[numerics] = Learner(config, net, replay, threading.Lock(), None, device,
                                         numerics)
            learners[numerics].update()  # the first update allocates and picks kernels
        start = clock()
        for _ in range(UPDATES_PER_TRIAL):
            learners[numerics].update()
        return (clock() - start) / UPDATES_PER_TRIAL
    return measure


def acting_timer(frame_stack: int, n_actions: int,
                 device: torch.device) -> Callable[[Numerics], float]:
    """Return ``measure(numerics) -> seconds`` of one acting pass (batch 1, no gradient)."""
    torch.manual_seed(0)
    # Timed at the default state size: the choice is cached per CPU, not per input size.
    state = torch.randint(0, 256, (1, frame_stack, STATE_SIZE, STATE_SIZE), dtype=torch.uint8,
                          device=device)
    net = QNetwork(frame_stack, n_actions).to(device)
    clock = _clock(device)

    def measure(numerics: Numerics) -> float:
        net.set_numerics(numerics)
        with torch.no_grad(), numerics.autocast(device):
            net(state)
            start = clock()
            for _ in range(ACTING_PASSES_PER_TRIAL):
                net(state)
            return (clock() - start) / ACTING_PASSES_PER_TRIAL
    return measure


def _machine_and(role: str, device: torch.device, **shape: object) -> dict[str, str]:
    """Return what identifies a workload's timings: machine, device and the work's shape."""
    return {**machine_key(), 'role': role, 'device': str(device),
            **{name: str(value) for name, value in shape.items()}}


def _choose(setting: str, role: str, key: dict[str, str], device: torch.device,
            make_measure: Callable[[], Callable[[Numerics], float]],
            measure: Callable[[Numerics], float] | None) -> NumericsChoice:
    if setting not in (AUTO, MEASURE):
        return NumericsChoice(role, Numerics.parse(setting), 'forced', {}, key)
    if setting == AUTO:
        entry = read_cached(key)
        if entry is not None:
            return NumericsChoice(role, Numerics.parse(entry['choice']),
                                  f'cached {entry.get("measured", "")}'.strip(),
                                  dict(entry.get('timings_ms', {})), key)
    best, timings = choose(candidates(device), measure or make_measure(), rounds=ROUNDS)
    write_cached(key, {'choice': best.name, 'timings_ms': timings,
                       'measured': time.strftime('%Y-%m-%d %H:%M')})
    return NumericsChoice(role, best, 'measured', timings, key)


def choose_update_numerics(setting: str, config: DqnConfig, n_actions: int,
                           device: torch.device,
                           measure: Callable[[Numerics], float] | None = None
                           ) -> NumericsChoice:
    """
    Return the numerics of the learner's update under the ``numerics`` setting.

    ``measure`` (seconds of one trial of a candidate) defaults to timing real updates. A
    measured choice is written to the cache (``dqn_agent.numerics.cache_path()``).
    """
    key = _machine_and('update', device, frame_stack=config.frame_stack, n_actions=n_actions,
                       batch_size=config.batch_size, double_dqn=config.double_dqn)
    return _choose(setting, 'update', key, device,
                   lambda: update_timer(config, n_actions, device), measure)


def choose_acting_numerics(setting: str, frame_stack: int, n_actions: int,
                           device: torch.device,
                           measure: Callable[[Numerics], float] | None = None
                           ) -> NumericsChoice:
    """Return the numerics of acting (one state at a time), as ``choose_update_numerics``."""
    key = _machine_and('acting', device, frame_stack=frame_stack, n_actions=n_actions)
    return _choose(setting, 'acting', key, device,
                   lambda: acting_timer(frame_stack, n_actions, device), measure)
