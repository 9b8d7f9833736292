"""
Where the DQN updates run: inline, in a thread, or in a learner process on CPUs of its own.

``learner='process'`` needs shared memory for the replay ring (and room for the checkpoints'
tensors that pass through it): where ``/dev/shm`` is too small, or the system refuses to share
memory (e.g. a file size limit), the updates run in a thread instead, with a warning. With
``cpu_affinity='auto'`` and more CPUs than ``torch_threads``, the learner process runs on the
last CPUs and this process (and the nodes it starts later) on the others (``cpu_placement``).
"""

from dataclasses import dataclass
import shutil
import threading
import warnings

import numpy as np
import torch

from . import cpu_placement
from .config import DqnConfig
from .learner import Learner
from .learner_process import ProcessSchedule, supervised_signals_blocked
from .network import QNetwork
from .numerics import Numerics
from .replay import ReplayBuffer
from .schedules import LearnerSchedule, SyncSchedule, ThreadSchedule

SHARED_MEMORY_DIR = '/dev/shm'


@dataclass(frozen=True)
class PlacedSchedule:
    """A started update schedule, the locks acting takes, and the CPUs to give back."""

    schedule: LearnerSchedule
    # 'sync', 'thread' or 'process': what runs the updates (a process may fall back to a thread).
    mode: str
    replay_lock: object
    acting_lock: object
    # The CPUs this process ran on before it was placed (None: not moved).
    initial_cpus: set[int] | None


def shared_memory_free() -> int:
    """Return the free bytes of the shared memory file system (0 where there is none)."""
    try:
        return shutil.disk_usage(SHARED_MEMORY_DIR).free
    except OSError:
        return 0


def _cpu_split(config: DqnConfig,
               available: set[int] | None) -> tuple[set[int], set[int]] | None:
    """Return (acting CPUs, learner CPUs) when cpu_affinity asks for them and they exist."""
    if config.cpu_affinity != 'auto' or available is None:
        return None
    return cpu_placement.split_cpus(available, config.torch_threads)


def _process_fits(replay: ReplayBuffer) -> bool:
    """Return whether shared memory holds twice the replay ring; warn when it does not."""
    needed, free = replay.nbytes, shared_memory_free()
    if free >= 2 * needed:
        return True
    warnings.warn(f'learner=process needs {needed / 2**20:.0f} MiB of shared memory for the '
                  f'replay memory, {SHARED_MEMORY_DIR} has {free / 2**20:.0f} MiB free: '
                  'learning in a thread instead (enlarge it, e.g. docker run --shm-size, to '
                  'use a process)')
    return False


def _start_process(config: DqnConfig, acting_net: QNetwork, replay: ReplayBuffer,
                   mirror: np.ndarray | None, device: torch.device,
                   numerics: Numerics) -> PlacedSchedule | None:
    """Start a learner process and place both processes; None when memory cannot be shared."""
    context = torch.multiprocessing.get_context('spawn')
    with supervised_signals_blocked():  # the first lock starts the resource tracker
        replay_lock, acting_lock = context.Lock(), context.Lock()
    available = cpu_placement.process_cpus()
    split = _cpu_split(config, available)
    try:
        schedule = ProcessSchedule(config, acting_net, replay, context, replay_lock,
                                   acting_lock, mirror, device, numerics, split and split[1])
    except (OSError, RuntimeError) as error:  # e.g. a file size limit (ulimit -f)
        warnings.warn(f'learner=process: cannot share memory with a learner process '
                      f'({error}); learning in a thread instead')
        return None
    moved = split is not None and cpu_placement.pin_process(split[0])
    return PlacedSchedule(schedule, 'process', schedule.replay_lock, schedule.acting_lock,
                          available if moved else None)


def start_schedule(config: DqnConfig, acting_net: QNetwork, replay: ReplayBuffer,
                   mirror: np.ndarray | None, device: torch.device,
                   numerics: Numerics) -> PlacedSchedule:
    """Start the update schedule ``config.learner`` asks for, or the nearest that works here."""
    if config.learner == 'process' and _process_fits(replay):
        placed = _start_process(config, acting_net, replay, mirror, device, numerics)
        if placed is not None:
            return placed
    replay_lock, acting_lock = threading.Lock(), threading.Lock()
    if config.learner == 'sync':
        learner = Learner(config, acting_net, replay, replay_lock, mirror, device, numerics)
        return PlacedSchedule(SyncSchedule(learner), 'sync', replay_lock, acting_lock, None)
    learning_net = QNetwork(acting_net.in_channels, acting_net.n_actions,
                            acting_net.size).to(device)
    learning_net.load_state_dict(acting_net.state_dict())
    learner = Learner(config, learning_net, replay, replay_lock, mirror, device, numerics)
    schedule = ThreadSchedule(learner, acting_net, acting_lock, config.torch_threads)
    return PlacedSchedule(schedule, 'thread', replay_lock, acting_lock, None)
