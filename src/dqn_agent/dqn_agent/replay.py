"""
Replay memory: a preallocated uint8 ring of single frames, with n-step sampling.

Every observation is stored once (SB3's ``optimize_memory_usage`` idea): an episode of T
transitions takes T + 1 slots (its T observations that an action was taken from, plus the
final observation). Stacks of ``frame_stack`` frames are rebuilt from indices at sample time;
before an episode's first frame the first frame is repeated, exactly as ``FrameStack`` does
while acting, so a stack never mixes two episodes.

n-step returns are computed at sample time and cut at episode ends: after a *terminated*
transition nothing is bootstrapped; after a *truncated* one the target bootstraps from the
observation where the episode was cut, as if it had gone on.

Transitions of several robots (``streams``) go into one memory, each robot's into a stream of
its own: the ring is split into ``streams`` equal parts with a cursor each (SB3 keeps one
column per environment), so a stack or an n-step window, which follow consecutive slots, never
reaches into another robot's frames.

Sampling is uniform over every stored transition, or, with ``priority_alpha`` > 0,
proportional to priorities (Schaul et al. 2016, "Prioritized Experience Replay": the
proportional variant). A transition's priority is ``(|TD error| + PRIORITY_EPSILON) **
alpha`` of its latest update; a new one gets the largest priority yet, so each is drawn soon
at least once. The batch then carries importance-sampling weights ``P(i) ** -beta`` divided
by the batch's largest, which the learner multiplies into the loss. Priorities live in a
ring field of their own; one cumulative sum over it per batch draws the slots (0.4 ms more
than a uniform batch at 100,000 slots, ``benchmarks/replay_benchmark.py``, against an
update's 30 ms), so no sum tree is kept.
"""

from collections import deque
from dataclasses import dataclass
from typing import Sequence

from line_camera.perception import STATE_SIZE
import numpy as np
import torch


# The arrays that make up the ring (what share_memory moves).
_RING_FIELDS = ('_frames', '_actions', '_rewards', '_terminated', '_truncated', '_has_action',
                '_episode_step', '_cursor', '_priorities', '_max_priority')
# Added to every |TD error| so that no stored transition's priority is 0 (never drawn again).
PRIORITY_EPSILON = 1e-3


@dataclass
class Batch:
    """
    A sampled minibatch.

    ``states``/``next_states`` are uint8 ``(B, frame_stack, H, W)``; the TD target of each row
    is ``returns + discounts * max_a Q(next_states, a)`` (``discounts`` already holds
    ``gamma ** n`` and is 0 after a terminated transition). ``streams``/``starts`` say where
    each row is stored (for ``ReplayBuffer.update_priorities``); ``weights`` are the
    importance-sampling weights of prioritized sampling (float32, at most 1), None when
    sampling is uniform.
    """

    states: np.ndarray
    actions: np.ndarray
    returns: np.ndarray
    next_states: np.ndarray
    discounts: np.ndarray
    streams: np.ndarray
    starts: np.ndarray
    weights: np.ndarray | None = None


class FrameStack:
    """The last ``depth`` frames of the current episode, the first frame repeated at the start."""

    def __init__(self, depth: int) -> None:
        self._frames: deque[np.ndarray] = deque(maxlen=depth)
        self.depth = depth

    def reset(self, frame: np.ndarray) -> np.ndarray:
        """Start a new episode with ``frame``; return the stack ``(depth, H, W)``."""
        self._frames.clear()
        self._frames.extend([frame] * self.depth)
        return self.array()

    def push(self, frame: np.ndarray) -> np.ndarray:
        """Append the next frame of the episode; return the stack."""
        if not self._frames:
            raise RuntimeError('FrameStack.push before reset')
        self._frames.append(frame)
        return self.array()

    def array(self) -> np.ndarray:
        """Return the stack as one uint8 array, oldest frame first."""
        return np.stack(self._frames)


