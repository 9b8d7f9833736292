"""DqnAgent: the update moves Q toward its target, seeds repeat, state round trips."""

import copy
import os
import signal
import threading

from dqn_agent.agent import DqnAgent, linear_epsilon, mirror_map_of, resolve_device
from dqn_agent.config import ConfigError, DqnConfig
from dqn_agent.cpu_placement import process_cpus, thread_cpu_sets
from dqn_agent.numerics import BASELINE
from dqn_agent.schedules import LearnerError
import numpy as np
import pytest
import torch


def small_config(**overrides) -> DqnConfig:
    """Return a config that learns within a few hundred steps."""
    values = {'replay_capacity': 2_000, 'learning_starts': 100, 'batch_size': 8,
              'train_frequency': 4, 'target_update_interval': 10, 'epsilon_decay_steps': 500,
              'learner': 'sync', 'mirror_augmentation': False}
    values.update(overrides)
    return DqnConfig(**values)


class ToyTask:
    """A deterministic stand-in for the camera: frames and rewards from a seeded generator."""

    def __init__(self, seed: int) -> None:
        self.rng = np.random.default_rng(seed)
        self.t = 0

    def frame(self) -> np.ndarray:
        return self.rng.integers(0, 256, (84, 84), dtype=np.uint8)

    def step(self, action: int) -> tuple[np.ndarray, float, bool, bool]:
        self.t += 1
        return self.frame(), float(action == 1) - 0.5, self.t % 97 == 0, self.t % 53 == 0


def run(agent: DqnAgent, task: ToyTask, steps: int) -> list[int]:
    """Drive ``agent`` for ``steps`` steps; return every action it chose."""
    actions = [agent.begin_episode(task.frame())]
    while len(actions) < steps:
        frame, reward, terminated, truncated = task.step(actions[-1])
        action = agent.step(frame, reward, terminated, truncated)
        actions.append(agent.begin_episode(task.frame()) if action is None else action)
    return actions


def test_same_seed_and_settings_give_the_same_first_1000_actions():
    runs = []
    for seed in (3, 3, 4):
        config = small_config(seed=seed, learning_starts=600)
        with DqnAgent(config, 3) as agent:
            runs.append(run(agent, ToyTask(0), 1000))
            assert agent.stats.updates > 90  # learning took part in those steps
    assert runs[0] == runs[1]
    assert runs[0] != runs[2]


def test_epsilon_decays_linearly_then_stays():
    config = small_config(epsilon_start=1.0, epsilon_end=0.1, epsilon_decay_steps=100)
    assert linear_epsilon(config, 0) == 1.0
    assert linear_epsilon(config, 50) == pytest.approx(0.55)
    assert linear_epsilon(config, 100) == pytest.approx(0.1)
    assert linear_epsilon(config, 10_000) == pytest.approx(0.1)


def fill_terminal_transitions(agent: DqnAgent, count: int, reward: float) -> None:
    """One-step episodes that end with ``reward``: the TD target is exactly ``reward``."""
    rng = np.random.default_rng(1)
    for _ in range(count):
        agent.begin_episode(rng.integers(0, 256, (84, 84), dtype=np.uint8))
        agent.step(rng.integers(0, 256, (84, 84), dtype=np.uint8), reward, True, False)


@pytest.mark.parametrize('loss', ['mse_half', 'huber'])
def test_updates_move_q_toward_a_fixed_target(loss):
    config = small_config(loss=loss, learning_starts=10**6, batch_size=16,
                          learning_rate=1e-3, n_step=1)
    with DqnAgent(config, 3) as agent:
        fill_terminal_transitions(agent, 20, reward=2.0)
        batch = copy.deepcopy(agent.replay).sample(16)
        states = torch.from_numpy(batch.states)
        rows = torch.arange(16)
        before = agent.online(states)[rows, batch.actions].detach()
        for _ in range(100):
            agent.update()
        after = agent.online(states)[rows, batch.actions].detach()
        assert (after - 2.0).abs().mean() < 0.2 * (before - 2.0).abs().mean()
        assert agent.stats.updates == 100
        assert agent.stats.last_loss < 0.05


