"""
The DQN agent: epsilon-greedy acting, replay, and the SB3-style update schedule.

The interface follows dqn_zoo's agents (``begin_episode`` / ``step`` return the next action);
the update follows SB3's DQN: one minibatch every ``train_frequency`` environment steps once
``learning_starts`` steps are stored, the target network copied every
``target_update_interval`` updates.

With ``learner='process'`` (the default) or ``'thread'`` the updates run beside acting, on a
learning network of their own (``dqn_agent.schedules``, ``dqn_agent.learner_process``; which
one runs where is ``dqn_agent.learner_placement``). A learner process shares the replay ring
and the acting network's weights through shared memory and never competes with acting for the
GIL; a thread needs no shared memory. Runs in these modes are not bit-for-bit repeatable (when
a copy lands depends on timing); ``'sync'`` is.
"""

from line_follow_contract.actions import action_set, mirror_action_index
import numpy as np
import torch

from . import cpu_placement
from .calibration import choose_acting_numerics, choose_update_numerics, NumericsChoice
from .config import ConfigError, DqnConfig
from .learner import AgentStats
from .learner_placement import start_schedule
from .network import QNetwork
from .replay import FrameStack, ReplayBuffer


def mirror_map_of(action_set_name: str) -> list[int]:
    """Return, for each action index, the index of its left/right mirror image."""
    actions = action_set(action_set_name)
    return [mirror_action_index(actions, index) for index in range(len(actions))]


def resolve_device(setting: str) -> str:
    """Return the torch device of a ``device`` setting: auto = CUDA where this torch has it."""
    if setting == 'auto':
        return 'cuda' if torch.cuda.is_available() else 'cpu'
    if setting == 'cuda' and not torch.cuda.is_available():
        raise ConfigError(f'device cuda: this torch ({torch.__version__}) sees no CUDA device')
    return setting


def linear_epsilon(config: DqnConfig, step: int) -> float:
    """Return the exploration probability after ``step`` environment steps."""
    fraction = min(1.0, step / config.epsilon_decay_steps)
    return config.epsilon_start + fraction * (config.epsilon_end - config.epsilon_start)


