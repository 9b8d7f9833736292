"""Print the average receiving rate to screen."""

import argparse
from collections import deque
from dataclasses import dataclass
import math
from typing import Optional

from ros2cli_compat.api.graph import wait_for_topic
from ros2cli_compat.api.node import add_direct_node_arguments, DirectNode
from ros2cli_compat.api.options import (add_topic_name_argument, add_window_argument,
                                        compile_filter, positive_int)

DEFAULT_WINDOW_SIZE = 10000
REPORT_PERIOD_NS = 1_000_000_000


@dataclass(frozen=True)
class RateReport:
    """Statistics of the message intervals in the window, in seconds."""

    rate_hz: float
    min_s: float
    max_s: float
    std_dev_s: float
    window: int

    def __str__(self) -> str:
        return (f'average rate: {self.rate_hz:.3f}\n\tmin: {self.min_s:.3f}s max: '
                f'{self.max_s:.3f}s std dev: {self.std_dev_s:.5f}s window: {self.window}')


class RateMeter:
    """
    The rate of arriving messages over a rolling window of intervals, as ros2cli's ``hz``.

    Feed it the arrival time of each message with :meth:`add`; :meth:`report` returns
    statistics at most once per second of arrival time, and only when new messages came.
    """

    def __init__(self, window_size: int = DEFAULT_WINDOW_SIZE):
        self.intervals_ns = deque(maxlen=window_size)
        self.last_ns: Optional[int] = None
        self.reported_ns: Optional[int] = None

    def add(self, now_ns: int) -> Optional[str]:
        """
        Record a message that arrived at ``now_ns``.

        Returns a note when time went backwards (a simulation reset): counting starts anew.
        """
        if now_ns == 0 or (self.last_ns is not None and now_ns < self.last_ns):
            had_intervals = bool(self.intervals_ns)
            self.intervals_ns.clear()
            self.last_ns = None if now_ns == 0 else now_ns
            self.reported_ns = None
            return 'time has reset, resetting counters' if had_intervals else None
        if self.last_ns is not None:
            self.intervals_ns.append(now_ns - self.last_ns)
        self.last_ns = now_ns
        return None

    def report(self) -> Optional[RateReport]:
        """Return the statistics when a second has passed since the last report, else None."""
        if not self.intervals_ns:
            return None
        if self.reported_ns is None:
            self.reported_ns = self.last_ns
            return None
        if self.last_ns < self.reported_ns + REPORT_PERIOD_NS:
            return None
        self.reported_ns = self.last_ns
        count = len(self.intervals_ns)
        mean_ns = sum(self.intervals_ns) / count
        variance = sum((interval - mean_ns) ** 2 for interval in self.intervals_ns) / count
        return RateReport(
            rate_hz=1e9 / mean_ns if mean_ns > 0 else 0.0,
            min_s=min(self.intervals_ns) * 1e-9, max_s=max(self.intervals_ns) * 1e-9,
            std_dev_s=math.sqrt(variance) * 1e-9, window=count)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the arguments of ``ros2 topic hz``."""
    parser.description = (
        'Print the average receiving rate to screen.\n\nnote:\n  This rate reflects the '
        'receiving rate on subscription, which might be affected by platform resources and '
        "QoS configuration, and may not exactly match the publisher's rate.")
    add_direct_node_arguments(parser)
    add_topic_name_argument(parser, 'listen to')
    add_window_argument(parser, positive_int, DEFAULT_WINDOW_SIZE,
                        'window size, in # of messages, for calculating rate',
                        dest='window_size', metavar='WINDOW')
    parser.add_argument(
        '--filter', dest='filter_expr', default=None, metavar='EXPR',
        help='only measure messages matching the specified Python expression')
    parser.add_argument(
        '--wall-time', dest='use_wtime', action='store_true',
        help='calculates rate using wall time which can be helpful when clock is not '
             'published during simulation')


def main(args: argparse.Namespace) -> None:
    """Wait for the topic, then print its receiving rate once a second until Ctrl-C."""
    import rclpy
    from rclpy.clock import Clock, ClockType
    from rclpy.qos import qos_profile_sensor_data

    matches = compile_filter(args.filter_expr)
    meter = RateMeter(args.window_size)
    direct = DirectNode(args)
    node = direct.node
    topic_name, message_class = wait_for_topic(direct, args.topic_name)
    if message_class is None:
        return
    clock = Clock(clock_type=ClockType.SYSTEM_TIME) if args.use_wtime else node.get_clock()

    def on_message(msg) -> None:
        if matches is not None and not matches(msg):
            return
        note = meter.add(clock.now().nanoseconds)
        if note:
            print(note, flush=True)

    # Without a filter the message is never looked at: skip deserializing it.
    node.create_subscription(message_class, topic_name, on_message, qos_profile_sensor_data,
                             raw=matches is None)
    while rclpy.ok():
        rclpy.spin_once(node, timeout_sec=0.5)
        report = meter.report()
        if report is not None:
            print(report, flush=True)