@pytest.mark.parametrize('double_dqn', [False, True])
def test_first_update_uses_the_documented_target(double_dqn):
    # fp32 like the reference below: the formula is under test, not bfloat16's rounding.
    config = small_config(double_dqn=double_dqn, loss='mse_half', n_step=2, gamma=0.9,
                          learning_starts=10**6, batch_size=32, numerics=BASELINE.name)
    with DqnAgent(config, 3) as agent:
        run(agent, ToyTask(5), 300)
        learner = agent._schedule.learner
        with torch.no_grad():
            for parameter in learner.target.parameters():  # target != online
                parameter.add_(0.01 * torch.randn_like(parameter))
        batch = copy.deepcopy(agent.replay).sample(32)
        online, target = copy.deepcopy(learner.net), copy.deepcopy(learner.target)
        states, next_states = torch.from_numpy(batch.states), torch.from_numpy(batch.next_states)
        with torch.no_grad():
            q = online(states)[torch.arange(32), batch.actions]
            if double_dqn:
                chosen = online(next_states).argmax(1)
            else:
                chosen = target(next_states).argmax(1)
            next_q = target(next_states)[torch.arange(32), chosen]
            expected = 0.5 * ((torch.from_numpy(batch.returns)
                               + torch.from_numpy(batch.discounts) * next_q - q) ** 2).mean()
        agent.update()
        assert agent.stats.last_loss == pytest.approx(float(expected), rel=1e-4)


def test_prioritized_update_weights_the_loss_and_reports_td_errors_as_priorities():
    config = small_config(loss='mse_half', n_step=1, learning_starts=10**6, batch_size=32,
                          prioritized_replay_alpha=0.5, prioritized_replay_beta0=0.4,
                          numerics=BASELINE.name)
    with DqnAgent(config, 3) as agent:
        run(agent, ToyTask(5), 300)
        # unequal priorities, so that the importance-sampling weights differ
        held = np.arange(len(agent.replay) - 1)
        rows = copy.deepcopy(agent.replay).sample(1)
        rows.streams, rows.starts = np.zeros_like(held), held
        agent.replay.update_priorities(rows, np.random.default_rng(0).exponential(size=len(held)))
        batch = copy.deepcopy(agent.replay).sample(32, beta=0.4)  # beta0: no update yet
        assert batch.weights.min() < 0.9
        learner = agent._schedule.learner
        online, target = copy.deepcopy(learner.net), copy.deepcopy(learner.target)
        with torch.no_grad():
            q = online(torch.from_numpy(batch.states))[torch.arange(32), batch.actions]
            next_states = torch.from_numpy(batch.next_states)
            next_q = target(next_states)[torch.arange(32), online(next_states).argmax(1)]
            td = torch.from_numpy(batch.returns) + torch.from_numpy(batch.discounts) * next_q - q
            expected = (torch.from_numpy(batch.weights) * 0.5 * td ** 2).mean()
        agent.update()
        assert agent.stats.last_loss == pytest.approx(float(expected), rel=1e-4)
        priorities = agent.replay.state_dict()['priorities'].numpy()
        np.testing.assert_allclose(priorities[batch.starts], (td.abs().numpy() + 1e-3) ** 0.5,
                                   rtol=1e-4)


def test_the_learner_process_reports_priorities_into_the_shared_memory():
    config = small_config(learner='process', learning_starts=50, prioritized_replay_alpha=0.6)
    with DqnAgent(config, 3) as agent:
        run(agent, ToyTask(4), 300)
        agent.get_state()  # drains the learner
        priorities = agent.replay.state_dict()['priorities'].numpy()
        stored = priorities[priorities > 0]
        # new transitions enter at the largest priority; updated ones hold their TD error's
        assert agent.stats.updates > 50 and len(np.unique(stored)) > 50


