"""Publish a message to a topic."""

import argparse
import time
from typing import Optional

from ros2cli_compat.api.graph import expand_topic_name
from ros2cli_compat.api.interfaces import get_message
from ros2cli_compat.api.node import add_node_arguments, DirectNode
from ros2cli_compat.api.options import non_negative_int, positive_float
from ros2cli_compat.api.qos import add_qos_arguments, qos_profile_from_args
from ros2cli_compat.api.set_message import fill_message_from_yaml

MATCH_SETTLE_S = 0.3


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the arguments of ``ros2 topic pub``."""
    add_node_arguments(parser)
    parser.add_argument('topic_name', help="Name of the ROS topic to publish to (e.g. '/chatter')")
    parser.add_argument(
        'message_type', help="Type of the ROS message (e.g. 'std_msgs/msg/String')")
    parser.add_argument(
        'values', nargs='?', default='{}',
        help='Values to fill the message with in YAML format (e.g. "data: Hello World"), '
             'otherwise the message will be published with default values')
    parser.add_argument(
        '-r', '--rate', metavar='N', type=positive_float, default=1.0,
        help='Publishing rate in Hz (default: 1)')
    parser.add_argument(
        '-p', '--print', metavar='N', type=int, default=1,
        help='Only print every N-th published message (negative values disable printing; '
             'default: 1)')
    parser.add_argument(
        '-1', '--once', action='store_true', help='Publish one message and exit')
    parser.add_argument(
        '-t', '--times', type=non_negative_int, default=0,
        help='Publish this number of times and then exit')
    parser.add_argument(
        '-w', '--wait-matching-subscriptions', type=non_negative_int, default=None,
        help='Wait until finding the specified number of matching subscriptions. Defaults to 1 '
             'when using "-1"/"--once"/"--times", otherwise defaults to 0.')
    parser.add_argument(
        '--keep-alive', metavar='N', type=positive_float, default=0.1,
        help='Keep publishing node alive for N seconds after the last msg (default: 0.1)')
    parser.add_argument(
        '-n', '--node-name', help='Name of the created publishing node')
    add_qos_arguments(parser, 'publish', 'default')


def main(args: argparse.Namespace) -> Optional[str]:
    """Publish the message at the given rate, a number of times or until Ctrl-C."""
    import rclpy

    message = get_message(args.message_type)()
    fill_message_from_yaml(message, args.values)
    times = 1 if args.once else args.times
    wait_for = args.wait_matching_subscriptions
    if wait_for is None:
        wait_for = 1 if times else 0
    direct = DirectNode(args, node_name=args.node_name, wait_for_other_nodes=False)
    node = direct.node
    publisher = node.create_publisher(
        type(message), expand_topic_name(node, args.topic_name), qos_profile_from_args(args))
    print('publisher: beginning loop', flush=True)
    if publisher.get_subscription_count() < wait_for:
        print(f'Waiting for at least {wait_for} matching subscription(s)...', flush=True)
        while rclpy.ok() and publisher.get_subscription_count() < wait_for:
            rclpy.spin_once(node, timeout_sec=0.1)
    if wait_for:
        # Matching is seen from the publisher's side first: give the subscriber's side a
        # moment to match too, or a reliable but volatile first message can be lost.
        settle = time.monotonic() + MATCH_SETTLE_S
        while rclpy.ok() and (remaining := settle - time.monotonic()) > 0:
            rclpy.spin_once(node, timeout_sec=remaining)
    published = 0

    def publish() -> None:
        nonlocal published
        publisher.publish(message)
        published += 1
        if args.print > 0 and published % args.print == 0:
            print(f'publishing #{published}: {message!r}\n', flush=True)

    publish()
    timer = node.create_timer(1.0 / args.rate, publish)
    while rclpy.ok() and not (times and published >= times):
        rclpy.spin_once(node, timeout_sec=0.5)
    node.destroy_timer(timer)
    deadline = time.monotonic() + args.keep_alive
    while rclpy.ok() and (remaining := deadline - time.monotonic()) > 0:
        rclpy.spin_once(node, timeout_sec=remaining)
