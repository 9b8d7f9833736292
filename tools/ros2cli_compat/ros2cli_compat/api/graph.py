"""Look-ups in the ROS graph: topics, their types, nodes and services (ros2topic/ros2node API)."""

import argparse
from dataclasses import dataclass
import math
import time
from typing import Any, List, Optional, Tuple

from ros2cli_compat.api.interfaces import get_message
from ros2cli_compat.api.node import add_node_arguments, POLL_PERIOD_S


def is_hidden_name(name: str) -> bool:
    """Tell whether a topic, service or node name has a hidden part (one starting with ``_``)."""
    return any(part.startswith('_') for part in name.split('/'))


def get_topic_names_and_types(node: Any, include_hidden_topics: bool = False
                              ) -> List[Tuple[str, List[str]]]:
    """Return ``(name, [types])`` of every topic in the graph, sorted by name."""
    return sorted(
        (name, types) for name, types in node.get_topic_names_and_types()
        if include_hidden_topics or not is_hidden_name(name))


def get_service_names_and_types(node: Any, include_hidden_services: bool = False
                                ) -> List[Tuple[str, List[str]]]:
    """Return ``(name, [types])`` of every service in the graph, sorted by name."""
    return sorted(
        (name, types) for name, types in node.get_service_names_and_types()
        if include_hidden_services or not is_hidden_name(name))


def add_list_arguments(parser: argparse.ArgumentParser, noun: str) -> None:
    """Add the arguments that ``ros2 topic list`` and ``ros2 service list`` share (``noun``)."""
    add_node_arguments(parser)
    parser.add_argument(
        '-t', '--show-types', action='store_true',
        help=f'Additionally show the {noun} type')
    parser.add_argument(
        '-c', f'--count-{noun}s', action='store_true',
        help=f'Only display the number of {noun}s discovered')
    parser.add_argument(
        f'--include-hidden-{noun}s', action='store_true',
        help=f'Consider hidden {noun}s as well')


def print_names_and_types(names_and_types: List[Tuple[str, List[str]]], show_types: bool
                          ) -> None:
    """Print one name a line, followed by its types in brackets when ``show_types``."""
    for name, types in names_and_types:
        print(f"{name} [{', '.join(types)}]" if show_types else name)


@dataclass(frozen=True)
class NodeName:
    """A node of the graph: its name, namespace and fully qualified name."""

    name: str
    namespace: str
    full_name: str


def get_node_names(node: Any, include_hidden_nodes: bool = False) -> List[NodeName]:
    """Return every node of the graph (duplicates kept), sorted by full name."""
    names = []
    for name, namespace in node.get_node_names_and_namespaces():
        full_name = namespace.rstrip('/') + '/' + name
        if include_hidden_nodes or not name.startswith('_'):
            names.append(NodeName(name, namespace, full_name))
    return sorted(names, key=lambda entry: entry.full_name)


def expand_topic_name(node: Any, topic_name: str) -> str:
    """
    Return the fully qualified form of a topic name, relative to the node's namespace.

    :raises RuntimeError: with rclpy's explanation when the name is invalid.
    """
    from rclpy.exceptions import InvalidTopicNameException
    from rclpy.expand_topic_name import expand_topic_name as rclpy_expand_topic_name
    from rclpy.validate_full_topic_name import validate_full_topic_name

    try:
        expanded = rclpy_expand_topic_name(topic_name, node.get_name(), node.get_namespace())
        validate_full_topic_name(expanded)
    except (InvalidTopicNameException, ValueError) as error:
        raise RuntimeError(str(error)) from None
    return expanded


def find_topic_types(node: Any, topic_name: str, deadline: float = 0.0
                     ) -> Optional[List[str]]:
    """
    Return the types of a topic, waiting for discovery to find it until ``deadline``.

    :param deadline: a ``time.monotonic()`` value; the default looks once, without waiting.
    :returns: the topic's types, or None when it is not in the graph (by then).
    """
    import rclpy

    expanded = expand_topic_name(node, topic_name)
    while True:
        types = dict(get_topic_names_and_types(node, include_hidden_topics=True)).get(expanded)
        if types or time.monotonic() >= deadline or not rclpy.ok():
            return types
        time.sleep(POLL_PERIOD_S)