# A subnormal float32 (about 1e-39) and the float32 bit fields, handled as integers: float
# arithmetic may flush subnormals (that is what is under test).
SUBNORMAL_BITS = 0x000AE398
EXPONENT_BITS = 0x7F800000
MANTISSA_BITS = 0x007FFFFF


def subnormal_count(tensors) -> int:
    """Count the float32 values with a zero exponent and a non-zero mantissa."""
    bits = [tensor.view(torch.int32) for tensor in tensors]
    return sum(int((((value & EXPONENT_BITS) == 0) & ((value & MANTISSA_BITS) != 0)).sum())
               for value in bits)


def test_updates_leave_no_subnormal_moment_estimates():
    # The moments of weights that get no gradient decay through the subnormal range, where x86
    # arithmetic is many times slower. In a thread of its own: the flush is per thread.
    counts = {}

    def train_with_subnormal_moments() -> None:
        config = small_config(learning_starts=10**6, n_step=1)
        with DqnAgent(config, 3) as agent:
            fill_terminal_transitions(agent, 20, reward=1.0)
            agent.update()
            moments = [value for state in agent._schedule.learner.optimizer.state.values()
                       for name, value in state.items() if name.startswith('exp_avg')]
            for moment in moments:
                moment.view(torch.int32).fill_(SUBNORMAL_BITS)
            counts['before'] = subnormal_count(moments)
            agent.update()
            counts['no gradient'] = sum(int((parameter.grad == 0).sum())
                                        for parameter in agent._schedule.learner.net.parameters())
            counts['after'] = subnormal_count(moments)

    thread = threading.Thread(target=train_with_subnormal_moments)
    thread.start()
    thread.join()
    assert counts['before'] > 0 and counts['no gradient'] > 0
    assert counts['after'] == 0


def test_target_network_copied_every_n_updates():
    config = small_config(learning_starts=10**6, target_update_interval=3, n_step=1)
    with DqnAgent(config, 3) as agent:
        fill_terminal_transitions(agent, 20, reward=1.0)
        learner = agent._schedule.learner
        initial = copy.deepcopy(learner.target.state_dict())
        for count in range(1, 7):
            agent.update()
            same = all(torch.equal(learner.target.state_dict()[name], initial[name])
                       for name in initial)
            assert same == (count < 3)
            if count % 3 == 0:
                for name, tensor in learner.net.state_dict().items():
                    assert torch.equal(learner.target.state_dict()[name], tensor)


def test_mirror_augmentation_flips_frames_and_swaps_left_and_right():
    config = small_config(mirror_augmentation=True, learning_starts=10**6, n_step=1,
                          batch_size=64)
    assert mirror_map_of('paper') == [2, 1, 0]
    with DqnAgent(config, 3) as agent:
        run(agent, ToyTask(2), 300)
        learner = agent._schedule.learner
        batch = copy.deepcopy(agent.replay).sample(64)
        rng_state = learner.mirror_rng.bit_generator.state
        flips = np.random.default_rng()
        flips.bit_generator.state = rng_state
        flipped = flips.random(64) < 0.5
        states, actions, _, next_states, _ = learner._tensors(copy.deepcopy(batch))
        assert 0 < flipped.sum() < 64
        for row in range(64):
            mirror = flipped[row]
            want = batch.states[row, ..., ::-1] if mirror else batch.states[row]
            assert np.array_equal(states[row].numpy(), want)
            want_next = batch.next_states[row, ..., ::-1] if mirror else batch.next_states[row]
            assert np.array_equal(next_states[row].numpy(), want_next)
            assert int(actions[row]) == ([2, 1, 0][batch.actions[row]] if mirror
                                         else batch.actions[row])


