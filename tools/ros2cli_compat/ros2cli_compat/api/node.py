"""The short-lived, hidden node a command works through (ros2cli's ``DirectNode``)."""

import argparse
import os
import sys
import time
from typing import Any, Callable, Optional

from ros2cli_compat.api.exit_timer import exit_after

HIDDEN_NODE_PREFIX = '_ros2cli'
DEFAULT_SPIN_TIME_S = 0.5
# Fast DDS sometimes misses a new participant's first announcements: the other participants
# then show up only with their next periodic announcement (every 3 s). Until this much time
# has passed a command keeps waiting for a graph that still looks empty or lacks its topic.
DISCOVERY_TIMEOUT_S = 3.5
# A participant's endpoints can arrive in several batches: the graph counts as discovered once
# it has not changed for this long.
GRAPH_SETTLE_S = 0.3
POLL_PERIOD_S = 0.1
# The streaming verbs (bw, delay) print their statistics once a second, as ros2cli.
REPORT_PERIOD_S = 1.0
# Deleting a participant can spin without end in Fast DDS 2.14: rmw_destroy_node waits in
# DomainParticipant::set_listener for a discovery callback to finish, and the callback's thread
# waits for the lock that the spinning loop keeps taking (seen once in a few hundred
# `ros2 topic echo --once` run side by side on 2 busy cores). The spin holds the GIL. The
# command's output is complete by then: past this limit the process ends with its exit status.
TEARDOWN_TIMEOUT_S = 5.0
# The nodes of this command, destroyed by end_command once the exit status is known.
_command_nodes: list = []


def add_direct_node_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the options of ros2cli's direct node: ``--spin-time`` and ``-s/--use-sim-time``."""
    parser.add_argument(
        '--spin-time', type=float, default=DEFAULT_SPIN_TIME_S,
        help=f'Spin time in seconds to wait for discovery (default: {DEFAULT_SPIN_TIME_S})')
    parser.add_argument(
        '-s', '--use-sim-time', action='store_true',
        help='Enable ROS simulation time')


def add_node_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the options of ros2cli's node strategy; ``--no-daemon`` is accepted and ignored."""
    add_direct_node_arguments(parser)
    parser.add_argument(
        '--no-daemon', action='store_true',
        help='Do not spawn nor use an already running daemon (there is none: always direct)')


def sees_other_nodes(node: Any) -> bool:
    """Tell whether discovery has found a node besides ``node`` and hidden (command) nodes."""
    # Node names come with the ros_discovery_info topic, after the endpoints of that node's
    # participant: once they are here, so are its topics.
    own = (node.get_name(), node.get_namespace())
    return any((name, namespace) != own and not name.startswith('_')
               for name, namespace in node.get_node_names_and_namespaces())


def _graph_snapshot(node: Any) -> tuple:
    return (sorted(node.get_node_names_and_namespaces()),
            sorted((name, tuple(types)) for name, types in node.get_topic_names_and_types()),
            sorted((name, tuple(types)) for name, types in node.get_service_names_and_types()))


class DirectNode:
    """
    Start rclpy, create the command's hidden node and wait for discovery.

    The node (attribute ``node``) is named ``_ros2cli_<pid>`` (hidden, as ros2cli's) unless
    ``node_name`` is given. Discovery runs for ``--spin-time``, and on (if
    ``wait_for_other_nodes``) while no other node is seen or the graph is still changing, up to
    ``discovery_deadline`` (a ``time.monotonic()`` value) that look-ups of a missing topic also
    wait for. The node lives until :func:`end_command`.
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
        _command_nodes.append(self.node)
        started = time.monotonic()
        spin_time = getattr(args, 'spin_time', DEFAULT_SPIN_TIME_S)
        self.discovery_deadline = started + max(spin_time, DISCOVERY_TIMEOUT_S)
        snapshot, changed = None, started
        while rclpy.ok():
            now = time.monotonic()
            current = _graph_snapshot(self.node)
            if current != snapshot:
                snapshot, changed = current, now
            if now >= started + spin_time and (
                    not wait_for_other_nodes or now >= self.discovery_deadline
                    or (sees_other_nodes(self.node) and now - changed >= GRAPH_SETTLE_S)):
                break
            rclpy.spin_once(self.node, timeout_sec=POLL_PERIOD_S)


def spin_with_reports(node: Any, report: Callable[[], Optional[str]],
                      period_s: float = REPORT_PERIOD_S) -> None:
    """Spin ``node`` until shutdown, printing what ``report()`` returns (if any) every period."""
    import rclpy

    next_report = time.monotonic() + period_s
    while rclpy.ok():
        rclpy.spin_once(node, timeout_sec=max(0.0, next_report - time.monotonic()))
        if time.monotonic() >= next_report:
            next_report += period_s
            text = report()
            if text is not None:
                print(text, flush=True)


def end_command(exit_status: int) -> None:
    """
    Destroy the command's nodes and shut rclpy down, the last thing a command does.

    Output is flushed first; should the teardown hang, the process ends with ``exit_status``
    after ``TEARDOWN_TIMEOUT_S``.
    """
    if not _command_nodes:
        return
    import rclpy

    sys.stdout.flush()
    sys.stderr.flush()
    exit_after(TEARDOWN_TIMEOUT_S, exit_status)
    while _command_nodes:
        _command_nodes.pop().destroy_node()
    rclpy.try_shutdown()
