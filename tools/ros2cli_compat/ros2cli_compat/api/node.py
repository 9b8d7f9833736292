"""The short-lived, hidden node a command works through (ros2cli's ``DirectNode``)."""

import argparse
import os
import time
from typing import Any, Optional

HIDDEN_NODE_PREFIX = '_ros2cli'
DEFAULT_SPIN_TIME_S = 0.5
# Fast DDS sometimes misses a new participant's first announcements: the other participants
# then show up only with their next periodic announcement (every 3 s). Until this much time
# has passed a command keeps waiting for a graph that still looks empty or lacks its topic.
DISCOVERY_TIMEOUT_S = 3.5
POLL_PERIOD_S = 0.1


def add_node_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the options ros2cli's node strategy takes; ``--no-daemon`` is accepted and ignored."""
    parser.add_argument(
        '--spin-time', type=float, default=DEFAULT_SPIN_TIME_S,
        help=f'Spin time in seconds to wait for discovery (default: {DEFAULT_SPIN_TIME_S})')
    parser.add_argument(
        '-s', '--use-sim-time', action='store_true',
        help='Enable ROS simulation time')
    parser.add_argument(
        '--no-daemon', action='store_true',
        help='Do not spawn nor use an already running daemon (there is none: always direct)')


def sees_other_nodes(node: Any) -> bool:
    """Tell whether discovery has found any node besides ``node`` itself."""
    # Node names come with the ros_discovery_info topic, after the endpoints of that node's
    # participant: once they are here, so are its topics.
    return len(node.get_node_names_and_namespaces()) > 1


class DirectNode:
    """
    A context manager that starts rclpy, creates a hidden node and waits for discovery.

    The node (attribute ``node``) is named ``_ros2cli_<pid>`` (hidden, as ros2cli's) unless
    ``node_name`` is given. Discovery runs for ``--spin-time``, and on while no other node is
    seen (if ``wait_for_other_nodes``), up to ``discovery_deadline`` (a ``time.monotonic()``
    value) that look-ups of a missing topic also wait for. On leaving, the node is destroyed
    and rclpy shut down.
    """

    def __init__(self, args: argparse.Namespace, node_name: Optional[str] = None,
                 wait_for_other_nodes: bool = True):
        import rclpy
        from rclpy.parameter import Parameter

        rclpy.init(args=[])
        self.node = rclpy.create_node(
            node_name or f'{HIDDEN_NODE_PREFIX}_{os.getpid()}',
            start_parameter_services=False,
            parameter_overrides=[
                Parameter('use_sim_time', value=getattr(args, 'use_sim_time', False))])
        started = time.monotonic()
        spin_time = getattr(args, 'spin_time', DEFAULT_SPIN_TIME_S)
        self.discovery_deadline = started + max(spin_time, DISCOVERY_TIMEOUT_S)
        self._spin_until(started + spin_time)
        while wait_for_other_nodes and not sees_other_nodes(self.node) \
                and time.monotonic() < self.discovery_deadline:
            self._spin_until(min(time.monotonic() + POLL_PERIOD_S, self.discovery_deadline))

    def _spin_until(self, deadline: float) -> None:
        import rclpy

        while rclpy.ok() and (remaining := deadline - time.monotonic()) > 0:
            rclpy.spin_once(self.node, timeout_sec=remaining)

    def __enter__(self) -> 'DirectNode':
        return self

    def __exit__(self, *exc_info) -> None:
        import rclpy

        self.node.destroy_node()
        rclpy.try_shutdown()
