"""DqnConfig: YAML file equals the defaults, ROS parameter mapping, presets, validation."""

from dataclasses import fields
from pathlib import Path

from dqn_agent.config import (ConfigError, describe, DqnConfig, parameter_names, preset,
                              PRESETS)
import pytest
import yaml

CONFIG_DIR = Path(__file__).resolve().parent.parent / 'config'


def test_train_yaml_equals_the_dataclass_defaults():
    document = yaml.safe_load((CONFIG_DIR / 'train.yaml').read_text())
    assert list(document) == ['dqn_agent']
    assert document['dqn_agent']['ros__parameters'] == DqnConfig().to_ros_parameters()


def test_ros_parameters_round_trip_with_the_same_names():
    config = preset('paper', seed=5)
    values = config.to_ros_parameters()
    assert list(values) == parameter_names() == [spec.name for spec in fields(DqnConfig)]
    assert DqnConfig.from_ros_parameters(values) == config
    # ROS gives ints for float parameters written without a point, tuples for arrays
    coerced = DqnConfig.from_ros_parameters({'gamma': 1, 'train_tracks': ('seed:4',)})
    assert coerced.gamma == 1.0 and isinstance(coerced.gamma, float)
    assert coerced.train_tracks == ['seed:4']


def test_every_parameter_is_described_with_a_range_or_choices():
    for spec in fields(DqnConfig):
        description, bounds = describe(spec.name)
        assert len(description) > 15, spec.name
        if spec.type in (int, float):
            assert bounds is not None and bounds[0] <= getattr(DqnConfig(), spec.name) \
                <= bounds[1], spec.name
    assert '[mse_half|huber]' in describe('loss')[0]
    with pytest.raises(KeyError):
        describe('nope')


def test_presets():
    paper = preset('paper')
    assert (paper.reward, paper.loss, paper.double_dqn, paper.n_step) == (
        'paper', 'mse_half', False, 1)
    assert (paper.random_start, paper.mirror_augmentation, paper.train_tracks) == (
        False, False, ['default'])
    assert preset('default') == DqnConfig()
    assert preset('default', n_step=5).n_step == 5
    assert set(PRESETS) == {'paper', 'default'}
    with pytest.raises(ConfigError, match='unknown preset'):
        preset('best')


@pytest.mark.parametrize('values, message', [
    ({'gamma': 1.5}, 'outside'),
    ({'loss': 'l1'}, 'not one of'),
    ({'batch_size': 2.5}, 'wrong type'),
    ({'double_dqn': 1}, 'wrong type'),
    ({'learning_rate': float('nan')}, 'wrong type'),
    ({'train_tracks': []}, 'at least one'),
    ({'replay': 3}, 'unknown DQN parameter'),
])
def test_bad_values_are_refused_clearly(values, message):
    with pytest.raises(ConfigError, match=message):
        DqnConfig.from_ros_parameters(values)
