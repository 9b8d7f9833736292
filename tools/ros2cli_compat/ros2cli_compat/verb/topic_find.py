"""Output a list of available topics of a given type."""

import argparse

from ros2cli_compat.api.graph import get_topic_names_and_types
from ros2cli_compat.api.node import add_node_arguments, DirectNode


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the arguments of ``ros2 topic find``."""
    add_node_arguments(parser)
    parser.add_argument(
        'topic_type',
        help="Name of the ROS topic type to filter for (e.g. 'std_msgs/msg/String')")
    parser.add_argument(
        '-c', '--count-topics', action='store_true',
        help='Only display the number of topics discovered')
    parser.add_argument(
        '--include-hidden-topics', action='store_true', help='Consider hidden topics as well')


def main(args: argparse.Namespace) -> None:
    """Print the topics (sorted) that carry the type, or their number with ``-c``."""
    direct = DirectNode(args)
    topics = [name for name, types in
              get_topic_names_and_types(direct.node, args.include_hidden_topics)
              if args.topic_type in types]
    if args.count_topics:
        print(len(topics))
    else:
        for name in topics:
            print(name)
