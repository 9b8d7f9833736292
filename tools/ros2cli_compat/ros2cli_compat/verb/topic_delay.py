"""Display delay of topic from timestamp in header."""

import argparse
from collections import deque
import math
from typing import Optional

from ros2cli_compat.api.graph import wait_for_topic
from ros2cli_compat.api.node import DirectNode, spin_with_reports
from ros2cli_compat.api.options import add_window_argument, non_negative_int

DEFAULT_WINDOW_SIZE = 10000


class DelayMeter:
    """
    The delay of messages, their arrival time minus their header stamp, as ros2cli's ``delay``.

    The first message (and the first after the clock went back) only starts the count.
    """

    def __init__(self, window_size: int = DEFAULT_WINDOW_SIZE):
        # A window of 0 keeps no limit, as ros2cli's list that pops only past the size.
        self.delays_ns = deque(maxlen=window_size or None)
        self.first_ns: Optional[int] = None
        self.last_ns = 0
        self.reported_ns = 0

    def add(self, now_ns: int, stamp_ns: int) -> Optional[str]:
        """Record a message stamped ``stamp_ns`` that arrived at ``now_ns``; a note on a reset."""
        if now_ns == 0:
            had_delays = bool(self.delays_ns)
            self.delays_ns.clear()
            return 'time has reset, resetting counters' if had_delays else None
        if self.first_ns is None or self.first_ns > now_ns:
            self.first_ns = now_ns
            self.delays_ns.clear()
        else:
            self.delays_ns.append(now_ns - stamp_ns)
        self.last_ns = now_ns
        return None

    def report(self) -> Optional[str]:
        """Return the statistics of the window, ``no new messages`` or None before any delay."""
        if not self.delays_ns:
            return None
        if self.last_ns == self.reported_ns:
            return 'no new messages'
        self.reported_ns = self.last_ns
        count = len(self.delays_ns)
        mean = sum(self.delays_ns) / count
        std_dev = math.sqrt(sum((delay - mean) ** 2 for delay in self.delays_ns) / count)
        return (f'average delay: {mean * 1e-9:.3f}\n\tmin: {min(self.delays_ns) * 1e-9:.3f}s '
                f'max: {max(self.delays_ns) * 1e-9:.3f}s std dev: {std_dev * 1e-9:.5f}s '
                f'window: {count}')


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the arguments of ``ros2 topic delay``."""
    parser.add_argument('topic', help='Topic name to be calcurated the delay')
    add_window_argument(parser, non_negative_int, DEFAULT_WINDOW_SIZE,
                        'window size, in # of messages, for calculating rate, string to')


def main(args: argparse.Namespace) -> Optional[str]:
    """Wait for the topic, then print the delay of its messages once a second until Ctrl-C."""
    from rclpy.qos import qos_profile_sensor_data
    from rclpy.time import Time

    direct = DirectNode(args)
    node = direct.node
    topic_name, message_class = wait_for_topic(direct, args.topic)
    if message_class is None:
        return None
    if 'header' not in message_class.get_fields_and_field_types():
        return 'msg does not have header'
    meter = DelayMeter(args.window)
    clock = node.get_clock()

    def on_message(msg) -> None:
        note = meter.add(clock.now().nanoseconds, Time.from_msg(msg.header.stamp).nanoseconds)
        if note:
            print(note, flush=True)

    node.create_subscription(message_class, topic_name, on_message, qos_profile_sensor_data)
    spin_with_reports(node, meter.report)
    return None
