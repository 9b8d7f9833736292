"""Numerics: chosen from timings (never from a flag), cached per machine, same math."""

import json

from dqn_agent import numerics as numerics_module
from dqn_agent.agent import DqnAgent
from dqn_agent.calibration import choose_acting_numerics, choose_update_numerics
from dqn_agent.config import ConfigError, DqnConfig
from dqn_agent.network import QNetwork, space_to_depth
from dqn_agent.numerics import (ALL_NAMES, BASELINE, cache_path, candidates, choose,
                                describe_cpu, Numerics, SWITCH_MARGIN)
from dqn_agent.training import NUMERICS_FILE, TrainingSession
import numpy as np
import pytest
import torch

CPU = torch.device('cpu')
BF16 = Numerics('bf16', 'channels_last', 'direct')
CHANNELS_LAST = Numerics('fp32', 'channels_last', 'direct')


@pytest.fixture(autouse=True)
def private_cache(tmp_path, monkeypatch):
    """Give every test a cache of its own, so that nothing measured elsewhere decides."""
    monkeypatch.setenv('XDG_CACHE_HOME', str(tmp_path / 'cache'))


def stub_timer(milliseconds: dict[Numerics, float]):
    """Return a measure that reports fixed times per candidate and counts its calls."""
    calls = []

    def measure(numerics: Numerics) -> float:
        calls.append(numerics)
        return milliseconds.get(numerics, 50.0) / 1000.0
    measure.calls = calls
    return measure


def test_bf16_that_times_slower_gives_fp32_whatever_the_cpu_flag_says():
    slow_bf16 = {option: 96.0 for option in candidates(CPU) if option.dtype == 'bf16'}
    measure = stub_timer({BASELINE: 43.0, **slow_bf16})
    choice, timings = choose(candidates(CPU), measure)
    assert choice.dtype == 'fp32'
    assert timings[BF16.name] == pytest.approx(96.0)
    # Far slower after one round: bf16 is not timed again.
    assert measure.calls.count(BF16) == 1


def test_bf16_that_times_faster_is_chosen():
    measure = stub_timer({BASELINE: 43.0, BF16: 13.0})
    choice, timings = choose(candidates(CPU), measure)
    assert choice == BF16
    assert timings[BASELINE.name] == pytest.approx(43.0)


def test_a_candidate_within_the_margin_of_the_baseline_leaves_the_baseline():
    close = 50.0 * (1.0 - SWITCH_MARGIN / 2)
    choice, _ = choose(candidates(CPU), stub_timer({BASELINE: 50.0, CHANNELS_LAST: close}))
    assert choice == BASELINE
    choice, _ = choose(candidates(CPU), stub_timer({BASELINE: 50.0, CHANNELS_LAST: 30.0}))
    assert choice == CHANNELS_LAST


def test_the_median_of_interleaved_rounds_counts_not_one_lucky_trial():
    trials = {BASELINE: iter([40.0, 40.0, 40.0]), CHANNELS_LAST: iter([10.0, 60.0, 60.0])}
    choice, timings = choose([BASELINE, CHANNELS_LAST],
                             lambda option: next(trials[option]) / 1000.0, rounds=3)
    assert choice == BASELINE
    assert timings[CHANNELS_LAST.name] == pytest.approx(60.0)


def test_a_measured_choice_is_cached_for_this_machine_and_reused():
    config = DqnConfig(batch_size=8)
    measure = stub_timer({BASELINE: 43.0, CHANNELS_LAST: 20.0})
    first = choose_update_numerics('auto', config, 3, CPU, measure)
    assert (first.numerics, first.source) == (CHANNELS_LAST, 'measured')
    calls = len(measure.calls)
    again = choose_update_numerics('auto', config, 3, CPU, measure)
    assert again.numerics == CHANNELS_LAST and again.source.startswith('cached')
    assert len(measure.calls) == calls
    entry, = json.loads(cache_path().read_text())['entries'].values()
    assert entry['key']['torch'] == torch.__version__ and entry['key']['batch_size'] == '8'
    # Another workload shape is measured anew; 'measure' always measures.
    choose_update_numerics('auto', DqnConfig(batch_size=16), 3, CPU, measure)
    choose_update_numerics('measure', config, 3, CPU, measure)
    assert len(measure.calls) > 2 * calls


def test_a_corrupt_cache_is_measured_again_and_rewritten():
    cache_path().parent.mkdir(parents=True)
    cache_path().write_text('{"version": 1, "entries": {"x": [')
    choice = choose_acting_numerics('auto', 1, 3, CPU, stub_timer({CHANNELS_LAST: 1.0}))
    assert choice.source == 'measured'
    assert json.loads(cache_path().read_text())['version'] == 1


