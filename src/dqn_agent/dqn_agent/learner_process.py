"""
The learner process: DQN updates beside acting, with no GIL shared with it.

``ProcessSchedule`` starts a spawned process that shares the replay ring and the acting
network's weights through shared memory: the acting side appends transitions and asks for
updates over a pipe, the learner samples, updates its own network and copies the weights into
the shared acting network, under a lock. The process ignores the signals the trainer handles
(the trainer saves first, then stops it), and its death is a clear LearnerError that still
leaves a resumable checkpoint.
"""

import contextlib
import copy
from multiprocessing.util import Finalize
import signal
import traceback
from typing import Iterator

import numpy as np
import torch

from . import cpu_placement
from .config import DqnConfig
from .learner import AgentStats, Learner
from .network import QNetwork
from .numerics import Numerics
from .replay import ReplayBuffer
from .schedules import copy_weights, LearnerError, LearnerSchedule, MAX_UPDATE_BACKLOG

# How often a wait on the learner process checks that it is still alive.
LEARNER_POLL_S = 1.0
# Its state is saved by the time the learner stops, so one still starting up (seconds of
# imports before it reads its pipe) is killed rather than waited for.
LEARNER_STOP_TIMEOUT_S = 2.0
# The signals the trainer handles (it saves, then stops the learner): the learner ignores them,
# so a Ctrl-C, a closed terminal or a SIGTERM to the whole process group cannot take the
# learner's state away before the save.
SUPERVISED_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)


def _learner_process_main(config: DqnConfig, n_actions: int, acting_parameters: list,
                          replay_arrays: dict, replay_lock, acting_lock,
                          mirror_map: np.ndarray | None, device: str, numerics: Numerics,
                          cpus: set[int] | None, connection) -> None:
    """
    Run the learner process: answer 'update', 'state', 'load' and 'stop' requests in order.

    Ctrl-C, a closed terminal's SIGHUP and a SIGTERM to the group reach the whole process
    group; the acting process decides when to stop (it saves a checkpoint first), so this one
    ignores them (they stay blocked from its start until here) and ends on 'stop' or when the
    acting process is gone (its end of the pipe closes).
    """
    for signum in SUPERVISED_SIGNALS:
        signal.signal(signum, signal.SIG_IGN)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, SUPERVISED_SIGNALS)
    if cpus:
        cpu_placement.pin_process(cpus)
    torch.set_num_threads(config.torch_threads)
    torch.manual_seed(config.seed)
    device = torch.device(device)
    replay = ReplayBuffer.for_config(config, shared=replay_arrays)
    net = QNetwork(config.frame_stack, n_actions, config.state_size).to(device)
    with torch.no_grad():
        for parameter, acting in zip(net.parameters(), acting_parameters):
            parameter.copy_(acting)
    learner = Learner(config, net, replay, replay_lock, mirror_map, device, numerics)
    try:
        while True:
            try:
                command, payload = connection.recv()
            except EOFError:
                return
            if command == 'update':
                learner.update()
                copy_weights(learner.net, acting_parameters, acting_lock)
                stats = learner.stats
                connection.send(('done', (stats.last_loss, stats.mean_q, stats.updates)))
            elif command == 'state':
                # A copy: the tensors sent move to shared memory and must not change later.
                connection.send(('state', copy.deepcopy(learner.state_dict())))
            elif command == 'load':
                learner.load_state_dict(payload)
                copy_weights(learner.net, acting_parameters, acting_lock)
                connection.send(('loaded', None))
            else:
                return
    except BaseException:  # noqa: B902 - reported to the acting process, which raises it
        try:
            connection.send(('error', traceback.format_exc()))
        except OSError:
            pass


@contextlib.contextmanager
def supervised_signals_blocked() -> Iterator[None]:
    """
    Block SUPERVISED_SIGNALS in this thread while it starts processes, which inherit the mask.

    The learner keeps them blocked until it ignores them, so a Ctrl-C during its start-up
    (seconds of imports) cannot kill it; multiprocessing's resource tracker unblocks only
    SIGINT and SIGTERM (it ignores both), so a SIGHUP to the group cannot kill it either.
    """
    mask = signal.pthread_sigmask(signal.SIG_BLOCK, SUPERVISED_SIGNALS)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, mask)


class _SharedLock:
    """
    A lock shared with the learner process that the learner's death cannot leave held.

    A learner killed while it holds the lock never releases it: the acting side then goes on
    without the lock (nobody else takes it any more) instead of waiting forever. For the one
    thread that acts.
    """

    def __init__(self, lock, process) -> None:
        self._lock = lock
        self._process = process
        self._held = False

    def __enter__(self) -> None:
        while not self._lock.acquire(timeout=LEARNER_POLL_S):
            if not self._process.is_alive():
                return
        self._held = True

    def __exit__(self, *exc_info: object) -> None:
        if self._held:
            self._held = False
            self._lock.release()


def _stop_learner_process(process, connection) -> None:
    """Ask the learner process to stop; kill it when it does not (it ignores SIGTERM)."""
    if process.is_alive():
        try:
            connection.send(('stop', None))
        except OSError:
            pass
        process.join(LEARNER_STOP_TIMEOUT_S)
    if process.is_alive():
        process.kill()
        process.join()
    connection.close()


