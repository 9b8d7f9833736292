"""Call a service."""

import argparse
import time
from typing import Optional

from ros2cli_compat.api.interfaces import get_service
from ros2cli_compat.api.node import DirectNode
from ros2cli_compat.api.options import (add_stdin_argument, add_values_argument,
                                        positive_float, values_text)
from ros2cli_compat.api.set_message import fill_message_from_yaml


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the arguments of ``ros2 service call``."""
    parser.add_argument(
        'service_name', help="Name of the ROS service to call to (e.g. '/add_two_ints')")
    parser.add_argument(
        'service_type', help="Type of the ROS service (e.g. 'std_srvs/srv/Empty')")
    add_values_argument(parser, 'service request', '{a: 1, b: 2}')
    parser.add_argument(
        '-r', '--rate', metavar='N', type=positive_float,
        help='Repeat the call at a specific rate in Hz')
    add_stdin_argument(parser)


def main(args: argparse.Namespace) -> Optional[str]:
    """Wait for the service, send the request (repeatedly with --rate) and print the response."""
    import rclpy

    service_class = get_service(args.service_type)
    request = service_class.Request()
    fill_message_from_yaml(request, values_text(args))
    direct = DirectNode(args, wait_for_other_nodes=False)
    node = direct.node
    client = node.create_client(service_class, args.service_name)
    if not client.service_is_ready():
        print('waiting for service to become available...', flush=True)
        while rclpy.ok() and not client.wait_for_service(timeout_sec=1.0):
            pass
    while rclpy.ok():
        print(f'requester: making request: {request!r}\n', flush=True)
        started = time.monotonic()
        future = client.call_async(request)
        rclpy.spin_until_future_complete(node, future)
        if future.exception() is not None:
            return f'Exception while calling service: {future.exception()!r}'
        print(f'response:\n{future.result()!r}\n', flush=True)
        if args.rate is None:
            return None
        time.sleep(max(0.0, started + 1.0 / args.rate - time.monotonic()))