def test_get_state_set_state_resumes_with_the_same_actions():
    config = small_config(seed=11)
    with DqnAgent(config, 3) as first:
        task = ToyTask(9)
        run(first, task, 400)
        state = copy.deepcopy(first.get_state(include_replay=True))
        task_copy = copy.deepcopy(task)
        continued = run(first, task, 300)
    with DqnAgent(small_config(seed=999), 3) as second:
        second.set_state(state)
        assert second.steps == state['steps'] and second.stats.updates == state['updates']
        resumed = run(second, task_copy, 300)
    assert continued == resumed


@pytest.mark.parametrize('learner', ['thread', 'process'])
def test_overlapped_learner_keeps_the_replay_ratio_and_publishes_weights(learner):
    config = small_config(learner=learner, learning_starts=50)
    with DqnAgent(config, 3) as agent:
        assert agent.learner_mode == learner
        before = copy.deepcopy(agent.online.state_dict())
        run(agent, ToyTask(4), 450)
        state = agent.get_state()  # drains the learner
        expected_updates = len(range(52, agent.steps + 1, 4))
        assert state['updates'] == expected_updates
        changed = any(not torch.equal(before[name], tensor)
                      for name, tensor in agent.online.state_dict().items())
        assert changed
        for name, tensor in agent.online.state_dict().items():
            assert torch.equal(tensor, state['online'][name])


def test_step_without_an_episode_is_refused():
    with DqnAgent(small_config(), 3) as agent:
        with pytest.raises(RuntimeError, match='begin_episode'):
            agent.step(np.zeros((84, 84), np.uint8), 0.0, False, False)


def test_learner_process_checkpoint_round_trip_and_restore():
    config = small_config(learner='process', learning_starts=50)
    with DqnAgent(config, 3) as agent:
        run(agent, ToyTask(4), 300)
        state = agent.get_state()
        run(agent, ToyTask(5), 200)  # the saved tensors must not follow later updates
        assert agent.stats.updates > state['updates']
    with DqnAgent(small_config(learner='process', seed=7), 3) as restored:
        restored.set_state(state)
        assert restored.stats.updates == state['updates']
        again = restored.get_state()
        for part in ('online', 'target'):
            for name, tensor in state[part].items():
                assert torch.equal(again[part][name], tensor)
        for name, tensor in state['online'].items():  # the acting network got them too
            assert torch.equal(restored.online.state_dict()[name], tensor)


@pytest.mark.parametrize('checkpointed', [False, True])
def test_a_dead_learner_process_is_a_clear_error_and_what_acting_holds_still_resumes(
        checkpointed):
    config = small_config(learner='process', learning_starts=50)
    with DqnAgent(config, 3) as agent:
        task = ToyTask(4)
        run(agent, task, 200)
        checkpoint = copy.deepcopy(agent.get_state()) if checkpointed else None
        run(agent, task, 100)
        agent._schedule.process.kill()  # as the kernel's OOM killer would
        agent._schedule.process.join()
        with pytest.raises(LearnerError, match=r'learner process ended unexpectedly \(killed '
                                               r'by SIGKILL\)'):
            run(agent, task, 300)
        state = copy.deepcopy(agent.get_state(include_replay=True))
        assert state['learner_lost'] == agent.learner_lost
        acting = copy.deepcopy(agent.online.state_dict())
        steps, updates = agent.steps, agent.stats.updates
    assert state['steps'] == steps and state['updates'] == updates > 0
    for name, tensor in acting.items():
        assert torch.equal(state['online'][name], tensor)
    if checkpointed:
        assert f'saved as of update {checkpoint["updates"]}' in state['learner_lost']
        for name, tensor in checkpoint['target'].items():
            assert torch.equal(state['target'][name], tensor)
        assert state['optimizer']['state'].keys() == checkpoint['optimizer']['state'].keys()
    else:
        assert 'optimizer state and target network are lost' in state['learner_lost']
        assert not state['optimizer']['state']
    with DqnAgent(small_config(seed=7), 3) as resumed:
        resumed.set_state(state)
        run(resumed, ToyTask(5), 100)
        assert resumed.get_state()['updates'] > updates
        assert resumed.learner_lost is None


