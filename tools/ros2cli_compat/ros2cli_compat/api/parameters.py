"""
A node's parameters through its parameter services (the ros2param API).

Every call goes to the remote node's own services (``<node>/list_parameters``,
``get_parameters``, ``set_parameters``, ``describe_parameters``), so a ``set`` passes through
the node's declared ranges, read-only flags and parameter callbacks, and the node's answer is
what the command shows.
"""

import argparse
import time
from typing import Any, Dict, List, Optional, Tuple

from ros2cli_compat.api.graph import get_absolute_node_name, wait_for_node
from ros2cli_compat.api.node import add_node_arguments, DirectNode
import yaml

SERVICE_WAIT_S = 5.0
# ros2param's words for each rcl_interfaces/msg/ParameterType.
TYPE_NAMES = {
    0: 'not set', 1: 'boolean', 2: 'integer', 3: 'double', 4: 'string', 5: 'byte array',
    6: 'boolean array', 7: 'integer array', 8: 'double array', 9: 'string array'}
# ``param get``'s label and the ParameterValue field it prints, per ParameterType.
VALUE_LABELS = {
    1: ('Boolean value is:', 'bool_value'), 2: ('Integer value is:', 'integer_value'),
    3: ('Double value is:', 'double_value'), 4: ('String value is:', 'string_value'),
    5: ('Byte values are:', 'byte_array_value'), 6: ('Boolean values are:', 'bool_array_value'),
    7: ('Integer values are:', 'integer_array_value'),
    8: ('Double values are:', 'double_array_value'),
    9: ('String values are:', 'string_array_value')}


def add_target_node_arguments(parser: argparse.ArgumentParser, timeout: bool = True) -> None:
    """Add the node options and the ``node_name`` argument every ``param`` verb takes."""
    add_node_arguments(parser)
    parser.add_argument('node_name', help='Name of the ROS node')
    parser.add_argument(
        '--include-hidden-nodes', action='store_true', help='Consider hidden nodes as well')
    if timeout:
        parser.add_argument(
            '--timeout', metavar='N', type=int, default=1,
            help='Wait for N seconds until node becomes available (default 1 sec)')


def target_node(args: argparse.Namespace) -> Tuple[Any, str]:
    """
    Discover the graph and find the node ``args.node_name`` in it.

    Returns the command's node and the target's full name.

    :raises RuntimeError: ``Node not found`` when discovery does not find it within
        ``--timeout`` (or the discovery wait, whichever is longer).
    """
    started = time.monotonic()
    # Only the target matters: no need to wait for the rest of the graph to settle.
    direct = DirectNode(args, wait_for_other_nodes=False)
    full_name = get_absolute_node_name(args.node_name)
    deadline = max(direct.discovery_deadline, started + getattr(args, 'timeout', 0))
    if wait_for_node(direct.node, full_name, args.include_hidden_nodes, deadline) is None:
        raise RuntimeError('Node not found')
    return direct.node, full_name


def call_parameter_service(node: Any, node_name: str, service_class: Any, service: str,
                           request: Any) -> Any:
    """
    Call ``<node_name>/<service>`` (an rcl_interfaces parameter service) and return the response.

    :raises RuntimeError: ``Wait for service timed out`` when the service does not show up
        within 5 s, or the exception the call ended with.
    """
    import rclpy

    client = node.create_client(service_class, f'{node_name}/{service}')
    try:
        if not client.wait_for_service(timeout_sec=SERVICE_WAIT_S):
            raise RuntimeError('Wait for service timed out')
        future = client.call_async(request)
        rclpy.spin_until_future_complete(node, future)
        if future.result() is None:
            raise RuntimeError(
                f"Exception while calling service of node '{node_name}': {future.exception()}")
        return future.result()
    finally:
        node.destroy_client(client)


def list_parameter_names(node: Any, node_name: str, prefixes: Optional[List[str]] = None
                         ) -> List[str]:
    """Return the names of a node's parameters, sorted (only those under ``prefixes``)."""
    from rcl_interfaces.srv import ListParameters

    request = ListParameters.Request(prefixes=list(prefixes or []))
    response = call_parameter_service(
        node, node_name, ListParameters, 'list_parameters', request)
    return sorted(response.result.names)


