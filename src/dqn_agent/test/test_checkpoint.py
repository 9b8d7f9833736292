"""Checkpoints: atomic round trip; corrupt, truncated, foreign and incompatible files refused."""

import math
import os

from dqn_agent.checkpoint import (check_compatible, CheckpointError, FORMAT_VERSION,
                                  load_checkpoint, MAX_ANGULAR_Z, MAX_LINEAR_X,
                                  remove_stale_temporaries, save_checkpoint)
from dqn_agent.network import QNetwork
import pytest
import torch


def payload(in_channels: int = 1, n_actions: int = 3) -> dict:
    """Return a minimal valid checkpoint body around a real network."""
    network = QNetwork(in_channels, n_actions)
    return {
        'config': {'seed': 1},
        'actions': [['L0.5', 0.0, 0.5], ['F0.2', 0.2, 0.0], ['R0.5', 0.0, -0.5]][:n_actions],
        'network': {'in_channels': in_channels, 'n_actions': n_actions, 'size': 84},
        'agent': {'online': network.state_dict(), 'steps': 42},
    }


def test_round_trip_is_atomic_and_leaves_no_temporary_file(tmp_path):
    path = tmp_path / 'run' / 'last.pt'
    original = payload()
    save_checkpoint(path, original)
    save_checkpoint(path, {**original, 'agent': {**original['agent'], 'steps': 43}})
    assert sorted(os.listdir(path.parent)) == ['last.pt']
    loaded = load_checkpoint(path)
    assert loaded['format_version'] == FORMAT_VERSION
    assert loaded['agent']['steps'] == 43
    for name, tensor in original['agent']['online'].items():
        assert torch.equal(loaded['agent']['online'][name], tensor)


def test_failed_save_keeps_the_previous_file(tmp_path):
    path = tmp_path / 'last.pt'
    save_checkpoint(path, payload())
    with pytest.raises(Exception):
        save_checkpoint(path, {**payload(), 'agent': {'online': lambda: None}})
    assert load_checkpoint(path)['agent']['steps'] == 42
    assert os.listdir(tmp_path) == ['last.pt']


def test_missing_file(tmp_path):
    with pytest.raises(CheckpointError, match='does not exist'):
        load_checkpoint(tmp_path / 'nope.pt')