def test_the_learner_process_ignores_the_signals_the_trainer_handles():
    with DqnAgent(small_config(learner='process', learning_starts=50), 3) as agent:
        for signum in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
            # At once, while it still starts up, and again once it runs.
            os.kill(agent._schedule.process.pid, signum)
        run(agent, ToyTask(4), 100)
        for signum in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
            os.kill(agent._schedule.process.pid, signum)
        run(agent, ToyTask(4), 100)
        assert agent.get_state()['updates'] > 0 and agent.learner_lost is None


def test_without_enough_shared_memory_the_learner_runs_in_a_thread(monkeypatch):
    monkeypatch.setattr('dqn_agent.learner_placement.shared_memory_free', lambda: 1 << 20)
    with pytest.warns(UserWarning, match='shared memory'):
        agent = DqnAgent(small_config(learner='process'), 3)
    with agent:
        assert agent.learner_mode == 'thread'
        run(agent, ToyTask(4), 200)
        assert agent.stats.updates > 0


def learner_and_own_cpus(agent: DqnAgent) -> tuple[set[frozenset], set[frozenset]]:
    """Return the distinct CPU sets of the learner process's threads and of this process's."""
    return thread_cpu_sets(agent._schedule.process.pid), thread_cpu_sets()


@pytest.mark.skipif(process_cpus() is None or len(process_cpus()) < 2, reason='needs 2 CPUs')
def test_learner_process_runs_alone_on_the_last_cpu_until_the_agent_closes():
    available = frozenset(process_cpus())
    with DqnAgent(small_config(learner='process'), 3) as agent:
        agent.get_state()  # answered by the learner process, which placed itself first
        assert learner_and_own_cpus(agent) == ({frozenset({max(available)})},
                                               {available - {max(available)}})
    assert frozenset(process_cpus()) == available
    with DqnAgent(small_config(learner='process', cpu_affinity='none'), 3) as agent:
        agent.get_state()
        assert learner_and_own_cpus(agent) == ({available}, {available})


def test_device_auto_takes_cuda_only_where_this_torch_has_it():
    assert resolve_device('cpu') == 'cpu'
    if torch.cuda.is_available():
        assert resolve_device('auto') == 'cuda'
    else:  # this machine's torch is CPU-only: auto is the CPU, cuda is refused in one line
        assert resolve_device('auto') == 'cpu'
        with pytest.raises(ConfigError, match='sees no CUDA device'):
            resolve_device('cuda')


def test_robots_act_together_with_one_forward_pass_each_on_its_own_stack():
    config = DqnConfig(robots=2, learner='sync', replay_capacity=200, learning_starts=10**6,
                       epsilon_start=0.0, epsilon_end=0.0)
    with DqnAgent(config, 3) as agent:
        batches = []
        agent.online.features[0].register_forward_hook(
            lambda module, inputs, output: batches.append(len(inputs[0])))
        rng = np.random.default_rng(5)
        frames = [rng.integers(0, 256, (84, 84), dtype=np.uint8) for _ in range(4)]
        stacks = [agent.observe(frames[robot], stream=robot) for robot in (0, 1)]
        actions = agent.choose([0, 1], stacks)
        assert batches == [2]
        stacks = [agent.observe(frames[2 + robot], (0.0, False, False), robot)
                  for robot in (0, 1)]
        # Each robot's stack holds its own frames only: its first one repeated, then the new.
        for robot, stack in enumerate(stacks):
            assert all(np.array_equal(layer, frames[robot]) for layer in stack[:-1])
            assert np.array_equal(stack[-1], frames[2 + robot])
        assert agent.choose([0, 1], stacks) == [int(agent.q_values(stack).argmax())
                                                for stack in stacks]
        assert len(actions) == 2 and agent.steps == 2 and agent.replay.transitions == 2