def get_parameter_values(node: Any, node_name: str, names: List[str]) -> List[Any]:
    """Return the ``ParameterValue`` of each named parameter (type NOT_SET when undeclared)."""
    from rcl_interfaces.srv import GetParameters

    response = call_parameter_service(
        node, node_name, GetParameters, 'get_parameters', GetParameters.Request(names=names))
    return list(response.values)


def describe_parameters(node: Any, node_name: str, names: List[str]) -> List[Any]:
    """Return the ``ParameterDescriptor`` of each named parameter."""
    from rcl_interfaces.srv import DescribeParameters

    response = call_parameter_service(
        node, node_name, DescribeParameters, 'describe_parameters',
        DescribeParameters.Request(names=names))
    return list(response.descriptors)


def set_parameters(node: Any, node_name: str, parameters: List[Any]) -> List[Any]:
    """Ask the node to set ``parameters`` (rcl_interfaces Parameter messages); its results."""
    from rcl_interfaces.srv import SetParameters

    response = call_parameter_service(
        node, node_name, SetParameters, 'set_parameters',
        SetParameters.Request(parameters=parameters))
    return list(response.results)


def parameter_from_string(name: str, text: str) -> Any:
    """Return the Parameter message of ``name`` set to ``text`` read as YAML (as ros2param)."""
    from rcl_interfaces.msg import Parameter
    from rclpy.parameter import get_parameter_value

    return Parameter(name=name, value=get_parameter_value(string_value=text))


def result_line(result: Any, success: str, failure: str) -> tuple:
    """Return ``(text, succeeded)`` of a SetParametersResult: the words and the node's reason."""
    text = success if result.successful else failure
    if result.reason:
        text += ': ' + result.reason
    return text, result.successful


def parameters_as_dict(names: List[str], values: List[Any]) -> Dict[str, Any]:
    """
    Nest parameter values as ``param dump`` writes them: ``a.b`` becomes ``{a: {b: ...}}``.

    Values are plain Python (``None`` for a parameter that is not set).
    """
    from rclpy.parameter import parameter_value_to_python

    tree: Dict[str, Any] = {}
    for name, value in zip(names, values):
        *groups, leaf = name.split('.')
        branch = tree
        for group in groups:
            branch = branch.setdefault(group, {})
        branch[leaf] = parameter_value_to_python(value)
    return tree


def dump_yaml(full_node_name: str, parameters: Dict[str, Any]) -> str:
    """Return a parameter file holding ``parameters`` for one node (``--params-file`` format)."""
    return yaml.dump({full_node_name: {'ros__parameters': parameters}}, default_flow_style=False)


def _flatten(prefix: str, values: Dict[str, Any]) -> Dict[str, Any]:
    flat = {}
    for key, value in values.items():
        name = f'{prefix}.{key}' if prefix else str(key)
        if isinstance(value, dict):
            flat.update(_flatten(name, value))
        else:
            flat[name] = value
    return flat


def parameters_from_file(path: str, full_node_name: str, use_wildcard: bool) -> List[Any]:
    """
    Read the parameters a parameter file holds for one node, as Parameter messages.

    The node's section may be keyed by its full name or without the leading slash; with
    ``use_wildcard`` the ``/**`` section is read too (the node's own values win).

    :raises RuntimeError: when the file cannot be read, is not a parameter file or holds
        nothing for the node.
    """
    from rclpy.parameter import Parameter

    try:
        with open(path) as stream:
            content = yaml.safe_load(stream)
    except (OSError, yaml.YAMLError) as error:
        raise RuntimeError(f"Cannot read parameter file '{path}': {error}") from None
    if not isinstance(content, dict):
        raise RuntimeError(f"'{path}' is not a parameter file")
    keys = [key for key in ('/**',) if use_wildcard and key in content]
    keys += [key for key in (full_node_name, full_node_name.lstrip('/')) if key in content]
    if not keys:
        raise RuntimeError(f'Param file does not contain parameters for {full_node_name}, '
                           f'only for nodes: {list(content)}')
    values: Dict[str, Any] = {}
    for key in keys:
        section = content[key]
        if not isinstance(section, dict) or 'ros__parameters' not in section:
            raise RuntimeError(f'Invalid structure of parameter file for node {key}: expected '
                               'the format ros2 param dump writes')
        values.update(_flatten('', section['ros__parameters'] or {}))
    try:
        return [Parameter(name, value=value).to_parameter_msg()
                for name, value in values.items()]
    except TypeError as error:
        raise RuntimeError(f"'{path}': {error}") from None
