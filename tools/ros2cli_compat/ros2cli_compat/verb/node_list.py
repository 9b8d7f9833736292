"""Output a list of available nodes."""

import argparse
import sys

from ros2cli_compat.api.graph import get_node_names
from ros2cli_compat.api.node import add_node_arguments, DirectNode


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the arguments of ``ros2 node list``."""
    add_node_arguments(parser)
    parser.add_argument(
        '-a', '--all', action='store_true',
        help='Display all nodes even hidden ones')
    parser.add_argument(
        '-c', '--count-nodes', action='store_true',
        help='Only display the number of nodes discovered')


def main(args: argparse.Namespace) -> None:
    """Print the fully qualified name of every node, sorted."""
    direct = DirectNode(args)
    node = direct.node
    full_names = [entry.full_name for entry in get_node_names(node, args.all)]
    if args.count_nodes:
        print(len(full_names))
    elif full_names:
        print(*full_names, sep='\n')
    if len(set(full_names)) < len(full_names):
        print('WARNING: Be aware that there are nodes in the graph that share an exact name, '
              'which can have unintended side effects.', file=sys.stderr)
