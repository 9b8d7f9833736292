"""
The DQN agent: epsilon-greedy acting, replay, and the SB3-style update schedule.

The interface follows dqn_zoo's agents (``begin_episode`` / ``step`` return the next action);
the update follows SB3's DQN: one minibatch every ``train_frequency`` environment steps once
``learning_starts`` steps are stored, the target network copied every
``target_update_interval`` updates.

With ``learner='thread'`` the updates run in a background thread on the learning network
(torch releases the GIL while it computes) and the weights are copied into the acting network
after every update, under a lock; acting never waits for an update unless the learner falls
more than ``MAX_UPDATE_BACKLOG`` updates behind, which keeps the replay ratio exact. Runs in
this mode are not bit-for-bit repeatable (when a copy lands depends on timing); ``'sync'`` is.
"""

from dataclasses import dataclass
import math
import sys
import threading

from line_camera.actions import action_set, mirror_action_index
import numpy as np
import torch
from torch.nn import functional

from .config import DqnConfig
from .network import QNetwork
from .replay import Batch, FrameStack, ReplayBuffer

MAX_UPDATE_BACKLOG = 2
# The acting thread must get the GIL back quickly from the learner thread: the default 5 ms
# switch interval would add up to 5 ms to a lockstep round trip of about 6 ms.
LEARNER_SWITCH_INTERVAL_S = 0.0005


def bf16_supported(device: torch.device) -> bool:
    """Tell whether bfloat16 autocast is computed natively (not emulated) on ``device``."""
    if device.type == 'cuda':
        return torch.cuda.is_bf16_supported()
    return device.type == 'cpu' and torch.ops.mkldnn._is_mkldnn_bf16_supported()


def mirror_map_of(action_set_name: str) -> list[int]:
    """Return, for each action index, the index of its left/right mirror image."""
    actions = action_set(action_set_name)
    return [mirror_action_index(actions, index) for index in range(len(actions))]


def linear_epsilon(config: DqnConfig, step: int) -> float:
    """Return the exploration probability after ``step`` environment steps."""
    fraction = min(1.0, step / config.epsilon_decay_steps)
    return config.epsilon_start + fraction * (config.epsilon_end - config.epsilon_start)


@dataclass
class AgentStats:
    """Latest learning figures: loss and mean Q of the last update, and update count."""

    last_loss: float = math.nan
    mean_q: float = math.nan
    updates: int = 0


class _Learner:
    """The learning network, its target network, the optimizer and one DQN update."""

    def __init__(self, config: DqnConfig, net: QNetwork, replay: ReplayBuffer,
                 replay_lock: threading.Lock, mirror_map: np.ndarray | None,
                 device: torch.device) -> None:
        self.config = config
        self.net = net
        self.target = QNetwork(net.in_channels, net.n_actions).to(device)
        self.target.load_state_dict(net.state_dict())
        self.target.requires_grad_(False)
        self.optimizer = torch.optim.Adam(net.parameters(), lr=config.learning_rate,
                                          eps=config.adam_eps)
        self.replay = replay
        self.replay_lock = replay_lock
        self.mirror_map = mirror_map
        self.mirror_rng = np.random.default_rng([config.seed, 2])
        self.device = device
        self.bf16 = config.bf16_autocast and bf16_supported(device)
        self.stats = AgentStats()

    def _tensors(self, batch: Batch) -> tuple[torch.Tensor, ...]:
        states = torch.from_numpy(batch.states)
        next_states = torch.from_numpy(batch.next_states)
        actions = batch.actions
        if self.mirror_map is not None:
            flip = self.mirror_rng.random(len(actions)) < 0.5
            rows = torch.from_numpy(flip)[:, None, None, None]
            states = torch.where(rows, states.flip(-1), states)
            next_states = torch.where(rows, next_states.flip(-1), next_states)
            actions = np.where(flip, self.mirror_map[actions], actions)
        return tuple(tensor.to(self.device) for tensor in (
            states, torch.from_numpy(actions), torch.from_numpy(batch.returns), next_states,
            torch.from_numpy(batch.discounts)))

    def update(self) -> None:
        """Sample a minibatch, take one Adam step, copy the target network when due."""
        with self.replay_lock:
            batch = self.replay.sample(self.config.batch_size)
        states, actions, returns, next_states, discounts = self._tensors(batch)
        with torch.autocast(self.device.type, dtype=torch.bfloat16,
                            enabled=self.bf16):
            q_values = self.net(states).gather(1, actions[:, None]).squeeze(1).float()
            with torch.no_grad():
                next_target_q = self.target(next_states).float()
                if self.config.double_dqn:
                    next_actions = self.net(next_states).argmax(dim=1, keepdim=True)
                    next_q = next_target_q.gather(1, next_actions).squeeze(1)
                else:
                    next_q = next_target_q.max(dim=1).values
                td_target = returns + discounts * next_q
        if self.config.loss == 'huber':
            loss = functional.smooth_l1_loss(q_values, td_target)
        else:
            loss = 0.5 * functional.mse_loss(q_values, td_target)
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        if self.config.max_grad_norm > 0:
            torch.nn.utils.clip_grad_norm_(self.net.parameters(), self.config.max_grad_norm)
        self.optimizer.step()
        updates = self.stats.updates + 1
        if updates % self.config.target_update_interval == 0:
            self.target.load_state_dict(self.net.state_dict())
        self.stats = AgentStats(float(loss.detach()), float(q_values.detach().mean()), updates)


