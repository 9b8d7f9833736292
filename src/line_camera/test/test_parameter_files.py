"""The installed config/<executable>.yaml files hold exactly the defaults the nodes declare."""

from pathlib import Path

from ament_index_python.packages import get_package_share_directory
from line_camera import line_camera_node, vns_follower_node
from line_follow_contract.parameters import own_parameter_names
from line_follow_contract.settings import (load_parameter_file, parameter_defaults,
                                           parameter_file_text)
import pytest

NODES = [('line_camera', line_camera_node.LineCameraNode, line_camera_node.PARAMETERS),
         ('vns_follower', vns_follower_node.VnsFollowerNode, vns_follower_node.PARAMETERS)]


@pytest.mark.parametrize('name, node_class, table', NODES)
def test_yaml_equals_declared_defaults(context, name, node_class, table):
    path = Path(get_package_share_directory('line_camera')) / 'config' / f'{name}.yaml'
    from_file = load_parameter_file(path, name)
    defaults = parameter_defaults(table)
    # On a failure the message is the file's parameters as they should be.
    assert from_file == defaults, parameter_file_text(name, defaults)
    node = node_class(context=context)
    try:
        declared = {key: node.get_parameter(key).value for key in own_parameter_names(node)}
        assert declared == from_file
        for key, value in from_file.items():
            descriptor = node.describe_parameter(key)
            assert descriptor.description, key
            if isinstance(value, (int, float)) and not isinstance(value, bool):
                ranges = descriptor.floating_point_range or descriptor.integer_range
                assert ranges and ranges[0].from_value <= value <= ranges[0].to_value, key
    finally:
        node.destroy_node()
