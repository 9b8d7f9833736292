"""
The DQN agent: epsilon-greedy acting, replay, and the SB3-style update schedule.

The interface follows dqn_zoo's agents (``begin_episode`` / ``step`` return the next action);
the update follows SB3's DQN: one minibatch every ``train_frequency`` environment steps once
``learning_starts`` steps are stored, the target network copied every
``target_update_interval`` updates.

With ``learner='process'`` (the default) or ``'thread'`` the updates run beside acting, on a
learning network of their own, and the weights are copied into the acting network after every
update, under a lock; acting never waits for an update unless the learner falls more than
``MAX_UPDATE_BACKLOG`` updates behind, which keeps the replay ratio exact. A learner process
shares the replay ring and the acting network's weights through shared memory and never
competes with acting for the GIL; a thread needs no shared memory. Runs in these modes are not
bit-for-bit repeatable (when a copy lands depends on timing); ``'sync'`` is.
"""

import contextlib
import copy
from multiprocessing.util import Finalize
import shutil
import signal
import sys
import threading
import traceback
from typing import Iterator
import warnings

from line_camera.actions import action_set, mirror_action_index
import numpy as np
import torch

from . import cpu_placement
from .calibration import choose_acting_numerics, choose_update_numerics, NumericsChoice
from .config import DqnConfig
from .learner import AgentStats, Learner
from .network import QNetwork
from .numerics import Numerics
from .replay import FrameStack, ReplayBuffer

MAX_UPDATE_BACKLOG = 2
SHARED_MEMORY_DIR = '/dev/shm'
# How often a wait on the learner process checks that it is still alive.
LEARNER_POLL_S = 1.0
# Its state is saved by the time the learner stops, so one still starting up (seconds of
# imports before it reads its pipe) is killed rather than waited for.
LEARNER_STOP_TIMEOUT_S = 2.0
# The signals the trainer handles (it saves, then stops the learner): the learner ignores them,
# so a Ctrl-C, a closed terminal or a SIGTERM to the whole process group cannot take the
# learner's state away before the save.
SUPERVISED_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
# The acting thread must get the GIL back quickly from the learner thread: the default 5 ms
# switch interval would add up to 5 ms to a lockstep round trip of about 6 ms.
LEARNER_SWITCH_INTERVAL_S = 0.0005


def mirror_map_of(action_set_name: str) -> list[int]:
    """Return, for each action index, the index of its left/right mirror image."""
    actions = action_set(action_set_name)
    return [mirror_action_index(actions, index) for index in range(len(actions))]


def linear_epsilon(config: DqnConfig, step: int) -> float:
    """Return the exploration probability after ``step`` environment steps."""
    fraction = min(1.0, step / config.epsilon_decay_steps)
    return config.epsilon_start + fraction * (config.epsilon_end - config.epsilon_start)


class LearnerError(RuntimeError):
    """The learner thread or process failed or ended; the acting side keeps what it has."""


def _copy_weights(source: QNetwork, destination_parameters, lock) -> None:
    """Copy ``source``'s parameters into ``destination_parameters`` under ``lock``."""
    with lock, torch.no_grad():
        for destination, parameter in zip(destination_parameters, source.parameters()):
            destination.copy_(parameter)


class _SyncSchedule:
    """Run each due update at once, on the acting network itself."""

    lost = None

    def __init__(self, learner: Learner) -> None:
        self.learner = learner

    @property
    def stats(self) -> AgentStats:
        return self.learner.stats

    def request(self) -> None:
        self.learner.update()

    def update_now(self) -> None:
        self.learner.update()

    def drain(self) -> None:
        """Nothing is ever pending."""

    def learner_state(self) -> dict:
        return self.learner.state_dict()

    def load_learner_state(self, state: dict) -> None:
        self.learner.load_state_dict(state)

    def close(self) -> None:
        """Nothing to stop."""