class _SyncSchedule:
    """Run each due update at once, on the acting network itself."""

    def __init__(self, learner: _Learner) -> None:
        self.learner = learner

    def request(self) -> None:
        self.learner.update()

    def drain(self) -> None:
        """Nothing is ever pending."""

    def close(self) -> None:
        """Nothing to stop."""


class _ThreadSchedule:
    """Run due updates in a background thread and publish the weights to the acting net."""

    def __init__(self, learner: _Learner, acting_net: QNetwork, acting_lock: threading.Lock,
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
                with self.acting_lock, torch.no_grad():
                    for acting, learning in zip(self.acting_net.parameters(),
                                                self.learner.net.parameters()):
                        acting.copy_(learning)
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
                raise RuntimeError(f'the learner thread failed: {self.error}') from self.error

    def request(self) -> None:
        with self.condition:
            self.requested += 1
            self.condition.notify_all()
        self._wait(MAX_UPDATE_BACKLOG)

    def drain(self) -> None:
        """Wait until every requested update is done (before reading or saving weights)."""
        self._wait(0)

    def close(self) -> None:
        with self.condition:
            self.stopping = True
            self.condition.notify_all()
        self.thread.join()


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
        torch.manual_seed(config.seed)
        self.online = QNetwork(config.frame_stack, n_actions).to(self.device)
        self.replay = ReplayBuffer(config.replay_capacity, frame_stack=config.frame_stack,
                                   n_step=config.n_step, gamma=config.gamma,
                                   seed=(config.seed, 1))
        self._replay_lock = threading.Lock()
        self._acting_lock = threading.Lock()
        self._rng = np.random.default_rng([config.seed, 0])
        self._frames = FrameStack(config.frame_stack)
        mirror = (np.asarray(mirror_map, dtype=np.int64)
                  if config.mirror_augmentation else None)
        if config.learner == 'thread':
            learning_net = QNetwork(config.frame_stack, n_actions).to(self.device)
            learning_net.load_state_dict(self.online.state_dict())
            self._learner = _Learner(config, learning_net, self.replay, self._replay_lock,
                                     mirror, self.device)
            self._schedule = _ThreadSchedule(self._learner, self.online, self._acting_lock,
                                             config.torch_threads)
        else:
            self._learner = _Learner(config, self.online, self.replay, self._replay_lock,
                                     mirror, self.device)
            self._schedule = _SyncSchedule(self._learner)
        self.steps = 0
        self.episodes = 0
        self._last_action: int | None = None

    @property
    def epsilon(self) -> float:
        """Return the current exploration probability."""
        return linear_epsilon(self.config, self.steps)

    @property
    def stats(self) -> AgentStats:
        """Return the latest loss, mean Q and number of updates."""
        return self._learner.stats

    def act(self, state: np.ndarray, greedy: bool = False) -> int:
        """Return an action for a uint8 stack ``(frame_stack, 84, 84)``, epsilon-greedy or not."""
        if not greedy and self._rng.random() < self.epsilon:
            return int(self._rng.integers(self.n_actions))
        return int(self.q_values(state).argmax())

    def q_values(self, state: np.ndarray) -> np.ndarray:
        """Return the acting network's Q-values of one stacked state."""
        tensor = torch.from_numpy(np.ascontiguousarray(state))[None].to(self.device)
        with self._acting_lock, torch.no_grad():
            return self.online(tensor)[0].cpu().numpy()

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
        self._schedule.drain()
        self._learner.update()
        if self._learner.net is not self.online:
            with self._acting_lock:
                self.online.load_state_dict(self._learner.net.state_dict())

    def get_state(self, include_replay: bool = False) -> dict:
        """Return everything to resume: weights, optimizer, counters, RNGs, optionally replay."""
        self._schedule.drain()
        state = {
            'online': self._learner.net.state_dict(),
            'target': self._learner.target.state_dict(),
            'optimizer': self._learner.optimizer.state_dict(),
            'steps': self.steps,
            'episodes': self.episodes,
            'updates': self._learner.stats.updates,
            'epsilon': self.epsilon,
            'rng': {
                'explore': self._rng.bit_generator.state,
                'mirror': self._learner.mirror_rng.bit_generator.state,
                'torch': torch.get_rng_state(),
            },
        }
        if include_replay:
            with self._replay_lock:
                state['replay'] = self.replay.state_dict()
        return state

    def set_state(self, state: dict) -> None:
        """Restore a state from ``get_state``; the next call must be ``begin_episode``."""
        self._schedule.drain()
        with self._acting_lock:
            self._learner.net.load_state_dict(state['online'])
            if self._learner.net is not self.online:
                self.online.load_state_dict(state['online'])
        self._learner.target.load_state_dict(state['target'])
        self._learner.optimizer.load_state_dict(state['optimizer'])
        self.steps = int(state['steps'])
        self.episodes = int(state['episodes'])
        self._learner.stats = AgentStats(updates=int(state['updates']))
        self._rng.bit_generator.state = state['rng']['explore']
        self._learner.mirror_rng.bit_generator.state = state['rng']['mirror']
        torch.set_rng_state(state['rng']['torch'])
        if 'replay' in state:
            with self._replay_lock:
                self.replay.load_state_dict(state['replay'])
        self._last_action = None

    def close(self) -> None:
        """Stop the learner thread (if any)."""
        self._schedule.close()

    def __enter__(self) -> 'DqnAgent':
        """Use the agent as a context manager that closes it."""
        return self

    def __exit__(self, *exc_info: object) -> None:
        """Close the agent."""
        self.close()
