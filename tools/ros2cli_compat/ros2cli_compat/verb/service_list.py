"""Output a list of available services."""

import argparse

from ros2cli_compat.api.graph import get_service_names_and_types
from ros2cli_compat.api.node import add_node_arguments, DirectNode


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the arguments of ``ros2 service list``."""
    add_node_arguments(parser)
    parser.add_argument(
        '-t', '--show-types', action='store_true',
        help='Additionally show the service type')
    parser.add_argument(
        '-c', '--count-services', action='store_true',
        help='Only display the number of services discovered')
    parser.add_argument(
        '--include-hidden-services', action='store_true',
        help='Consider hidden services as well')


def main(args: argparse.Namespace) -> None:
    """Print the services of the graph (sorted), with their types when asked."""
    direct = DirectNode(args)
    node = direct.node
    services = get_service_names_and_types(node, args.include_hidden_services)
    if args.count_services:
        print(len(services))
        return
    for name, types in services:
        print(f"{name} [{', '.join(types)}]" if args.show_types else name)