class ReplayBuffer:
    """
    Ring of uint8 frames with per-transition action, reward, terminated and truncated flags.

    Use ``start_episode(first_frame)`` once per episode, then ``append(action, reward,
    next_frame, terminated, truncated)`` per step; after an append that ends the episode the
    next call must be ``start_episode``. With ``streams`` > 1 each call names its robot's
    ``stream``; each stream holds ``capacity // streams`` frames. With ``priority_alpha`` > 0
    sampling is prioritized, and the learner reports each batch's TD errors back with
    ``update_priorities``.
    """

    def __init__(self, capacity: int, frame_shape: tuple[int, int] = (STATE_SIZE, STATE_SIZE),
                 frame_stack: int = 1, n_step: int = 1, gamma: float = 0.99,
                 seed: int | Sequence[int] = 0,
                 shared: dict[str, torch.Tensor] | None = None, streams: int = 1,
                 priority_alpha: float = 0.0) -> None:
        if streams < 1 or capacity // streams < frame_stack + n_step + 1:
            raise ValueError(f'replay capacity {capacity} is too small for {streams} '
                             f'stream(s) of frame_stack {frame_stack} and n_step {n_step}')
        if priority_alpha < 0:
            raise ValueError(f'replay priority_alpha must be >= 0, got {priority_alpha}')
        self.priority_alpha = priority_alpha
        self.streams = streams
        # Each stream's part of the ring: slots [stream * part, (stream + 1) * part).
        self.part = capacity // streams
        self.capacity = self.part * streams
        self.frame_shape = tuple(frame_shape)
        self.frame_stack = frame_stack
        self.n_step = n_step
        self.gamma = gamma
        self._frames = np.zeros((capacity, *self.frame_shape), dtype=np.uint8)
        self._actions = np.zeros(capacity, dtype=np.int64)
        self._rewards = np.zeros(capacity, dtype=np.float32)
        self._terminated = np.zeros(capacity, dtype=bool)
        self._truncated = np.zeros(capacity, dtype=bool)
        self._has_action = np.zeros(capacity, dtype=bool)
        self._episode_step = np.zeros(capacity, dtype=np.int64)
        # Per stream, the absolute index of its next slot (slot = stream * part + index %
        # part), in an array so that a view in another process sees it move.
        self._cursor = np.zeros(streams, dtype=np.int64)
        # Per slot, the sampling priority of its transition (0: no action stored there).
        self._priorities = np.zeros(capacity, dtype=np.float64)
        self._max_priority = np.ones(1, dtype=np.float64)
        self._shared = shared
        if shared is not None:
            for name in _RING_FIELDS:
                array = shared[name].numpy()
                if array.shape != getattr(self, name).shape:
                    raise ValueError(f'shared replay field {name} has shape {array.shape}, '
                                     f'expected {getattr(self, name).shape}')
                setattr(self, name, array)
        self._episode_open = [False] * streams
        self._rng = np.random.default_rng(seed)

    @classmethod
    def for_config(cls, config, shared: dict[str, torch.Tensor] | None = None) -> 'ReplayBuffer':
        """Return the replay memory of a ``DqnConfig``: one stream per robot."""
        return cls(config.replay_capacity, frame_shape=config.state_shape,
                   frame_stack=config.frame_stack, n_step=config.n_step, gamma=config.gamma,
                   seed=(config.seed, 1), shared=shared, streams=config.robots,
                   priority_alpha=config.prioritized_replay_alpha)

    def _held(self) -> np.ndarray:
        """Return the frames each stream holds."""
        return np.minimum(self._cursor, self.part)

    def _slot(self, stream: int | np.ndarray, index: int | np.ndarray) -> int | np.ndarray:
        """Return the ring slot of a stream's absolute frame index."""
        return stream * self.part + index % self.part

    @property
    def nbytes(self) -> int:
        """Return the bytes the ring's arrays take (what :meth:`share_memory` moves)."""
        return sum(getattr(self, name).nbytes for name in _RING_FIELDS)

    def share_memory(self) -> dict[str, torch.Tensor]:
        """
        Move the ring into shared memory; return its arrays for ``ReplayBuffer(shared=...)``.

        A buffer built from them in another process (the learner) reads the same memory:
        every writer and reader must then hold one common lock around ``start_episode`` /
        ``append`` and ``sample``. Calling it again returns the same memory.
        """
        if self._shared is None:
            self._shared = {}
            for name in _RING_FIELDS:
                array = getattr(self, name)
                tensor = torch.empty_like(torch.from_numpy(array)).share_memory_()
                tensor.numpy()[...] = array
                setattr(self, name, tensor.numpy())
                self._shared[name] = tensor
        return self._shared

    def __len__(self) -> int:
        """Return the number of frames held."""
        return int(self._held().sum())

    @property
    def transitions(self) -> int:
        """Count the stored transitions: frames that have an action."""
        return int(self._has_action.sum())

    def start_episode(self, frame: np.ndarray, stream: int = 0) -> None:
        """Store the first observation of a new episode of ``stream``."""
        self._write_frame(frame, 0, stream)
        self._episode_open[stream] = True

    def append(self, action: int, reward: float, next_frame: np.ndarray,
               terminated: bool, truncated: bool, stream: int = 0) -> None:
        """Record the action taken from the stream's newest frame, its reward and next frame."""
        if not self._episode_open[stream]:
            raise RuntimeError('ReplayBuffer.append without an open episode (start_episode)')
        slot = self._slot(stream, int(self._cursor[stream]) - 1)
        self._actions[slot] = action
        self._rewards[slot] = reward
        self._terminated[slot] = terminated
        self._truncated[slot] = truncated
        self._has_action[slot] = True
        self._priorities[slot] = self._max_priority[0]
        self._write_frame(next_frame, self._episode_step[slot] + 1, stream)
        self._episode_open[stream] = not (terminated or truncated)

    def abandon_episode(self, stream: int = 0) -> None:
        """
        Close the stream's open episode without a final transition (the run was cut off).

        Its last frame keeps no action, so the n-step windows that would need it are never
        sampled.
        """
        self._episode_open[stream] = False

    def _write_frame(self, frame: np.ndarray, episode_step: int, stream: int) -> None:
        frame = np.asarray(frame)
        if frame.shape != self.frame_shape or frame.dtype != np.uint8:
            raise ValueError(f'replay frames must be uint8 {self.frame_shape}, got '
                             f'{frame.dtype} {frame.shape}')
        index = int(self._cursor[stream])
        slot = self._slot(stream, index)
        self._frames[slot] = frame
        self._has_action[slot] = False
        self._priorities[slot] = 0.0
        self._terminated[slot] = False
        self._truncated[slot] = False
        self._episode_step[slot] = episode_step
        self._cursor[stream] = index + 1

    def can_sample(self, batch_size: int) -> bool:
        """Return True once at least ``batch_size`` complete transitions are stored."""
        return self.transitions >= batch_size + self.n_step

    def sample(self, batch_size: int, beta: float = 1.0) -> Batch:
        """
        Draw ``batch_size`` transitions with the seeded generator.

        Uniformly, or by priority with importance-sampling exponent ``beta`` (0: no
        correction, 1: full) where ``priority_alpha`` > 0.
        """
        if not self.can_sample(batch_size):
            raise RuntimeError(f'only {self.transitions} transitions stored, need '
                               f'{batch_size + self.n_step}')
        draw = self._draw_by_priority if self.priority_alpha > 0 else self._draw_uniformly
        chosen: list[np.ndarray] = []
        missing = batch_size
        while missing > 0:
            streams, starts = draw(2 * missing)
            valid = self._valid(streams, starts)
            chosen.append(np.stack([streams, starts])[:, valid][:, :missing])
            missing -= chosen[-1].shape[1]
        streams, starts = np.concatenate(chosen, axis=1)
        batch = self._gather(streams, starts)
        if self.priority_alpha > 0:
            # (N P(i)) ** -beta over the batch's largest: N and the priorities' sum cancel.
            weights = (self._priorities[self._slot(streams, starts)]) ** -beta
            batch.weights = (weights / weights.max()).astype(np.float32)
        return batch

    def _draw_uniformly(self, count: int) -> tuple[np.ndarray, np.ndarray]:
        """Return (streams, starts) of ``count`` positions drawn among every stored frame."""
        held = self._held()
        firsts = np.cumsum(held) - held
        positions = self._rng.integers(0, int(held.sum()), size=count)
        streams = np.searchsorted(firsts, positions, side='right') - 1
        return streams, self._cursor[streams] - held[streams] + positions - firsts[streams]

    def _draw_by_priority(self, count: int) -> tuple[np.ndarray, np.ndarray]:
        """Return (streams, starts) of ``count`` slots drawn in proportion to priority."""
        cumulative = np.cumsum(self._priorities)
        slots = np.searchsorted(cumulative, self._rng.random(count) * cumulative[-1],
                                side='right')
        slots = np.minimum(slots, self.capacity - 1)
        streams = slots // self.part
        oldest = self._cursor[streams] - self._held()[streams]
        # The absolute index in [oldest, cursor) that the slot holds.
        return streams, oldest + (slots % self.part - oldest) % self.part

    def update_priorities(self, batch: Batch, td_errors: np.ndarray) -> None:
        """
        Set the priorities of a sampled batch's transitions from their TD errors.

        Rows whose slot was written again since sampling (the ring moved on) are left alone.
        """
        oldest = self._cursor[batch.streams] - self._held()[batch.streams]
        kept = batch.starts >= oldest
        priorities = (np.abs(td_errors[kept]) + PRIORITY_EPSILON) ** self.priority_alpha
        self._priorities[self._slot(batch.streams[kept], batch.starts[kept])] = priorities
        if priorities.size:
            self._max_priority[0] = max(self._max_priority[0], float(priorities.max()))

    def _valid(self, streams: np.ndarray, starts: np.ndarray) -> np.ndarray:
        """Transitions whose stack is still stored and whose n steps are all recorded."""
        slots = self._slot(streams, starts)
        stack_reach = np.minimum(self.frame_stack - 1, self._episode_step[slots])
        oldest = self._cursor[streams] - self._held()[streams]
        valid = self._has_action[slots] & (starts - stack_reach >= oldest)
        _, _, _, complete = self._n_step(streams, starts)
        return valid & complete

    def _n_step(self, streams: np.ndarray, starts: np.ndarray) -> tuple[
            np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Return (returns, discounts, steps taken, complete) of n-step windows from starts."""
        returns = np.zeros(len(starts), dtype=np.float64)
        discount = np.ones(len(starts), dtype=np.float64)
        steps = np.zeros(len(starts), dtype=np.int64)
        running = np.ones(len(starts), dtype=bool)
        complete = np.ones(len(starts), dtype=bool)
        ended_terminal = np.zeros(len(starts), dtype=bool)
        written = self._cursor[streams]
        for offset in range(self.n_step):
            index = starts + offset
            slot = self._slot(streams, index)
            recorded = (index < written) & self._has_action[slot]
            complete &= ~running | recorded
            running &= recorded
            returns += np.where(running, discount * self._rewards[slot], 0.0)
            discount = np.where(running, discount * self.gamma, discount)
            steps += running
            ended_terminal |= running & self._terminated[slot]
            running &= ~(self._terminated[slot] | self._truncated[slot])
        discount = np.where(ended_terminal, 0.0, discount)
        return returns, discount, steps, complete

    def _stacks(self, streams: np.ndarray, ends: np.ndarray) -> np.ndarray:
        """Gather ``(B, frame_stack, H, W)`` stacks whose newest frames are at ``ends``."""
        reach = self._episode_step[self._slot(streams, ends)]
        depth = self.frame_stack
        offsets = np.arange(depth - 1, -1, -1)
        sources = ends[:, None] - np.minimum(offsets[None, :], reach[:, None])
        return self._frames[self._slot(streams[:, None], sources)]

    def _gather(self, streams: np.ndarray, starts: np.ndarray) -> Batch:
        returns, discounts, steps, _ = self._n_step(streams, starts)
        return Batch(
            states=self._stacks(streams, starts),
            actions=self._actions[self._slot(streams, starts)].copy(),
            returns=returns.astype(np.float32),
            next_states=self._stacks(streams, starts + steps),
            discounts=discounts.astype(np.float32),
            streams=streams,
            starts=starts,
        )

    def _order(self, cursors: np.ndarray) -> np.ndarray:
        """Return the slots of the held frames, stream by stream, oldest first."""
        held = np.minimum(cursors, self.part)
        return np.concatenate([self._slot(stream, np.arange(cursor - count, cursor))
                               for stream, (cursor, count) in enumerate(zip(cursors, held))])

    def state_dict(self) -> dict:
        """Return the whole memory as tensors and plain values (torch.load weights_only safe)."""
        order = self._order(self._cursor)
        return {
            'capacity': self.capacity,
            'frame_shape': list(self.frame_shape),
            'frame_stack': self.frame_stack,
            'n_step': self.n_step,
            'streams': self.streams,
            'written': int(self._cursor.sum()),
            'cursors': [int(cursor) for cursor in self._cursor],
            'frames': torch.from_numpy(self._frames[order]),
            'actions': torch.from_numpy(self._actions[order]),
            'rewards': torch.from_numpy(self._rewards[order]),
            'terminated': torch.from_numpy(self._terminated[order]),
            'truncated': torch.from_numpy(self._truncated[order]),
            'has_action': torch.from_numpy(self._has_action[order]),
            'episode_step': torch.from_numpy(self._episode_step[order]),
            'priorities': torch.from_numpy(self._priorities[order]),
            'max_priority': float(self._max_priority[0]),
            'rng': self._rng.bit_generator.state,
        }

    def load_state_dict(self, state: dict) -> None:
        """Restore a memory saved by ``state_dict`` (same capacity, streams, frame shape)."""
        expected = (self.capacity, self.streams, list(self.frame_shape))
        found = (state['capacity'], state.get('streams', 1), list(state['frame_shape']))
        if found != expected:
            raise ValueError(f'replay memory of capacity/streams/frame shape {found} does not '
                             f'fit {expected}')
        cursors = np.asarray(state.get('cursors', [state['written']]), dtype=np.int64)
        order = self._order(cursors)
        held = len(order)
        for name, array in (('frames', self._frames), ('actions', self._actions),
                            ('rewards', self._rewards), ('terminated', self._terminated),
                            ('truncated', self._truncated), ('has_action', self._has_action),
                            ('episode_step', self._episode_step)):
            values = state[name].numpy()
            if len(values) != held:
                raise ValueError(f'replay memory field {name} holds {len(values)} rows, '
                                 f'expected {held}')
            array[order] = values
        # A memory saved before priorities existed: every stored transition as new.
        self._max_priority[0] = state.get('max_priority', 1.0)
        self._priorities[...] = 0.0
        self._priorities[order] = (state['priorities'].numpy() if 'priorities' in state
                                   else np.where(self._has_action[order], 1.0, 0.0))
        self._cursor[...] = cursors
        # Whatever episode was open when saving is over: training resumes with a new one.
        self._episode_open = [False] * self.streams
        self._rng.bit_generator.state = state['rng']
