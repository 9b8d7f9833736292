"""Output a list of available parameters."""

import argparse
import sys
from typing import Optional

from ros2cli_compat.api.graph import (get_absolute_node_name, get_node_names,
                                      get_service_names_and_types, wait_for_node)
from ros2cli_compat.api.node import add_node_arguments, DirectNode
from ros2cli_compat.api.parameters import describe_parameters, list_parameter_names, TYPE_NAMES


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the arguments of ``ros2 param list``."""
    add_node_arguments(parser)
    parser.add_argument('node_name', nargs='?', help='Name of the ROS node')
    parser.add_argument(
        '--include-hidden-nodes', action='store_true', help='Consider hidden nodes as well')
    parser.add_argument(
        '--param-prefixes', nargs='+', default=[],
        help='Only list parameters with the provided prefixes')
    parser.add_argument(
        '--param-type', action='store_true', help='Print parameter types with parameter names')


def main(args: argparse.Namespace) -> Optional[str]:
    """Print each node's parameter names (sorted), under the node's name unless one is named."""
    direct = DirectNode(args)
    node = direct.node
    if args.node_name:
        target = wait_for_node(node, get_absolute_node_name(args.node_name),
                               args.include_hidden_nodes, direct.discovery_deadline)
        if target is None:
            return 'Node not found'
        targets = [target]
    else:
        targets = get_node_names(node, args.include_hidden_nodes)
    services = dict(get_service_names_and_types(node, include_hidden_services=True))
    for target in targets:
        if f'{target.full_name}/list_parameters' not in services:
            continue
        try:
            names = list_parameter_names(node, target.full_name, args.param_prefixes)
            types = {}
            if args.param_type and names:
                types = {descriptor.name: TYPE_NAMES[descriptor.type]
                         for descriptor in describe_parameters(node, target.full_name, names)}
        except RuntimeError as error:
            print(error, file=sys.stderr)
            continue
        if not args.node_name:
            print(f'{target.full_name}:')
        for name in names:
            print(f'  {name} (type: {types[name]})' if args.param_type else f'  {name}')
    return None
