"""Output a list of available topics."""

import argparse

from ros2cli_compat.api.graph import (add_list_arguments, get_topic_names_and_types,
                                      print_names_and_types)
from ros2cli_compat.api.node import DirectNode


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the arguments of ``ros2 topic list``."""
    add_list_arguments(parser, 'topic')
    parser.add_argument(
        '-v', '--verbose', action='store_true',
        help='List full details about each topic')


def _print_endpoints(heading: str, topics: list, count_endpoints, noun: str) -> None:
    print(heading)
    for name, types in topics:
        count = count_endpoints(name)
        if count:
            print(f" * {name} [{', '.join(types)}] {count} {noun}{'s' if count > 1 else ''}")
    print()


def main(args: argparse.Namespace) -> None:
    """Print the topics of the graph (sorted), with their types when asked."""
    direct = DirectNode(args)
    node = direct.node
    topics = get_topic_names_and_types(node, args.include_hidden_topics)
    if args.count_topics:
        print(len(topics))
    elif args.verbose:
        _print_endpoints('Published topics:', topics, node.count_publishers, 'publisher')
        _print_endpoints(
            'Subscribed topics:', topics, node.count_subscribers, 'subscriber')
    else:
        print_names_and_types(topics, args.show_types)
