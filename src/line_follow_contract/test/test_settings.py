"""Typed settings without ROS: validation on construction, the table, help text and YAML."""

from dataclasses import dataclass, FrozenInstanceError, replace
import math

from line_follow_contract.settings import (load_parameter_file, parameter_defaults,
                                           parameter_file_text, parameter_help, parameter_names,
                                           parameter_table, parameter_text, ParameterError,
                                           setting, Settings)
import pytest
import rclpy


@dataclass(frozen=True)
class Example(Settings):
    """Settings of every kind a ROS parameter has."""

    rate: float = setting(50.0, 'a rate (Hz)', 1.0, 100.0)
    count: int = setting(3, 'a count', 0, 10)
    mode: str = setting('fast', 'a mode', choices=('fast', 'slow'))
    enabled: bool = setting(True, 'a switch')
    names: list[str] = setting(['a', 'b'], 'some names')

    def check(self) -> None:
        """Refuse a slow mode with a high rate (a rule across two fields)."""
        if self.mode == 'slow' and self.rate > 10.0:
            raise ParameterError(f'mode slow needs rate <= 10, got {self.rate}')


@dataclass(frozen=True)
class Other(Settings):
    """A second class, as a node with its own settings and a config has."""

    period: float = setting(0.5, 'a period (s)', 0.01, 60.0)


def test_values_from_ros_are_converted_to_the_field_types():
    settings = Example(rate=20, names=('x',))
    assert settings.rate == 20.0 and isinstance(settings.rate, float)
    assert settings.names == ['x']


@pytest.mark.parametrize('values, message', [
    ({'rate': 0.5}, r'rate=0.5 is outside \[1.0, 100.0\]'),
    ({'rate': math.nan}, 'rate=nan is not a finite number'),
    ({'rate': math.inf}, 'rate=inf is not a finite number'),
    ({'rate': True}, 'rate=True has the wrong type'),
    ({'count': 2.0}, 'count=2.0 has the wrong type'),
    ({'count': 11}, 'count=11 is outside'),
    ({'mode': 'medium'}, 'mode=.medium. is not one of fast, slow'),
    ({'enabled': 1}, 'enabled=1 has the wrong type'),
    ({'names': 'a'}, "names='a' has the wrong type"),
    ({'names': ['a', 2]}, r'names\[1\]=2 has the wrong type'),
    ({'mode': 'slow'}, 'mode slow needs rate <= 10'),
])
def test_bad_values_are_refused_on_construction_naming_the_field(values, message):
    with pytest.raises(ParameterError, match=message):
        Example(**values)


def test_instances_are_frozen_and_changed_copies_are_checked_again():
    settings = Example()
    with pytest.raises(FrozenInstanceError):
        settings.rate = 2.0
    assert replace(settings, rate=2.0).rate == 2.0
    with pytest.raises(ParameterError, match='rate'):
        replace(settings, rate=200.0)


def test_from_values_keeps_the_base_and_refuses_unknown_names():
    base = Example(count=7)
    assert Example.from_values({'rate': 5.0}, base=base) == Example(rate=5.0, count=7)
    assert Example.from_values({}) == Example()
    with pytest.raises(ParameterError, match='unknown Example parameter.s.: speed'):
        Example.from_values({'speed': 1.0})


def test_a_list_default_is_not_shared_between_instances():
    first, second = Example(), Example()
    first.names.append('c')
    assert second.names == ['a', 'b']


def test_the_table_of_classes_and_instances_in_field_order():
    table = parameter_table(Example(count=5), Other)
    assert list(table) == [*parameter_names(Example), 'period']
    assert table['count'].default == 5 and table['period'].default == 0.5
    assert table['rate'].bounds == (1.0, 100.0) and table['enabled'].bounds is None
    assert table['mode'].full_description == 'a mode (one of: fast, slow)'
    assert table['rate'].full_description == 'a rate (Hz)'
    assert parameter_defaults(table)['names'] == ['a', 'b']
    with pytest.raises(ValueError, match='rate is declared twice'):
        parameter_table(Example, Example)


def test_help_lists_each_parameter_with_default_range_and_description():
    lines = parameter_help(parameter_table(Example)).splitlines()
    assert lines[0] == 'parameters (default; description):'
    assert '  rate = 50.0 [1.0, 100.0]: a rate (Hz)' in lines
    assert "  mode = 'fast': a mode (one of: fast, slow)" in lines


ROUND_TRIPS = [True, 0.5, 3, '', 'seed:1', '12', 'true', "it's", ['a', 'b'],
               ['seed:1', 'reversed:acute:2'], [1, 2], [0.5, 1.5], [True, False]]


def test_parameter_text_is_what_ros_args_read_back():
    assert [parameter_text(value) for value in (True, 0.5, 3, '', 'seed:1', '12', ['a'])] == [
        'true', '0.5', '3', "''", 'seed:1', "'12'", "['a']"]
    arguments = ['--ros-args']
    for index, value in enumerate(ROUND_TRIPS):
        arguments += ['-p', f'value_{index}:={parameter_text(value)}']
    context = rclpy.Context()
    rclpy.init(args=arguments, context=context)
    try:
        node = rclpy.create_node('round_trip', context=context,
                                 automatically_declare_parameters_from_overrides=True)
        read_back = [node.get_parameter(f'value_{index}').value
                     for index in range(len(ROUND_TRIPS))]
        node.destroy_node()
    finally:
        rclpy.shutdown(context=context)
    assert [list(value) if isinstance(value, (list, tuple)) or hasattr(value, 'tolist')
            else value for value in read_back] == ROUND_TRIPS


def test_a_written_parameter_file_loads_back_to_the_same_values(tmp_path):
    values = Example(rate=20.0).values()
    path = tmp_path / 'example.yaml'
    path.write_text(parameter_file_text('example', values))
    loaded = load_parameter_file(path, 'example')
    assert loaded == values
    assert Example.from_values(loaded) == Example(rate=20.0)