def get_msg_class(node: Any, topic_name: str, discovery_deadline: float,
                  blocking: bool = False) -> Optional[Any]:
    """
    Return the message class of a topic found in the graph, as ros2topic's ``get_msg_class``.

    When the topic is still not there at ``discovery_deadline`` (``time.monotonic()``) this
    prints ``WARNING: topic [...] does not appear to be published yet``; then it waits for the
    topic when ``blocking``, else returns None.

    :raises RuntimeError: when the topic carries more than one type.
    """
    types = find_topic_types(node, topic_name, discovery_deadline)
    if types is None:
        print(f'WARNING: topic [{topic_name}] does not appear to be published yet', flush=True)
        if blocking:
            types = find_topic_types(node, topic_name, math.inf)
    if types is None:
        return None
    if len(types) > 1:
        raise RuntimeError(f"Cannot echo topic '{topic_name}', as it contains more than one "
                           f"type: [{', '.join(types)}]")
    return get_message(types[0])


def wait_for_topic(direct: Any, topic_name: str) -> Tuple[str, Optional[Any]]:
    """
    Return a topic's expanded name and its message class, waiting until it is published.

    As ``get_msg_class`` with ``blocking``, on the node of ``direct`` (a ``DirectNode``):
    the message class is None only when the wait ended with Ctrl-C.
    """
    expanded = expand_topic_name(direct.node, topic_name)
    return expanded, get_msg_class(direct.node, topic_name, direct.discovery_deadline,
                                   blocking=True)


def get_absolute_node_name(node_name: Optional[str]) -> Optional[str]:
    """Return a node name with its leading slash (``fwmr_sim`` -> ``/fwmr_sim``)."""
    if not node_name:
        return None
    return node_name if node_name.startswith('/') else '/' + node_name


def wait_for_node(node: Any, full_name: str, include_hidden_nodes: bool, deadline: float
                  ) -> Optional[NodeName]:
    """
    Return the graph's node of this full name, waiting for discovery to find it until ``deadline``.

    :param deadline: a ``time.monotonic()`` value.
    :returns: the node, or None when it is not in the graph (by then).
    """
    import rclpy

    while True:
        found = [entry for entry in get_node_names(node, include_hidden_nodes)
                 if entry.full_name == full_name]
        if found or time.monotonic() >= deadline or not rclpy.ok():
            return found[0] if found else None
        time.sleep(POLL_PERIOD_S)


@dataclass(frozen=True)
class NodeEndpoints:
    """What one node offers and uses, each a sorted list of ``(name, [types])``."""

    subscribers: list
    publishers: list
    service_servers: list
    service_clients: list
    action_servers: list
    action_clients: list


def get_node_endpoints(node: Any, remote: NodeName, include_hidden: bool = False
                       ) -> NodeEndpoints:
    """Return the topics, services and actions of the node ``remote`` (ros2node's info)."""
    from rclpy.action.graph import (get_action_client_names_and_types_by_node,
                                    get_action_server_names_and_types_by_node)

    def visible(names_and_types: list) -> list:
        return sorted((name, types) for name, types in names_and_types
                      if include_hidden or not is_hidden_name(name))

    where = (remote.name, remote.namespace)
    return NodeEndpoints(
        subscribers=visible(node.get_subscriber_names_and_types_by_node(*where)),
        publishers=visible(node.get_publisher_names_and_types_by_node(*where)),
        service_servers=visible(node.get_service_names_and_types_by_node(*where)),
        service_clients=visible(node.get_client_names_and_types_by_node(*where)),
        action_servers=visible(get_action_server_names_and_types_by_node(node, *where)),
        action_clients=visible(get_action_client_names_and_types_by_node(node, *where)))
