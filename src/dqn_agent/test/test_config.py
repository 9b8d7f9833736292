"""DqnConfig: ROS parameter mapping, presets, validation (train.yaml: test_train_node)."""

from dqn_agent.config import ConfigError, DqnConfig, preset, PRESETS, saved_config
from fwmr_sim.track_specs import resolve_track
from line_follow_contract.settings import parameter_names, parameter_table, Settings
import pytest


def test_ros_parameters_round_trip_with_the_same_names():
    config = preset('paper', seed=5)
    values = config.values()
    assert list(values) == parameter_names(DqnConfig)
    assert DqnConfig.from_values(values) == config
    # ROS gives ints for float parameters written without a point, tuples for arrays
    coerced = DqnConfig.from_values({'gamma': 1, 'train_tracks': ('seed:4',)})
    assert coerced.gamma == 1.0 and isinstance(coerced.gamma, float)
    assert coerced.train_tracks == ['seed:4']


def test_a_config_is_frozen_typed_settings():
    # How Settings validate and stay frozen is line_follow_contract's test_settings.
    assert issubclass(DqnConfig, Settings) and DqnConfig.__dataclass_params__.frozen


def test_every_parameter_is_described_with_a_range_or_choices():
    defaults = DqnConfig()
    for name, spec in parameter_table(DqnConfig).items():
        assert len(spec.description) > 15, name
        if isinstance(spec.default, (int, float)) and not isinstance(spec.default, bool):
            assert spec.bounds[0] <= getattr(defaults, name) <= spec.bounds[1], name
    assert '(one of: mse_half, huber)' in parameter_table(DqnConfig)['loss'].full_description


def test_the_config_saved_by_an_earlier_version_gets_the_defaults_of_later_parameters():
    values = DqnConfig(seed=3).values()
    del values['state_size']
    values['bf16_autocast'] = True  # retired
    assert saved_config(values) == DqnConfig(seed=3)


def test_presets():
    paper = preset('paper')
    assert (paper.reward, paper.loss, paper.double_dqn, paper.n_step) == (
        'paper', 'mse_half', False, 1)
    assert (paper.random_start, paper.mirror_augmentation, paper.train_tracks) == (
        False, False, ['default'])
    assert DqnConfig().domain_randomization and not paper.domain_randomization
    assert DqnConfig().reward == 'progress' and DqnConfig().lost_line_patience == 0
    assert preset('default') == DqnConfig()
    assert preset('default', n_step=5).n_step == 5
    assert set(PRESETS) == {'paper', 'default', 'joins'}
    joins = preset('joins')
    assert (joins.state_marks, joins.reward_error, joins.lost_line_patience) == (
        True, 'moment', 60)
    assert (joins.demonstration_share, joins.join_start_share) == (0.25, 0.5)
    assert joins.prioritized_replay_alpha == 0.6 and DqnConfig().prioritized_replay_alpha == 0
    # the default's held-out tracks plus two acute joins, driven with the suite's patience
    assert joins.eval_tracks[:3] == DqnConfig().eval_tracks
    extra = joins.eval_tracks[3:]
    assert extra and all(resolve_track(spec).join_s is not None for spec in extra)
    assert not set(joins.eval_tracks) & set(joins.train_tracks)
    assert joins.eval_lost_patience == 60 and DqnConfig().eval_lost_patience == 10
    # everything the preset does not name is the default's
    named = set(PRESETS['joins'])
    assert {name: value for name, value in joins.values().items() if name not in named} == {
        name: value for name, value in DqnConfig().values().items() if name not in named}
    with pytest.raises(ConfigError, match='demonstration_share needs action_set paper'):
        preset('joins', action_set='wide')
    with pytest.raises(ConfigError, match='unknown preset'):
        preset('best')


@pytest.mark.parametrize('values, message', [
    ({'gamma': 1.5}, 'outside'),
    ({'loss': 'l1'}, 'not one of'),
    ({'batch_size': 2.5}, 'wrong type'),
    ({'double_dqn': 1}, 'wrong type'),
    ({'learning_rate': float('nan')}, 'not a finite number'),
    ({'train_tracks': []}, 'at least one'),
    ({'replay': 3}, 'unknown DqnConfig parameter'),
])
def test_bad_values_are_refused_clearly(values, message):
    with pytest.raises(ConfigError, match=message):
        DqnConfig.from_values(values)
