"""train's command line: the children it starts, options that do not go together."""

from pathlib import Path

from dqn_agent.config import DqnConfig
from dqn_agent.train_node import _parse_arguments, graph_children
import pytest


def test_the_graph_has_the_monitor_unless_told_not_to(tmp_path: Path):
    names = [child.name for child in graph_children(DqnConfig(), tmp_path)]
    assert names == ['fwmr_sim', 'line_camera', 'line_error_monitor']
    bare = graph_children(DqnConfig(), tmp_path, with_monitor=False)
    assert [child.name for child in bare] == ['fwmr_sim', 'line_camera']
    (monitor,) = [child for child in graph_children(DqnConfig(), tmp_path, record=True)
                  if child.name == 'line_error_monitor']
    assert monitor.parameters['record_path'] == str(tmp_path / 'recording.mcap')


def test_recording_without_the_monitor_is_refused(capsys):
    assert _parse_arguments(['--no-monitor']).no_monitor
    with pytest.raises(SystemExit) as raised:
        _parse_arguments(['--record', '--no-monitor'])
    assert raised.value.code == 2
    assert '--record is a monitor option' in capsys.readouterr().err
