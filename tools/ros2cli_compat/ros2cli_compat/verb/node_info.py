"""Output information about a node."""

import argparse
import sys
from typing import Optional

from ros2cli_compat.api.graph import (get_absolute_node_name, get_node_endpoints,
                                      get_node_names, wait_for_node)
from ros2cli_compat.api.node import add_node_arguments, DirectNode
from ros2cli_compat.api.options import add_switches


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the arguments of ``ros2 node info``."""
    add_node_arguments(parser)
    parser.add_argument('node_name', help='Fully qualified node name to request information with')
    add_switches(
        parser, ('--include-hidden', 'Display hidden topics, services, and actions as well'))


def _print_section(title: str, names_and_types: list) -> None:
    print(f'  {title}:')
    # An empty section is one empty line, as in ros2node's output.
    print(*[f"    {name}: {', '.join(types)}" for name, types in names_and_types], sep='\n')


def main(args: argparse.Namespace) -> Optional[str]:
    """Print the node's subscribers, publishers, service servers/clients and action ones."""
    direct = DirectNode(args)
    node = direct.node
    full_name = get_absolute_node_name(args.node_name)
    remote = wait_for_node(node, full_name, True, direct.discovery_deadline)
    if remote is None:
        return f"Unable to find node '{args.node_name}'"
    count = [entry.full_name for entry in get_node_names(node, True)].count(full_name)
    if count > 1:
        print(f'There are {count} nodes in the graph with the exact name "{full_name}". '
              'You are seeing information about only one of them.', file=sys.stderr)
    endpoints = get_node_endpoints(node, remote, args.include_hidden)
    print(full_name)
    _print_section('Subscribers', endpoints.subscribers)
    _print_section('Publishers', endpoints.publishers)
    _print_section('Service Servers', endpoints.service_servers)
    _print_section('Service Clients', endpoints.service_clients)
    _print_section('Action Servers', endpoints.action_servers)
    _print_section('Action Clients', endpoints.action_clients)
    return None
