"""Display bandwidth used by topic."""

import argparse
from collections import deque
import time
from typing import Optional

from ros2cli_compat.api.graph import wait_for_topic
from ros2cli_compat.api.node import add_direct_node_arguments, DirectNode
from ros2cli_compat.api.node import spin_with_reports
from ros2cli_compat.api.options import add_window_argument, positive_int

DEFAULT_WINDOW_SIZE = 100
# ros2topic's units: the bandwidth picks one, and the message sizes are shown in the same.
_UNITS = ((1000.0, 'B', 1.0, '.0f'), (1000.0 ** 2, 'KB', 1000.0, '.2f'),
          (float('inf'), 'MB', 1000.0 ** 2, '.2f'))


class BandwidthMeter:
    """The bandwidth of the last ``window_size`` messages (their serialized sizes), as ros2cli."""

    def __init__(self, window_size: int = DEFAULT_WINDOW_SIZE):
        self.arrivals = deque(maxlen=window_size)

    def add(self, now_s: float, size: int) -> None:
        """Record a message of ``size`` bytes that arrived at ``now_s``."""
        self.arrivals.append((now_s, size))

    def report(self, now_s: float) -> Optional[str]:
        """Return the bandwidth line pair at ``now_s``, or None with fewer than two messages."""
        if len(self.arrivals) < 2:
            return None
        if now_s <= self.arrivals[0][0]:
            self.arrivals.clear()
            return None
        sizes = [size for _, size in self.arrivals]
        rate = sum(sizes) / (now_s - self.arrivals[0][0])
        limit, unit, scale, spec = next(entry for entry in _UNITS if rate < entry[0])

        mean, smallest, largest = (f'{value / scale:{spec}} {unit}' for value in (
            sum(sizes) / len(sizes), min(sizes), max(sizes)))
        return (f'{rate / scale:{spec}} {unit}/s from {len(sizes)} messages\n'
                f'\tMessage size mean: {mean} min: {smallest} max: {largest}')


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the arguments of ``ros2 topic bw``."""
    parser.add_argument('topic', help='Topic name to monitor for bandwidth utilization')
    add_window_argument(parser, positive_int, DEFAULT_WINDOW_SIZE,
                        'maximum window size, in # of messages, for calculating rate',
                        metavar='WINDOW')
    add_direct_node_arguments(parser)


def main(args: argparse.Namespace) -> None:
    """Wait for the topic, then print its bandwidth once a second until Ctrl-C."""
    from rclpy.qos import qos_profile_sensor_data

    direct = DirectNode(args)
    node = direct.node
    topic_name, message_class = wait_for_topic(direct, args.topic)
    if message_class is None:
        return
    meter = BandwidthMeter(args.window)
    clock = node.get_clock()

    def now_s() -> float:
        return clock.now().nanoseconds * 1e-9 if args.use_sim_time else time.monotonic()

    # Raw: the size of the serialized message is what is measured.
    node.create_subscription(
        message_class, topic_name, lambda data: meter.add(now_s(), len(data)),
        qos_profile_sensor_data, raw=True)
    print(f'Subscribed to [{topic_name}]', flush=True)
    spin_with_reports(node, lambda: meter.report(now_s()))