def test_truncated_file(tmp_path):
    path = tmp_path / 'last.pt'
    save_checkpoint(path, payload())
    data = path.read_bytes()
    path.write_bytes(data[:len(data) // 2])
    with pytest.raises(CheckpointError, match='truncated, corrupt'):
        load_checkpoint(path)


def test_corrupt_file(tmp_path):
    path = tmp_path / 'last.pt'
    path.write_bytes(os.urandom(5000))
    with pytest.raises(CheckpointError, match='cannot be read'):
        load_checkpoint(path)


class NotAllowed:
    """A class that weights_only unpickling must refuse."""


def test_pickled_objects_are_refused_by_weights_only(tmp_path):
    path = tmp_path / 'evil.pt'
    torch.save({'format': 'dqn_agent.checkpoint', 'thing': NotAllowed()}, path)
    with pytest.raises(CheckpointError, match='cannot be read'):
        load_checkpoint(path)


def test_foreign_and_wrong_version_files(tmp_path):
    foreign = tmp_path / 'foreign.pt'
    torch.save({'weights': torch.zeros(3)}, foreign)
    with pytest.raises(CheckpointError, match='not a dqn_agent checkpoint'):
        load_checkpoint(foreign)
    old = tmp_path / 'old.pt'
    torch.save({**payload(), 'format': 'dqn_agent.checkpoint', 'format_version': 0}, old)
    with pytest.raises(CheckpointError, match='format version 0'):
        load_checkpoint(old)
    partial = tmp_path / 'partial.pt'
    save_checkpoint(partial, {'config': {}, 'actions': []})
    with pytest.raises(CheckpointError, match="lacks its 'network'"):
        load_checkpoint(partial)


def test_weights_of_another_network_are_refused(tmp_path):
    path = tmp_path / 'last.pt'
    mixed = payload(in_channels=1)
    mixed['agent']['online'] = QNetwork(4, 3).state_dict()
    save_checkpoint(path, mixed)
    with pytest.raises(CheckpointError, match='another network'):
        load_checkpoint(path)


def test_incompatible_action_set_or_frame_stack(tmp_path):
    path = tmp_path / 'last.pt'
    save_checkpoint(path, payload())
    loaded = load_checkpoint(path)
    check_compatible(loaded, path, ['L0.5', 'F0.2', 'R0.5'], 1)
    with pytest.raises(CheckpointError, match='trained with actions'):
        check_compatible(loaded, path, ['L0.5', 'F0.2', 'R0.5', 'FL', 'FR'], 1)
    with pytest.raises(CheckpointError, match='frame_stack 1, not 4'):
        check_compatible(loaded, path, ['L0.5', 'F0.2', 'R0.5'], 4)


@pytest.mark.parametrize('change, message', [
    ({'online': [1, 2, 3]}, 'holds no weights'),
    ({'online': {'conv1.weight': 'text'}}, 'holds no weights'),
    ({'actions': 3}, 'no action list'),
    ({'actions': [['L0.5', 0.0, 0.5], ['F0.2', 0.2], ['R0.5', 0.0, -0.5]]}, 'not \\[name'),
    ({'actions': [['L0.5', 0.0, 0.5], ['F0.2', 'fast', 0.0], ['R0.5', 0.0, -0.5]]}, 'not \\[name'),
    ({'actions': [['L0.5', 0.0, 0.5], ['F0.2', math.nan, 0.0], ['R0.5', 0.0, -0.5]]},
     "'F0.2' drives at nan m/s"),
    ({'actions': [['L0.5', 0.0, 1e308], ['F0.2', 0.2, 0.0], ['R0.5', 0.0, -0.5]]},
     'at most 2 m/s and 10 rad/s'),
    ({'network': {'in_channels': 1, 'n_actions': 3, 'size': 10**6}}, 'size 1000000'),
    ({'network': {'in_channels': 1, 'n_actions': 3, 'size': 'big'}}, 'no usable network'),
    ({'network': [1, 3, 84]}, 'no usable network'),
    ({'agent': 'nothing'}, 'no usable network description or agent'),
])
def test_crafted_but_loadable_checkpoints_are_a_clear_error(tmp_path, change, message):
    crafted = payload()
    for key, value in change.items():
        if key == 'online':
            crafted['agent'] = {**crafted['agent'], 'online': value}
        else:
            crafted[key] = value
    path = tmp_path / 'crafted.pt'
    save_checkpoint(path, crafted)
    with pytest.raises(CheckpointError, match=message):
        load_checkpoint(path)


def test_action_limits_are_the_largest_a_simulator_accepts():
    from fwmr_sim.simulation import SimConfig
    from line_follow_contract.settings import parameter_table

    table = parameter_table(SimConfig)
    assert table['max_linear_speed'].bounds[1] == MAX_LINEAR_X
    assert table['max_angular_speed'].bounds[1] == MAX_ANGULAR_Z


def test_stale_temporary_files_are_removed(tmp_path):
    path = tmp_path / 'last.pt'
    save_checkpoint(path, payload())
    stale = [tmp_path / '.last.pt.k2j3h4.tmp', tmp_path / '.last.pt.x.tmp']
    for leftover in stale:
        leftover.write_bytes(b'')  # what a SIGKILL during a save leaves
    (tmp_path / '.best.pt.a.tmp').write_bytes(b'')
    assert sorted(remove_stale_temporaries(path)) == sorted(stale)
    assert sorted(os.listdir(tmp_path)) == ['.best.pt.a.tmp', 'last.pt']