class DqnAgent:
    """
    Epsilon-greedy DQN over square uint8 frames, with its replay memory and update schedule.

    Call ``begin_episode(first_frame)`` for the first action of an episode, then
    ``step(frame, reward, terminated, truncated)`` after every action: it stores the
    transition, runs the update schedule and returns the next action, or None when the
    episode has ended (the caller then resets the environment and calls ``begin_episode``).
    Frames are single ``config.state_shape`` uint8 images; the agent stacks ``frame_stack``
    of them. With ``config.robots`` > 1 every call names its robot (``stream``): each robot
    has its own stack, episode and replay stream; ``observe`` and ``choose`` act for several
    robots with one forward pass.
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
        self.online = QNetwork(config.frame_stack, n_actions, config.state_size).to(self.device)
        self.online.set_numerics(self.numerics['acting'].numerics)
        self.replay = ReplayBuffer.for_config(config)
        self._rng = np.random.default_rng([config.seed, 0])
        self._frames = [FrameStack(config.frame_stack) for _ in range(config.robots)]
        mirror = (np.asarray(mirror_map, dtype=np.int64)
                  if config.mirror_augmentation else None)
        placed = start_schedule(config, self.online, self.replay, mirror, self.device,
                                update_numerics)
        self._schedule = placed.schedule
        self.learner_mode = placed.mode
        self._replay_lock, self._acting_lock = placed.replay_lock, placed.acting_lock
        # The CPUs this process ran on before the agent placed it: close() gives them back.
        self._initial_cpus = placed.initial_cpus
        self.steps = 0
        self.episodes = 0
        self._last_action: list[int | None] = [None] * config.robots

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
        """Return an action for a uint8 stack of ``frame_stack`` frames, epsilon-greedy or not."""
        return self.act_many([state], greedy)[0]

    def act_many(self, states: list[np.ndarray], greedy: bool = False) -> list[int]:
        """Return an action for each stack: exploration drawn in order, one forward pass."""
        actions: list[int | None] = [None] * len(states)
        for index in range(len(states)):
            if not greedy and self._rng.random() < self.epsilon:
                actions[index] = int(self._rng.integers(self.n_actions))
        chosen = [index for index, action in enumerate(actions) if action is None]
        if chosen:
            values = self.q_values(np.stack([states[index] for index in chosen]))
            for index, row in zip(chosen, values):
                actions[index] = int(row.argmax())
        return actions

    def q_values(self, state: np.ndarray) -> np.ndarray:
        """Return the acting network's Q-values of one stacked state, or of a batch of them."""
        tensor = torch.from_numpy(np.ascontiguousarray(state))
        single = tensor.dim() == 3
        tensor = (tensor[None] if single else tensor).to(self.device)
        with self._acting_lock, torch.no_grad(), self.online.numerics.autocast(self.device):
            values = self.online(tensor).float().cpu().numpy()
        return values[0] if single else values

    def begin_episode(self, frame: np.ndarray, stream: int = 0) -> int:
        """Start an episode with its first frame; return the first action."""
        return self.choose([stream], [self.observe(frame, stream=stream)])[0]

    def step(self, frame: np.ndarray, reward: float, terminated: bool,
             truncated: bool, stream: int = 0) -> int | None:
        """Store the last transition, learn when due; return the next action or None at the end."""
        stack = self.observe(frame, (reward, terminated, truncated), stream)
        return None if stack is None else self.choose([stream], [stack])[0]

    def observe(self, frame: np.ndarray, outcome: tuple[float, bool, bool] | None = None,
                stream: int = 0) -> np.ndarray | None:
        """
        Take a robot's frame; return its stack to act on, or None when its episode ended.

        ``outcome`` None begins an episode with ``frame``; else it is the ``(reward,
        terminated, truncated)`` of the robot's last action, whose transition is stored (and
        an update requested when one is due). ``choose`` then acts on the stacks.
        """
        frames = self._frames[stream]
        if outcome is None:
            with self._replay_lock:
                self.replay.start_episode(frame, stream)
            return frames.reset(frame)
        reward, terminated, truncated = outcome
        if self._last_action[stream] is None:
            raise RuntimeError('DqnAgent.step without an episode: call begin_episode first')
        with self._replay_lock:
            self.replay.append(self._last_action[stream], reward, frame, terminated, truncated,
                               stream)
        self.steps += 1
        if (self.steps >= self.config.learning_starts
                and self.steps % self.config.train_frequency == 0
                and self.replay.can_sample(self.config.batch_size)):
            self._schedule.request()
        if terminated or truncated:
            self.episodes += 1
            self._last_action[stream] = None
            return None
        return frames.push(frame)

    def choose(self, streams: list[int], stacks: list[np.ndarray]) -> list[int]:
        """Act for each robot on its stack from ``observe`` (one forward pass for all)."""
        actions = self.act_many(stacks)
        for stream, action in zip(streams, actions):
            self._last_action[stream] = action
        return actions

    def follow(self, stream: int, action: int) -> int:
        """Take ``action``, chosen by another controller (a demonstration), as the robot's."""
        if not 0 <= action < self.n_actions:
            raise ValueError(f'action {action} is not one of the {self.n_actions} actions')
        self._last_action[stream] = int(action)
        return int(action)

    def abandon_episode(self, stream: int = 0) -> None:
        """End the robot's episode without a last transition (e.g. the simulator stalled)."""
        with self._replay_lock:
            self.replay.abandon_episode(stream)
        if self._last_action[stream] is not None:
            self.episodes += 1
        self._last_action[stream] = None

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
        self._last_action = [None] * self.config.robots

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