class ProcessSchedule(LearnerSchedule):
    """
    Run due updates in a learner process that shares the replay ring and acting weights.

    Once the learner process is gone (killed, out of memory, failed) every request raises
    LearnerError, but ``learner_state`` still answers, from what the acting side holds: the
    acting network's weights, the count of finished updates and, for the target network, the
    optimizer and the mirror RNG, the last state the learner sent (or fresh ones); ``lost``
    then says so.
    """

    def __init__(self, config: DqnConfig, acting_net: QNetwork, replay: ReplayBuffer,
                 context, replay_lock, acting_lock, mirror_map: np.ndarray | None,
                 device: torch.device, numerics: Numerics,
                 cpus: set[int] | None = None) -> None:
        replay_arrays = replay.share_memory()
        acting_net.share_memory()
        self._connection, child_connection = context.Pipe()
        self.process = context.Process(
            target=_learner_process_main, name='dqn-learner', daemon=True,
            args=(config, acting_net.n_actions,
                  [parameter.detach() for parameter in acting_net.parameters()],
                  replay_arrays, replay_lock, acting_lock, mirror_map, str(device), numerics,
                  cpus, child_connection))
        with supervised_signals_blocked():
            self.process.start()
        child_connection.close()
        # Also at interpreter exit, before multiprocessing's own exit handler, which would
        # send the learner SIGTERM (ignored) and wait for it forever.
        self._stop = Finalize(self, _stop_learner_process, (self.process, self._connection),
                              exitpriority=10)
        self.replay_lock = _SharedLock(replay_lock, self.process)
        self.acting_lock = _SharedLock(acting_lock, self.process)
        self._orphan = (config, acting_net, replay, mirror_map, device)
        self.requested = 0
        self.finished = 0
        self._stats = AgentStats()
        self.lost: str | None = None
        self._last_state: dict | None = None

    @property
    def stats(self) -> AgentStats:
        """Return the figures of the last update the learner reported."""
        return self._stats

    def _receive(self, block: bool) -> tuple | None:
        """Return the learner's next message (None: none yet and ``block`` is False)."""
        if self.lost is not None:
            raise LearnerError(self.lost)
        while not self._connection.poll(LEARNER_POLL_S if block else 0.0):
            if not block:
                return None
            if not self.process.is_alive():
                break
        try:
            kind, payload = self._connection.recv()
        except (EOFError, OSError):
            raise self._ended() from None
        if kind == 'error':
            cause = payload.strip().splitlines()[-1]
            raise self._lose(f'the learner process failed ({cause})', f'\n{payload}')
        if kind == 'done':
            self.finished += 1
            self._stats = AgentStats(*payload)
        return kind, payload

    def _ended(self) -> LearnerError:
        # Imported here: the learner process, which imports this module, needs no ROS modules.
        from line_follow_contract.launcher import describe_exit

        self.process.join(LEARNER_POLL_S)
        code = self.process.exitcode
        return self._lose('the learner process ended unexpectedly ('
                          + ('still running' if code is None else describe_exit(code)) + ')')

    def _lose(self, cause: str, details: str = '') -> LearnerError:
        """Note that the learner is gone, why, and what of its state is kept."""
        if self._last_state is None:
            kept = ('its optimizer state and target network are lost (a resumed run starts '
                    'a fresh optimizer, with the acting network as target)')
        else:
            kept = ('its optimizer state and target network are saved as of update '
                    f'{self._last_state["updates"]} (the last checkpoint)')
        self.lost = f'{cause}; {kept}'
        return LearnerError(self.lost + details)

    def _orphaned_state(self) -> dict:
        """Return the learner's state as far as the acting side has it."""
        config, acting_net, replay, mirror_map, device = self._orphan
        with self.acting_lock:
            net = copy.deepcopy(acting_net)
        state = Learner(config, net, replay, self.replay_lock, mirror_map, device).state_dict()
        if self._last_state is not None:
            for part in ('target', 'optimizer', 'mirror'):
                state[part] = self._last_state[part]
        state['updates'] = self._stats.updates
        return state

    def _send(self, command: str, payload: object) -> None:
        if self.lost is not None:
            raise LearnerError(self.lost)
        try:
            self._connection.send((command, payload))
        except OSError:
            raise self._ended() from None

    def _wait(self, backlog: int) -> None:
        while self.requested - self.finished > backlog:
            self._receive(block=True)

    def _call(self, command: str, payload: object, reply: str) -> object:
        self.drain()
        self._send(command, payload)
        while True:
            kind, answer = self._receive(block=True)
            if kind == reply:
                return answer

    def request(self) -> None:
        """Send one update request; read finished ones; wait while too far behind."""
        self._send('update', None)
        self.requested += 1
        while self._receive(block=False) is not None:
            pass
        self._wait(MAX_UPDATE_BACKLOG)

    def update_now(self) -> None:
        """Request one update and wait for it and every one before."""
        self.request()
        self.drain()

    def drain(self) -> None:
        """Wait until every requested update is done (before reading or saving weights)."""
        self._wait(0)

    def learner_state(self) -> dict:
        """Return the learner's state, or what the acting side holds of it once it is gone."""
        if self.lost is None:
            try:
                self._last_state = self._call('state', None, 'state')
                return self._last_state
            except LearnerError:
                pass  # gone: what is kept of its state is below, and ``lost`` says what is not
        return self._orphaned_state()

    def load_learner_state(self, state: dict) -> None:
        """Load ``state`` into the learner, which copies its weights to the acting network."""
        self._call('load', state, 'loaded')
        self._stats = AgentStats(updates=int(state['updates']))

    def close(self) -> None:
        """Stop the learner process (killed when it does not stop)."""
        self._stop()
