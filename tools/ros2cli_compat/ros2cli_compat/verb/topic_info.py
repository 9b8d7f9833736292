"""Print information about a topic."""

import argparse
from typing import Optional

from ros2cli_compat.api.graph import expand_topic_name, find_topic_types
from ros2cli_compat.api.node import add_node_arguments, DirectNode
from ros2cli_compat.api.options import add_topic_name_argument


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the arguments of ``ros2 topic info``."""
    add_node_arguments(parser)
    add_topic_name_argument(parser, 'get info')
    parser.add_argument(
        '--verbose', '-v', action='store_true',
        help='Prints detailed information like the node name, node namespace, topic type, '
             'topic type hash, GUID and QoS Profile of the publishers and subscribers to '
             'this topic')


def main(args: argparse.Namespace) -> Optional[str]:
    """Print the type and the publisher and subscription counts (and endpoints with -v)."""
    direct = DirectNode(args)
    node = direct.node
    topic_name = expand_topic_name(node, args.topic_name)
    types = find_topic_types(node, topic_name, direct.discovery_deadline)
    if types is None:
        return f"Unknown topic '{args.topic_name}'"
    line_end = '\n\n' if args.verbose else '\n'
    print(f'Type: {types[0] if len(types) == 1 else types}', end=line_end)
    sections = (
        ('Publisher count', node.count_publishers, node.get_publishers_info_by_topic),
        ('Subscription count', node.count_subscribers,
         node.get_subscriptions_info_by_topic))
    for title, count, endpoints in sections:
        print(f'{title}: {count(topic_name)}', end=line_end)
        if args.verbose:
            for endpoint in endpoints(topic_name):
                print(endpoint, end=line_end)
