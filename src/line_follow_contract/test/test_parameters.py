"""Typed settings declared on a real rclpy node: descriptors, ranges, overrides, refusals."""

from dataclasses import dataclass

from line_follow_contract.parameters import declare, descriptor, own_parameter_names
from line_follow_contract.settings import parameter_table, ParameterError, setting, Settings
import pytest
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.exceptions import ParameterException
from rclpy.node import Node
from rclpy.parameter import Parameter


@dataclass(frozen=True)
class Example(Settings):
    """Settings of every kind a ROS parameter has."""

    rate: float = setting(50.0, 'a rate (Hz)', 1.0, 100.0)
    count: int = setting(3, 'a count', 0, 10)
    mode: str = setting('fast', 'a mode', choices=('fast', 'slow'))
    enabled: bool = setting(True, 'a switch', 0, 1)
    names: list[str] = setting(['a', 'b'], 'some names')


def make_node(context, overrides=()) -> Node:
    return Node('settings_test', context=context,
                parameter_overrides=[Parameter(name, value=value) for name, value in overrides])


def test_descriptors_carry_the_description_the_range_of_numbers_and_the_choices():
    table = parameter_table(Example)
    rate, count, mode, enabled = (descriptor(table[name])
                                  for name in ('rate', 'count', 'mode', 'enabled'))
    assert isinstance(rate, ParameterDescriptor) and rate.description == 'a rate (Hz)'
    assert (rate.floating_point_range[0].from_value, rate.floating_point_range[0].to_value) == (
        1.0, 100.0) and not rate.integer_range
    assert (count.integer_range[0].from_value, count.integer_range[0].to_value,
            count.integer_range[0].step) == (0, 10, 1)
    assert mode.description == 'a mode' and not mode.integer_range
    assert mode.additional_constraints == 'one of: fast, slow'
    assert rate.additional_constraints == ''
    assert not enabled.integer_range and not enabled.floating_point_range


def test_declare_returns_the_defaults_and_the_node_describes_each(context):
    node = make_node(context)
    try:
        settings = declare(node, Example)
        assert settings == Example()
        assert own_parameter_names(node) == set(parameter_table(Example))
        (described,) = node.describe_parameters(['rate'])
        assert described.description == 'a rate (Hz)'
        assert described.floating_point_range[0].to_value == 100.0
    finally:
        node.destroy_node()


def test_declare_takes_an_instance_as_defaults_and_overrides_win(context):
    node = make_node(context, [('count', 9)])
    try:
        settings = declare(node, Example, Example(count=4, mode='slow'))
        assert (settings.count, settings.mode) == (9, 'slow')
        assert node.get_parameter('mode').value == 'slow'
    finally:
        node.destroy_node()


def test_a_value_outside_the_range_is_refused_by_ros(context):
    node = make_node(context, [('rate', 500.0)])
    try:
        with pytest.raises(ParameterException, match='rate'):
            declare(node, Example)
    finally:
        node.destroy_node()


def test_a_value_ros_lets_through_but_the_settings_refuse_is_one_error(context):
    node = make_node(context, [('mode', 'medium')])
    try:
        with pytest.raises(ParameterError, match="mode='medium' is not one of fast, slow"):
            declare(node, Example)
    finally:
        node.destroy_node()