def test_a_forced_setting_is_used_without_timing():
    measure = stub_timer({})
    choice = choose_update_numerics(BF16.name, DqnConfig(), 3, CPU, measure)
    assert (choice.numerics, choice.source) == (BF16, 'forced')
    assert measure.calls == []


def test_the_numerics_parameter_accepts_auto_measure_and_each_candidate_only():
    for name in ('auto', 'measure') + ALL_NAMES:
        assert DqnConfig(numerics=name).numerics == name
    with pytest.raises(ConfigError, match='numerics'):
        DqnConfig(numerics='fp16/contiguous/direct')


def test_real_timings_cover_every_candidate_and_the_run_directory_records_them(tmp_path):
    config = DqnConfig(batch_size=4, replay_capacity=200, learner='thread', numerics='measure')
    session = TrainingSession(config, tmp_path / 'run', tensorboard=False)
    try:
        record = json.loads((tmp_path / 'run' / NUMERICS_FILE).read_text())
    finally:
        session.close()
    assert set(record) == {'update', 'acting'}
    for role in record.values():
        assert role['source'] == 'measured'
        assert set(role['timings_ms']) == {option.name for option in candidates(CPU)}
        assert all(ms > 0.0 for ms in role['timings_ms'].values())
        fastest = min(role['timings_ms'].values())
        assert role['timings_ms'][role['numerics']] <= max(
            fastest / (1.0 - SWITCH_MARGIN), role['timings_ms'][BASELINE.name])
    assert session.agent.online.numerics.name == record['acting']['numerics']


def test_space_to_depth_is_the_same_convolution():
    pixels = torch.arange(2 * 3 * 8 * 8, dtype=torch.float32).reshape(2, 3, 8, 8)
    blocks = space_to_depth(pixels, 4)
    assert blocks.shape == (2, 48, 2, 2)
    assert blocks[1, 16 * 2 + 4 * 1 + 3, 1, 0] == pixels[1, 2, 4 + 1, 0 + 3]


@pytest.mark.parametrize('size', [84, 86])
def test_every_fp32_numerics_gives_the_same_q_values_and_gradients(size):
    torch.manual_seed(0)
    reference = QNetwork(2, 3, size)
    states = torch.randint(0, 256, (5, 2, size, size), dtype=torch.uint8)
    expected = reference(states)
    expected.sum().backward()
    for option in candidates(CPU):
        network = QNetwork(2, 3, size)
        network.load_state_dict(reference.state_dict())
        network.set_numerics(option)
        with option.autocast(CPU):
            q_values = network(states).float()
        q_values.sum().backward()
        # bf16 keeps 8 significant bits: agreement to a few per cent of the Q-value spread.
        tolerance = 1e-5 if option.dtype == 'fp32' else 0.05 * float(expected.detach().abs().max())
        assert torch.allclose(q_values, expected, atol=tolerance), option
        weight_grad = network.features[0].weight.grad
        assert weight_grad.shape == reference.features[0].weight.shape
        if option.dtype == 'fp32':
            assert torch.allclose(weight_grad, reference.features[0].weight.grad, atol=1e-4)


def test_the_same_seed_learns_the_same_q_values_in_every_fp32_numerics():
    rng = np.random.default_rng(3)
    frames = rng.integers(0, 256, (400, 84, 84), dtype=np.uint8)
    probe = torch.from_numpy(frames[:16, None])
    q_values = {}
    for option in candidates(CPU):
        if option.dtype != 'fp32':
            continue
        config = DqnConfig(replay_capacity=1_000, learning_starts=50, batch_size=8,
                           learner='sync', mirror_augmentation=False, epsilon_end=1.0,
                           numerics=option.name)
        with DqnAgent(config, 3) as agent:
            action = agent.begin_episode(frames[0])
            for index, frame in enumerate(frames[1:], 1):
                action = agent.step(frame, float(action == 1), False, index % 100 == 0)
                if action is None:
                    action = agent.begin_episode(frame)
            assert agent.stats.updates > 50
            with torch.no_grad():
                q_values[option] = agent.online(probe)
    reference = q_values[BASELINE]
    for option, values in q_values.items():
        assert torch.allclose(values, reference, rtol=1e-3, atol=1e-4), option


def test_the_cpu_description_names_family_and_model_where_the_brand_is_all_the_name_says(
        monkeypatch):
    # Zen 1, 3 and 5 virtual machines all call themselves "AMD EPYC".
    monkeypatch.setattr(numerics_module, '_cpuinfo', lambda: {
        'model name': 'AMD EPYC', 'cpu family': '23', 'model': '1', 'flags': 'fpu fma avx2'})
    assert describe_cpu().startswith('AMD EPYC (family 23 model 1), ')
    assert 'flags: avx2;' in describe_cpu()
    monkeypatch.setattr(numerics_module, '_cpuinfo', lambda: {'model name': 'Neoverse'})
    assert describe_cpu().startswith('Neoverse, ')