class _ThreadSchedule:
    """Run due updates in a background thread and publish the weights to the acting net."""

    # A failed thread leaves the learner's state in this process: nothing is lost.
    lost = None

    def __init__(self, learner: Learner, acting_net: QNetwork, acting_lock: threading.Lock,
                 torch_threads: int) -> None:
        self.learner = learner
        self.acting_net = acting_net
        self.acting_lock = acting_lock
        self.torch_threads = torch_threads
        self.condition = threading.Condition()
        self.requested = 0
        self.finished = 0
        self.stopping = False
        self.error: BaseException | None = None
        self.thread = threading.Thread(target=self._run, name='dqn-learner', daemon=True)
        sys.setswitchinterval(LEARNER_SWITCH_INTERVAL_S)
        self.thread.start()

    def _run(self) -> None:
        torch.set_num_threads(self.torch_threads)
        try:
            while True:
                with self.condition:
                    self.condition.wait_for(
                        lambda: self.stopping or self.finished < self.requested)
                    if self.stopping:
                        return
                self.learner.update()
                _copy_weights(self.learner.net, self.acting_net.parameters(), self.acting_lock)
                with self.condition:
                    self.finished += 1
                    self.condition.notify_all()
        except BaseException as error:  # noqa: B902 - re-raised in the acting thread
            with self.condition:
                self.error = error
                self.condition.notify_all()

    def _wait(self, backlog: int) -> None:
        with self.condition:
            self.condition.wait_for(
                lambda: self.error is not None or self.requested - self.finished <= backlog)
            if self.error is not None:
                raise LearnerError(f'the learner thread failed: {self.error}') from self.error

    def request(self) -> None:
        with self.condition:
            self.requested += 1
            self.condition.notify_all()
        self._wait(MAX_UPDATE_BACKLOG)

    def drain(self) -> None:
        """Wait until every requested update is done (before reading or saving weights)."""
        self._wait(0)

    @property
    def stats(self) -> AgentStats:
        return self.learner.stats

    def update_now(self) -> None:
        self.drain()
        self.learner.update()
        _copy_weights(self.learner.net, self.acting_net.parameters(), self.acting_lock)

    def learner_state(self) -> dict:
        # A failed learner thread leaves its networks and optimizer here: save them as they are.
        if self.error is None:
            self.drain()
        return self.learner.state_dict()

    def load_learner_state(self, state: dict) -> None:
        self.drain()
        self.learner.load_state_dict(state)
        _copy_weights(self.learner.net, self.acting_net.parameters(), self.acting_lock)

    def close(self) -> None:
        with self.condition:
            self.stopping = True
            self.condition.notify_all()
        self.thread.join()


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
    replay = ReplayBuffer(config.replay_capacity, frame_stack=config.frame_stack,
                          n_step=config.n_step, gamma=config.gamma, seed=(config.seed, 1),
                          shared=replay_arrays)
    net = QNetwork(config.frame_stack, n_actions).to(device)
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
                _copy_weights(learner.net, acting_parameters, acting_lock)
                stats = learner.stats
                connection.send(('done', (stats.last_loss, stats.mean_q, stats.updates)))
            elif command == 'state':
                # A copy: the tensors sent move to shared memory and must not change later.
                connection.send(('state', copy.deepcopy(learner.state_dict())))
            elif command == 'load':
                learner.load_state_dict(payload)
                _copy_weights(learner.net, acting_parameters, acting_lock)
                connection.send(('loaded', None))
            else:
                return
    except BaseException:  # noqa: B902 - reported to the acting process, which raises it
        try:
            connection.send(('error', traceback.format_exc()))
        except OSError:
            pass


@contextlib.contextmanager
def _supervised_signals_blocked() -> Iterator[None]:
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


class _ProcessSchedule:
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
        with _supervised_signals_blocked():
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
        self.stats = AgentStats()
        self.lost: str | None = None
        self._last_state: dict | None = None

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
            self.stats = AgentStats(*payload)
        return kind, payload

    def _ended(self) -> LearnerError:
        # Imported here: the learner process, which imports this module, needs no ROS modules.
        from .supervisor import describe_exit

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
        state['updates'] = self.stats.updates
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
        self._send('update', None)
        self.requested += 1
        while self._receive(block=False) is not None:
            pass
        self._wait(MAX_UPDATE_BACKLOG)

    def update_now(self) -> None:
        self.request()
        self.drain()

    def drain(self) -> None:
        """Wait until every requested update is done (before reading or saving weights)."""
        self._wait(0)

    def learner_state(self) -> dict:
        if self.lost is None:
            try:
                self._last_state = self._call('state', None, 'state')
                return self._last_state
            except LearnerError:
                pass  # gone: what is kept of its state is below, and ``lost`` says what is not
        return self._orphaned_state()

    def load_learner_state(self, state: dict) -> None:
        self._call('load', state, 'loaded')
        self.stats = AgentStats(updates=int(state['updates']))

    def close(self) -> None:
        self._stop()


def _shared_memory_free() -> int:
    """Return the free bytes of the shared memory file system (0 where there is none)."""
    try:
        return shutil.disk_usage(SHARED_MEMORY_DIR).free
    except OSError:
        return 0


