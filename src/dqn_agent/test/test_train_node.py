"""train's command line and parameter file, the children it starts, how it words a run's end."""

import io
from pathlib import Path
import signal
from types import SimpleNamespace

from dqn_agent.config import DqnConfig, preset
from dqn_agent.progress_bar import ProgressBar
from dqn_agent.train_cli import _failure, _parse_arguments, _signal_stop, ERROR_LOG, main
from dqn_agent.train_graph import graph_children
from dqn_agent.train_node import PARAMETERS
from fwmr_sim.simulation import domain_randomization, SimConfig
from line_follow_contract.settings import (load_parameter_file, parameter_defaults,
                                           parameter_file_text)
import pytest

CONFIG_DIR = Path(__file__).resolve().parent.parent / 'config'


def test_the_graph_has_the_monitor_unless_told_not_to(tmp_path: Path):
    names = [child.name for child in graph_children(DqnConfig(), tmp_path)]
    assert names == ['fwmr_sim', 'line_camera', 'line_error_monitor']
    bare = graph_children(DqnConfig(), tmp_path, with_monitor=False)
    assert [child.name for child in bare] == ['fwmr_sim', 'line_camera']
    (monitor,) = [child for child in graph_children(DqnConfig(), tmp_path, record=True)
                  if child.name == 'line_error_monitor']
    assert monitor.parameters['record_path'] == str(tmp_path / 'recording.mcap')


def test_the_camera_makes_states_of_the_configs_size(tmp_path: Path):
    (camera,) = [child for child in graph_children(DqnConfig(state_size=64), tmp_path)
                 if child.name == 'line_camera']
    assert camera.parameters['state_size'] == 64


def test_the_simulator_randomizes_the_world_only_when_training_asks(tmp_path: Path):
    def simulator(config):
        (child,) = [child for child in graph_children(config, tmp_path)
                    if child.name == 'fwmr_sim']
        return child.parameters

    randomized = {name: value for name, value in simulator(DqnConfig()).items()
                  if name.startswith('randomize_')}
    assert randomized == domain_randomization('fast') and len(randomized) == 5
    assert SimConfig(**randomized).randomizes_floor
    for plain in (preset('default', domain_randomization=False), preset('paper')):
        assert not any(name.startswith('randomize_') for name in simulator(plain))


def test_recording_without_the_monitor_is_refused(capsys):
    assert _parse_arguments(['--no-monitor']).no_monitor
    with pytest.raises(SystemExit) as raised:
        _parse_arguments(['--record', '--no-monitor'])
    assert raised.value.code == 2
    assert '--record is a monitor option' in capsys.readouterr().err


def test_an_unexpected_error_is_one_line_and_its_traceback_goes_to_the_logs(tmp_path: Path):
    try:
        raise ValueError('replay frames must be uint8 (84, 84)\nand more')
    except ValueError as error:
        line = _failure(error, tmp_path / 'logs')
    log = tmp_path / 'logs' / ERROR_LOG
    assert line == ('stopped by an error: ValueError: replay frames must be uint8 (84, 84) '
                    f'(traceback in {log})')
    assert 'Traceback' in log.read_text() and 'and more' in log.read_text()


def test_sighup_ends_with_exit_code_129_the_other_signals_with_0():
    assert _signal_stop(signal.SIGHUP) == ('stopped by SIGHUP (the terminal or session '
                                           'closed)', 129)
    assert _signal_stop(signal.SIGTERM) == ('stopped by SIGTERM', 0)


def test_train_yaml_equals_the_declared_defaults_hyperparameters_and_node_settings():
    defaults = parameter_defaults(PARAMETERS)
    loaded = load_parameter_file(CONFIG_DIR / 'train.yaml', 'dqn_agent')
    # On a failure the message is the file's contents as they should be.
    assert loaded == defaults, parameter_file_text('dqn_agent', defaults)
    assert {'robots', 'batch_wait', 'stall_timeout', 'min_robots'} <= set(loaded)


def test_help_lists_every_hyperparameter_and_node_parameter(capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(['train', '--help'])
    assert exit_info.value.code == 0
    text = capsys.readouterr().out
    for name in PARAMETERS:
        assert f'\n  {name} = ' in text, name
    assert "\n  numerics = 'auto': " in text


def test_evaluation_notices_are_printed_without_a_progress_bar_too():
    stream = io.StringIO()
    session = SimpleNamespace(take_notices=lambda: ['eval @10,000: 3/3 lapped, RMSE 30.0 px'])
    ProgressBar(stream=stream, enabled=False).show(session)
    assert stream.getvalue() == 'eval @10,000: 3/3 lapped, RMSE 30.0 px\n'


def test_robots_get_an_actor_graph_each_in_its_namespace_with_its_own_clock(tmp_path: Path):
    config = DqnConfig(robots=2, train_tracks=['default', 'seed:1', 'seed:2'])
    children = graph_children(config, tmp_path)
    assert [child.label for child in children] == [
        f'/robot_{robot}/{name}' for robot in (0, 1)
        for name in ('fwmr_sim', 'line_camera', 'line_error_monitor')]
    simulators = [child for child in children if child.name == 'fwmr_sim']
    assert [child.parameters['track'] for child in simulators] == ['default', 'seed:1']
    command = simulators[1].command()
    assert command[command.index('__ns:=/robot_1') - 1] == '-r'
    assert '/clock:=/robot_1/clock' in command
    monitors = [child.parameters['csv_path'] for child in children
                if child.name == 'line_error_monitor']
    assert monitors == [str(tmp_path / 'monitor_robot_0.csv'),
                        str(tmp_path / 'monitor_robot_1.csv')]
    # One robot: the root graph, as before.
    assert all(child.namespace == '' and '__ns' not in ' '.join(child.command())
               for child in graph_children(DqnConfig(), tmp_path))
