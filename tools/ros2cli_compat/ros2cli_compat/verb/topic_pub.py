"""Publish a message to a topic."""

import argparse
import time
from typing import Any, Optional

from ros2cli_compat.api.graph import expand_topic_name
from ros2cli_compat.api.interfaces import get_message
from ros2cli_compat.api.node import add_direct_node_arguments, DirectNode
from ros2cli_compat.api.options import (add_message_type_argument, add_stdin_argument,
                                        add_topic_name_argument, add_values_argument,
                                        non_negative_int, positive_float, values_text)
from ros2cli_compat.api.qos import add_qos_arguments, qos_profile_from_args
from ros2cli_compat.api.set_message import fill_message_from_yaml

MATCH_SETTLE_S = 0.3
# As ros2cli: the waiting line is repeated once a second while no subscription matches.
WAIT_LOG_PERIOD_S = 1.0


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the arguments of ``ros2 topic pub``."""
    add_direct_node_arguments(parser)
    add_topic_name_argument(parser, 'publish to')
    add_message_type_argument(parser)
    add_values_argument(parser, 'message', 'data: Hello World')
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
        '--max-wait-time-secs', metavar='N', type=positive_float, default=None,
        help='Maximum time in seconds to wait for matching subscriptions (default: wait '
             'forever)')
    parser.add_argument(
        '--keep-alive', metavar='N', type=positive_float, default=0.1,
        help='Keep publishing node alive for N seconds after the last msg (default: 0.1)')
    parser.add_argument(
        '-n', '--node-name', help='Name of the created publishing node')
    add_stdin_argument(parser)
    add_qos_arguments(parser, 'publish', 'default')


def _wait_for_subscriptions(node: Any, publisher: Any, count: int,
                            max_wait_s: Optional[float]) -> bool:
    """Wait until ``count`` subscriptions match (saying so each second); False on timeout."""
    import rclpy

    started = time.monotonic()
    next_log = started
    while rclpy.ok() and publisher.get_subscription_count() < count:
        now = time.monotonic()
        if max_wait_s is not None and now - started >= max_wait_s:
            return False
        if now >= next_log:
            print(f'Waiting for at least {count} matching subscription(s)...', flush=True)
            next_log += WAIT_LOG_PERIOD_S
        rclpy.spin_once(node, timeout_sec=0.1)
    return True


def main(args: argparse.Namespace) -> Optional[str]:
    """Publish the message at the given rate, a number of times or until Ctrl-C."""
    import rclpy

    message = get_message(args.message_type)()
    fill_message_from_yaml(message, values_text(args))
    times = 1 if args.once else args.times
    wait_for = args.wait_matching_subscriptions
    if wait_for is None:
        wait_for = 1 if times else 0
    direct = DirectNode(args, node_name=args.node_name, wait_for_other_nodes=False)
    node = direct.node
    publisher = node.create_publisher(
        type(message), expand_topic_name(node, args.topic_name), qos_profile_from_args(args))
    if not _wait_for_subscriptions(node, publisher, wait_for, args.max_wait_time_secs):
        return f'Timed out waiting for {wait_for} matching subscription(s)'
    if wait_for:
        # Matching is seen from the publisher's side first: give the subscriber's side a
        # moment to match too, or a reliable but volatile first message can be lost.
        settle = time.monotonic() + MATCH_SETTLE_S
        while rclpy.ok() and (remaining := settle - time.monotonic()) > 0:
            rclpy.spin_once(node, timeout_sec=remaining)
    print('publisher: beginning loop', flush=True)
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
