"""Print a topic's type."""

import argparse

from ros2cli_compat.api.graph import find_topic_types
from ros2cli_compat.api.node import add_node_arguments, DirectNode


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the arguments of ``ros2 topic type``."""
    add_node_arguments(parser)
    parser.add_argument(
        'topic_name', help="Name of the ROS topic to get type (e.g. '/chatter')")


def main(args: argparse.Namespace) -> int:
    """Print each type of the topic; exit status 1, printing nothing, when it is not there."""
    direct = DirectNode(args)
    types = find_topic_types(direct.node, args.topic_name, direct.discovery_deadline)
    if not types:
        return 1
    print(*types, sep='\n')
    return 0
