"""Replay ring: shapes, stacks that never cross episodes, n-step targets, determinism."""

import io

from dqn_agent.replay import Batch, FrameStack, ReplayBuffer
import numpy as np
import pytest
import torch


def frame(value: int, shape=(84, 84)) -> np.ndarray:
    """Return a frame whose every pixel is ``value`` (encodes where it came from)."""
    return np.full(shape, value, dtype=np.uint8)


def fill(replay: ReplayBuffer, episodes: list[list[float]], ends: list[str],
         shape=(84, 84)) -> None:
    """Store episodes of the given rewards; frame value = 10 * episode + step (mod 256)."""
    for number, (rewards, end) in enumerate(zip(episodes, ends)):
        replay.start_episode(frame(10 * number % 256, shape))
        for step, reward in enumerate(rewards, start=1):
            last = step == len(rewards)
            replay.append(step % 3, reward, frame((10 * number + step) % 256, shape),
                          terminated=last and end == 'terminated',
                          truncated=last and end == 'truncated')


def test_sample_shapes_and_dtypes():
    replay = ReplayBuffer(500, frame_stack=4, n_step=3, seed=0)
    fill(replay, [[1.0] * 30, [0.5] * 40], ['terminated', 'truncated'])
    batch = replay.sample(32)
    assert batch.states.shape == (32, 4, 84, 84) and batch.states.dtype == np.uint8
    assert batch.next_states.shape == (32, 4, 84, 84) and batch.next_states.dtype == np.uint8
    assert batch.actions.shape == (32,) and batch.actions.dtype == np.int64
    assert batch.returns.dtype == np.float32 and batch.discounts.dtype == np.float32
    # 72 frames stored for 70 transitions: every frame once, no obs/next_obs copies
    assert len(replay) == 72 and replay.transitions == 70


def test_stacks_never_cross_episode_starts():
    replay = ReplayBuffer(1000, frame_shape=(2, 2), frame_stack=4, n_step=2, seed=3)
    fill(replay, [[1.0] * 5, [1.0] * 2, [1.0] * 7, [1.0] * 6],
         ['terminated', 'truncated', 'terminated', 'truncated'], shape=(2, 2))
    for _ in range(20):
        batch = replay.sample(16)
        for stack in np.concatenate([batch.states, batch.next_states]):
            values = stack[:, 0, 0].astype(int)
            episodes = values // 10
            assert (episodes == episodes[0]).all(), values
            steps = values % 10
            # repeated first frame, then consecutive steps: never decreasing, +1 at most
            assert (np.diff(steps) >= 0).all() and (np.diff(steps) <= 1).all(), values
            repeated = steps[steps == steps[0]]
            assert len(repeated) == 1 or steps[0] == 0, values


def test_n_step_returns_cut_at_terminated_and_truncated_ends():
    gamma = 0.5
    for end, bootstrap in (('terminated', 0.0), ('truncated', 1.0)):
        replay = ReplayBuffer(100, frame_shape=(1, 1), frame_stack=1, n_step=3, gamma=gamma,
                              seed=0)
        fill(replay, [[1.0, 2.0, 3.0, 4.0]], [end], shape=(1, 1))
        replay.start_episode(frame(200, (1, 1)))  # a pending frame, never a sample
        seen = {}
        while len(seen) < 4:
            batch = replay.sample(1)
            seen[int(batch.states[0, 0, 0, 0])] = (float(batch.returns[0]),
                                                   float(batch.discounts[0]),
                                                   int(batch.next_states[0, 0, 0, 0]))
        # hand-computed: R_t = r_t + g r_t+1 + g^2 r_t+2, cut at the episode end
        assert seen[0] == (1 + 0.5 * 2 + 0.25 * 3, 0.125, 3)
        assert seen[1] == (2 + 0.5 * 3 + 0.25 * 4, 0.125 * bootstrap, 4)
        assert seen[2] == (3 + 0.5 * 4, 0.25 * bootstrap, 4)
        assert seen[3] == (4.0, 0.5 * bootstrap, 4)
        assert 200 not in seen