class DqnAgent:
    """
    Epsilon-greedy DQN over 84x84 uint8 frames, with its replay memory and update schedule.

    Call ``begin_episode(first_frame)`` for the first action of an episode, then
    ``step(frame, reward, terminated, truncated)`` after every action: it stores the
    transition, runs the update schedule and returns the next action, or None when the
    episode has ended (the caller then resets the environment and calls ``begin_episode``).
    Frames are single ``(84, 84)`` uint8 images; the agent stacks ``frame_stack`` of them.
    Exploration follows the standard convention: a random action with probability epsilon.
    """

    def __init__(self, config: DqnConfig, n_actions: int, device: str = 'cpu',
                 mirror_map: list[int] | None = None) -> None:
        if config.mirror_augmentation and mirror_map is None:
            mirror_map = mirror_map_of(config.action_set)
        if mirror_map is not None and sorted(mirror_map) != list(range(n_actions)):
            raise ValueError(f'mirror_map {mirror_map} is not a permutation of {n_actions} '
                             'actions')
        self.config = config
        self.n_actions = n_actions
        self.device = torch.device(device)
        torch.set_num_threads(config.torch_threads)
        # Timed before the seed is set: the timing's own networks draw random weights.
        update = choose_update_numerics(config.numerics, config, n_actions, self.device)
        acting = (NumericsChoice('acting', update.numerics, 'learner=sync: the network of the '
                                 'updates acts') if config.learner == 'sync' else
                  choose_acting_numerics(config.numerics, config.frame_stack, n_actions,
                                         self.device))
        self.numerics = {'update': update, 'acting': acting}
        update_numerics = update.numerics
        torch.manual_seed(config.seed)
        self.online = QNetwork(config.frame_stack, n_actions).to(self.device)
        self.online.set_numerics(self.numerics['acting'].numerics)
        self.replay = ReplayBuffer(config.replay_capacity, frame_stack=config.frame_stack,
                                   n_step=config.n_step, gamma=config.gamma,
                                   seed=(config.seed, 1))
        self._rng = np.random.default_rng([config.seed, 0])
        self._frames = FrameStack(config.frame_stack)
        mirror = (np.asarray(mirror_map, dtype=np.int64)
                  if config.mirror_augmentation else None)
        self.learner_mode = config.learner
        if self.learner_mode == 'process':
            # Twice the ring: room for the checkpoints' tensors that pass through shared
            # memory too.
            needed, free = self.replay.nbytes, _shared_memory_free()
            if free < 2 * needed:
                warnings.warn(f'learner=process needs {needed / 2**20:.0f} MiB of shared '
                              f'memory for the replay memory, {SHARED_MEMORY_DIR} has '
                              f'{free / 2**20:.0f} MiB free: learning in a thread instead '
                              '(enlarge it, e.g. docker run --shm-size, to use a process)')
                self.learner_mode = 'thread'
        self._learner: Learner | None = None
        self._replay_lock = threading.Lock()
        self._acting_lock = threading.Lock()
        # The CPUs this process ran on before the agent placed it: close() gives them back.
        self._initial_cpus: set[int] | None = None
        if self.learner_mode == 'process':
            context = torch.multiprocessing.get_context('spawn')
            with _supervised_signals_blocked():  # the first lock starts the resource tracker
                replay_lock, acting_lock = context.Lock(), context.Lock()
            available = cpu_placement.process_cpus()
            placement = self._placement(available)
            try:
                self._schedule = _ProcessSchedule(config, self.online, self.replay, context,
                                                  replay_lock, acting_lock, mirror,
                                                  self.device, update_numerics,
                                                  placement and placement[1])
                self._replay_lock = self._schedule.replay_lock
                self._acting_lock = self._schedule.acting_lock
                if placement is not None and cpu_placement.pin_process(placement[0]):
                    self._initial_cpus = available
            except (OSError, RuntimeError) as error:  # e.g. a file size limit (ulimit -f)
                warnings.warn(f'learner=process: cannot share memory with a learner process '
                              f'({error}); learning in a thread instead')
                self.learner_mode = 'thread'
        if self.learner_mode == 'thread':
            learning_net = QNetwork(config.frame_stack, n_actions).to(self.device)
            learning_net.load_state_dict(self.online.state_dict())
            self._learner = Learner(config, learning_net, self.replay, self._replay_lock,
                                    mirror, self.device, update_numerics)
            self._schedule = _ThreadSchedule(self._learner, self.online, self._acting_lock,
                                             config.torch_threads)
        elif self.learner_mode == 'sync':
            self._learner = Learner(config, self.online, self.replay, self._replay_lock,
                                    mirror, self.device, update_numerics)
            self._schedule = _SyncSchedule(self._learner)
        self.steps = 0
        self.episodes = 0
        self._last_action: int | None = None

    def _placement(self, available: set[int] | None) -> tuple[set[int], set[int]] | None:
        """Return (acting CPUs, learner CPUs) when cpu_affinity asks for them and they exist."""
        if self.config.cpu_affinity != 'auto' or available is None:
            return None
        return cpu_placement.split_cpus(available, self.config.torch_threads)

    @property
    def epsilon(self) -> float:
        """Return the current exploration probability."""
        return linear_epsilon(self.config, self.steps)

    @property
    def stats(self) -> AgentStats:
        """Return the latest loss, mean Q and number of updates."""
        return self._schedule.stats

    @property
    def learner_lost(self) -> str | None:
        """Return None, or how the learner process ended and what of its state is lost."""
        return self._schedule.lost

    def act(self, state: np.ndarray, greedy: bool = False) -> int:
        """Return an action for a uint8 stack ``(frame_stack, 84, 84)``, epsilon-greedy or not."""
        if not greedy and self._rng.random() < self.epsilon:
            return int(self._rng.integers(self.n_actions))
        return int(self.q_values(state).argmax())

    def q_values(self, state: np.ndarray) -> np.ndarray:
        """Return the acting network's Q-values of one stacked state."""
        tensor = torch.from_numpy(np.ascontiguousarray(state))[None].to(self.device)
        with self._acting_lock, torch.no_grad(), self.online.numerics.autocast(self.device):
            return self.online(tensor)[0].float().cpu().numpy()

    def begin_episode(self, frame: np.ndarray) -> int:
        """Start an episode with its first frame; return the first action."""
        with self._replay_lock:
            self.replay.start_episode(frame)
        self._last_action = self.act(self._frames.reset(frame))
        return self._last_action

    def step(self, frame: np.ndarray, reward: float, terminated: bool,
             truncated: bool) -> int | None:
        """Store the last transition, learn when due; return the next action or None at the end."""
        if self._last_action is None:
            raise RuntimeError('DqnAgent.step without an episode: call begin_episode first')
        with self._replay_lock:
            self.replay.append(self._last_action, reward, frame, terminated, truncated)
        self.steps += 1
        if (self.steps >= self.config.learning_starts
                and self.steps % self.config.train_frequency == 0
                and self.replay.can_sample(self.config.batch_size)):
            self._schedule.request()
        if terminated or truncated:
            self.episodes += 1
            self._last_action = None
            return None
        self._last_action = self.act(self._frames.push(frame))
        return self._last_action

    def abandon_episode(self) -> None:
        """End the current episode without a last transition (e.g. the simulator stalled)."""
        with self._replay_lock:
            self.replay.abandon_episode()
        if self._last_action is not None:
            self.episodes += 1
        self._last_action = None

    def update(self) -> None:
        """Run one update now (outside the schedule), e.g. for tests or extra learning."""
        self._schedule.update_now()

    def get_state(self, include_replay: bool = False) -> dict:
        """Return everything to resume: weights, optimizer, counters, RNGs, optionally replay."""
        learner = self._schedule.learner_state()
        state = {
            'online': learner['online'],
            'target': learner['target'],
            'optimizer': learner['optimizer'],
            'steps': self.steps,
            'episodes': self.episodes,
            'updates': learner['updates'],
            'epsilon': self.epsilon,
            'rng': {
                'explore': self._rng.bit_generator.state,
                'mirror': learner['mirror'],
                'torch': torch.get_rng_state(),
            },
        }
        if self._schedule.lost is not None:
            state['learner_lost'] = self._schedule.lost
        if include_replay:
            with self._replay_lock:
                state['replay'] = self.replay.state_dict()
        return state

    def set_state(self, state: dict) -> None:
        """Restore a state from ``get_state``; the next call must be ``begin_episode``."""
        self._schedule.load_learner_state({
            'online': state['online'], 'target': state['target'],
            'optimizer': state['optimizer'], 'updates': state['updates'],
            'mirror': state['rng']['mirror']})
        self.steps = int(state['steps'])
        self.episodes = int(state['episodes'])
        self._rng.bit_generator.state = state['rng']['explore']
        torch.set_rng_state(state['rng']['torch'])
        if 'replay' in state:
            with self._replay_lock:
                self.replay.load_state_dict(state['replay'])
        self._last_action = None

    def close(self) -> None:
        """Stop the learner thread or process (if any); this process gets its CPUs back."""
        self._schedule.close()
        if self._initial_cpus is not None:
            cpu_placement.pin_process(self._initial_cpus)
            self._initial_cpus = None

    def __enter__(self) -> 'DqnAgent':
        """Use the agent as a context manager that closes it."""
        return self

    def __exit__(self, *exc_info: object) -> None:
        """Close the agent."""
        self.close()