def test_one_step_targets_terminated_versus_truncated():
    replay = ReplayBuffer(100, frame_shape=(1, 1), n_step=1, gamma=0.9, seed=0)
    fill(replay, [[5.0], [7.0]], ['terminated', 'truncated'], shape=(1, 1))
    targets = {}
    while len(targets) < 2:
        batch = replay.sample(1)
        targets[int(batch.states[0, 0, 0, 0])] = (float(batch.returns[0]),
                                                  float(batch.discounts[0]))
    assert targets[0] == (5.0, 0.0)
    assert targets[10] == (7.0, pytest.approx(0.9))


def test_transitions_still_running_are_not_sampled_until_complete():
    replay = ReplayBuffer(100, frame_shape=(1, 1), n_step=3, seed=0)
    replay.start_episode(frame(0, (1, 1)))
    for step in range(1, 6):
        replay.append(0, 1.0, frame(step, (1, 1)), False, False)
    starts = {int(replay.sample(1).states[0, 0, 0, 0]) for _ in range(100)}
    assert starts == {0, 1, 2}  # 3 and 4 still wait for their third reward


def test_ring_overwrites_oldest_and_never_samples_a_broken_stack():
    replay = ReplayBuffer(25, frame_shape=(2, 2), frame_stack=3, n_step=1, seed=1)
    fill(replay, [[1.0] * 9] * 6, ['terminated'] * 6, shape=(2, 2))
    assert len(replay) == 25
    for _ in range(50):
        batch = replay.sample(8)
        for stack in batch.states:
            values = stack[:, 0, 0].astype(int)
            assert (values // 10 == values[0] // 10).all()
            assert values[0] // 10 >= 3  # episodes 0-2 are overwritten (10 frames each)


def test_same_seed_same_samples_different_seed_different():
    batches = []
    for seed in (7, 7, 8):
        replay = ReplayBuffer(300, frame_stack=2, n_step=3, seed=seed)
        fill(replay, [[float(i) for i in range(50)], [1.0] * 60], ['truncated', 'terminated'])
        batches.append(replay.sample(32))
    assert np.array_equal(batches[0].states, batches[1].states)
    assert np.array_equal(batches[0].returns, batches[1].returns)
    assert not np.array_equal(batches[0].actions, batches[2].actions) or not np.array_equal(
        batches[0].states, batches[2].states)


def test_state_dict_round_trip_through_weights_only_load():
    replay = ReplayBuffer(40, frame_shape=(3, 3), frame_stack=2, n_step=2, seed=5)
    fill(replay, [[1.0] * 15, [2.0] * 20], ['terminated', 'truncated'], shape=(3, 3))
    buffer = io.BytesIO()
    torch.save(replay.state_dict(), buffer)
    buffer.seek(0)
    restored = ReplayBuffer(40, frame_shape=(3, 3), frame_stack=2, n_step=2, seed=99)
    restored.load_state_dict(torch.load(buffer, weights_only=True))
    first, second = replay.sample(10), restored.sample(10)
    for name in ('states', 'actions', 'returns', 'next_states', 'discounts'):
        assert np.array_equal(getattr(first, name), getattr(second, name))
    with pytest.raises(ValueError, match='does not fit'):
        ReplayBuffer(50, frame_shape=(3, 3)).load_state_dict(replay.state_dict())


def test_bad_use_is_refused():
    replay = ReplayBuffer(50, frame_shape=(2, 2), n_step=1)
    with pytest.raises(RuntimeError, match='start_episode'):
        replay.append(0, 0.0, frame(1, (2, 2)), False, False)
    with pytest.raises(ValueError, match='uint8'):
        replay.start_episode(np.zeros((3, 3), dtype=np.uint8))
    replay.start_episode(frame(0, (2, 2)))
    with pytest.raises(RuntimeError, match='transitions stored'):
        replay.sample(4)


def test_frame_stack_repeats_the_first_frame_like_the_replay():
    stack = FrameStack(3)
    assert stack.reset(frame(1, (1, 1)))[:, 0, 0].tolist() == [1, 1, 1]
    assert stack.push(frame(2, (1, 1)))[:, 0, 0].tolist() == [1, 1, 2]
    assert stack.push(frame(3, (1, 1)))[:, 0, 0].tolist() == [1, 2, 3]
    assert stack.push(frame(4, (1, 1)))[:, 0, 0].tolist() == [2, 3, 4]


def test_a_view_of_the_shared_ring_sees_what_the_owner_stores():
    owner = ReplayBuffer(200, frame_stack=2, n_step=3, seed=0)
    fill(owner, [[1.0] * 10], ['truncated'])
    shared = owner.share_memory()
    assert all(tensor.is_shared() for tensor in shared.values())
    assert owner.share_memory() is shared
    view = ReplayBuffer(200, frame_stack=2, n_step=3, seed=5, shared=shared)
    assert len(view) == 11 and view.transitions == 10
    fill(owner, [[0.5] * 30, [2.0] * 300], ['terminated', 'truncated'])  # wraps the ring
    assert len(view) == len(owner) == 200 and view.transitions == owner.transitions
    same_seed = ReplayBuffer(200, frame_stack=2, n_step=3, seed=5, shared=shared)
    first, second = view.sample(16), same_seed.sample(16)
    for name in ('states', 'actions', 'returns', 'next_states', 'discounts'):
        assert np.array_equal(getattr(first, name), getattr(second, name))
    assert (first.returns > 0).all()


def test_a_shared_ring_of_another_size_is_refused():
    shared = ReplayBuffer(100).share_memory()
    with pytest.raises(ValueError, match='shape'):
        ReplayBuffer(200, shared=shared)


def test_robots_streams_never_mix_frames_in_a_stack_nor_returns_across_robots():
    # Two robots step in turn into one small ring (each stream wraps several times). Robot r's
    # frames are 128 * r + the step in its episode, its rewards 1 (robot 0) or 10 (robot 1).
    gamma, n_step, depth = 0.9, 3, 4
    replay = ReplayBuffer(2 * 60, frame_shape=(2, 2), frame_stack=depth, n_step=n_step,
                          gamma=gamma, seed=3, streams=2)
    lengths = {0: [7, 12, 5, 20, 9] * 4, 1: [11, 4, 16, 8] * 5}
    progress = {robot: [0, 0] for robot in (0, 1)}  # (episode, step)
    for robot in (0, 1):
        replay.start_episode(frame(128 * robot, (2, 2)), stream=robot)
    for _ in range(160):
        for robot in (0, 1):
            episode, step = progress[robot]
            step += 1
            last = step == lengths[robot][episode]
            replay.append(robot, 1.0 + 9.0 * robot, frame(128 * robot + step, (2, 2)),
                          terminated=last and episode % 2 == 0,
                          truncated=last and episode % 2 == 1, stream=robot)
            if last:
                episode, step = episode + 1, 0
                replay.start_episode(frame(128 * robot, (2, 2)), stream=robot)
            progress[robot] = [episode, step]
    one_robot_returns = {round(sum(gamma ** k for k in range(steps)), 5)
                         for steps in range(1, n_step + 1)}
    for _ in range(20):
        batch = replay.sample(64)
        for states, next_states, action, returned, discount in zip(
                batch.states[:, :, 0, 0].astype(int), batch.next_states[:, :, 0, 0].astype(int),
                batch.actions, batch.returns, batch.discounts):
            robot = action  # robot r took action r
            for stack in (states, next_states):
                assert all(128 * robot <= value < 128 * (robot + 1) for value in stack), stack
                steps = np.diff(stack)
                # the first frame repeated at an episode start, then one step at a time
                assert set(steps) <= {0, 1} and list(steps) == sorted(steps), stack
            assert round(float(returned) / (1.0 + 9.0 * robot), 5) in one_robot_returns
            assert discount == 0.0 or round(float(discount), 5) in {
                round(gamma ** k, 5) for k in range(1, n_step + 1)}
    restored = ReplayBuffer(2 * 60, frame_shape=(2, 2), frame_stack=depth, n_step=n_step,
                            gamma=gamma, streams=2)
    restored.load_state_dict(replay.state_dict())
    first, second = replay.sample(16), restored.sample(16)
    assert np.array_equal(first.states, second.states)
    assert np.array_equal(first.returns, second.returns)
    with pytest.raises(ValueError, match='streams'):
        ReplayBuffer(2 * 60, frame_shape=(2, 2), frame_stack=depth,
                     n_step=n_step).load_state_dict(replay.state_dict())


def prioritized(capacity=200, alpha=1.0) -> ReplayBuffer:
    """
    Return a prioritized memory holding one terminated 60-step episode of 1x1 frames.

    Transition k (stored at index k) has reward k.
    """
    replay = ReplayBuffer(capacity, frame_shape=(1, 1), n_step=1, seed=4, priority_alpha=alpha)
    fill(replay, [[float(step) for step in range(60)]], ['terminated'], shape=(1, 1))
    return replay


def rows_at(starts: np.ndarray) -> Batch:
    """Return a batch naming the transitions at ``starts`` of stream 0 (for priorities)."""
    empty = np.zeros(0)
    return Batch(empty, empty, empty, empty, empty, np.zeros(len(starts), dtype=np.int64),
                 np.asarray(starts))


EVERY_ROW = np.arange(60)


def test_uniform_sampling_carries_no_weights_and_prioritized_weights_peak_at_one():
    replay = ReplayBuffer(200, frame_shape=(1, 1), n_step=1, seed=4)
    fill(replay, [[1.0] * 60], ['terminated'], shape=(1, 1))
    assert replay.sample(8).weights is None
    batch = prioritized().sample(16, beta=0.5)
    # every transition is new, so all share the largest priority: equal weights of 1
    assert batch.weights.dtype == np.float32 and np.allclose(batch.weights, 1.0)


def test_sampling_follows_the_td_errors_reported_back():
    replay = prioritized()
    # the transition of reward 7.0 gets a TD error 100 times the others'
    replay.update_priorities(rows_at(EVERY_ROW), np.where(EVERY_ROW == 7, 100.0, 1.0))
    draws = np.concatenate([replay.sample(32, beta=1.0).returns for _ in range(50)])
    share = np.mean(draws == 7.0)
    # proportional to |error| + 0.001: 100 / (100 + 59 * 1) = 0.63 of the draws
    assert 0.55 < share < 0.71, share
    weighted = replay.sample(50, beta=1.0)
    rare, common = weighted.returns == 7.0, weighted.returns != 7.0
    assert rare.any() and common.any()
    # beta 1 undoes the 100x preference: the frequent row weighs 1/100 of the others
    assert np.allclose(weighted.weights[common], 1.0)
    assert np.allclose(weighted.weights[rare], (1.001 / 100.001), rtol=1e-5)


def test_a_new_transition_gets_the_largest_priority_yet():
    replay = prioritized(alpha=0.5)
    replay.update_priorities(rows_at(EVERY_ROW), np.full(60, 3.0))
    replay.start_episode(frame(1, (1, 1)))
    replay.append(0, 42.0, frame(2, (1, 1)), terminated=True, truncated=False)
    # 59 transitions at (3.001 ** 0.5 = 1.73) and the new one at the largest seen
    draws = np.concatenate([replay.sample(32).returns for _ in range(50)])
    assert 0.005 < np.mean(draws == 42.0) < 0.05


def test_priorities_of_overwritten_slots_are_left_to_their_new_transitions():
    # 40 slots hold transitions 21..59 of the first episode
    replay = prioritized(capacity=40)
    batch = replay.sample(30)
    # 21 new frames overwrite transitions 21..41 before the batch's errors come back
    replay.start_episode(frame(1, (1, 1)))
    for step in range(20):
        replay.append(0, -1.0, frame(2, (1, 1)), terminated=step == 19, truncated=False)
    replay.update_priorities(batch, np.full(30, 1e6))
    draws = np.concatenate([replay.sample(30).returns for _ in range(10)])
    # only the batch's rows that were still stored (42..59) took the huge priority
    assert (draws >= 42.0).mean() > 0.99 and not (draws == -1.0).any()
    assert np.isin(batch.starts, np.arange(42, 60)).any()


def test_priorities_survive_a_state_dict_round_trip_and_older_memories_load():
    replay = prioritized()
    replay.update_priorities(rows_at(EVERY_ROW), np.where(EVERY_ROW == 7, 1000.0, 0.0))
    state = replay.state_dict()
    restored = ReplayBuffer(200, frame_shape=(1, 1), n_step=1, seed=4, priority_alpha=1.0)
    restored.load_state_dict(state)
    assert np.mean(restored.sample(50).returns == 7.0) > 0.9
    older = {name: value for name, value in state.items()
             if name not in ('priorities', 'max_priority')}
    restored.load_state_dict(older)
    draws = np.concatenate([restored.sample(50).returns for _ in range(10)])
    assert 0.0 < np.mean(draws == 7.0) < 0.1
    with pytest.raises(ValueError, match='priority_alpha'):
        ReplayBuffer(200, priority_alpha=-0.5)
