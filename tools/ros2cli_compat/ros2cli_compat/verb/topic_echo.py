"""Output messages from a topic."""

import argparse
import sys
import time
from typing import Any, List, Optional

from ros2cli_compat.api.convert import message_to_csv, message_to_yaml
from ros2cli_compat.api.graph import expand_topic_name, get_msg_class
from ros2cli_compat.api.interfaces import get_message
from ros2cli_compat.api.node import add_node_arguments, DirectNode
from ros2cli_compat.api.options import (add_message_type_argument, add_switches,
                                        add_topic_name_argument, compile_filter,
                                        non_negative_int, positive_float)
from ros2cli_compat.api.qos import add_qos_arguments, choose_qos
import yaml

DEFAULT_TRUNCATE_LENGTH = 128
SPIN_PERIOD_S = 0.5


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the arguments of ``ros2 topic echo``."""
    add_node_arguments(parser)
    add_topic_name_argument(parser, 'listen to')
    add_message_type_argument(parser, optional=True)
    add_qos_arguments(parser, 'subscribe', 'sensor_data')
    add_switches(
        parser, ('--csv', 'Output all recursive fields separated by commas (e.g. for plotting)'))
    parser.add_argument(
        '--field', default=None,
        help="Echo a selected field of a message. Use '.' to select sub-fields (e.g. "
             "'ros2 topic echo /odom --field pose.pose.position')")
    add_switches(
        parser, ('--full-length', '-f',
                 'Output all elements for arrays, bytes, and string with a length > '
                 "'--truncate-length', by default they are truncated after "
                 "'--truncate-length' elements with '...'"))
    parser.add_argument(
        '--truncate-length', '-l', type=non_negative_int, default=DEFAULT_TRUNCATE_LENGTH,
        help=f'The length to truncate arrays, bytes, and string to '
             f'(default: {DEFAULT_TRUNCATE_LENGTH})')
    add_switches(
        parser,
        ('--no-arr', "Don't print array fields of messages"),
        ('--no-str', "Don't print string fields of messages"),
        ('--flow-style', 'Print collections in the flow style (not available with csv format)'),
        ('--no-lost-messages', "Don't report when a message is lost"),
        ('--raw', 'Echo the raw binary representation'))
    parser.add_argument(
        '--filter', dest='filter_expr',
        help='Python expression to filter messages that are printed. Expression can use '
             'Python builtins as well as m (the message).')
    add_switches(parser, ('--once', 'Print the first message received and then exit.'))
    parser.add_argument(
        '--timeout', metavar='N', type=positive_float, default=None,
        help='Set a timeout in seconds for waiting')
    add_switches(parser, ('--include-message-info', '-i', 'Shows the associated message info.'))


def parse_field_path(field: Optional[str]) -> Optional[List[str]]:
    """Split ``--field a.b.c`` into its parts; None when no field is selected."""
    if field is None:
        return None
    parts = [part for part in field.split('.') if part]
    if not parts:
        raise RuntimeError(f"Invalid field value '{field}'")
    return parts


class MessagePrinter:
    """Print each received message as ros2cli does: YAML (or CSV) followed by ``---``."""

    def __init__(self, args: argparse.Namespace):
        self.field_path = parse_field_path(args.field)
        self.matches = compile_filter(args.filter_expr)
        self.csv = args.csv
        self.include_message_info = args.include_message_info
        self.options = {
            'truncate_length': None if args.full_length else args.truncate_length,
            'no_arr': args.no_arr, 'no_str': args.no_str}
        self.flow_style = args.flow_style
        self.printed = 0

    def _select(self, msg: Any) -> Any:
        selected = msg
        for part in self.field_path or ():
            try:
                selected = getattr(selected, part)
            except AttributeError as error:
                raise RuntimeError(
                    f"Invalid field '{'.'.join(self.field_path)}': {error}") from None
        return selected

    def __call__(self, msg: Any, info: dict) -> None:
        """Print one message (the subscription callback)."""
        selected = self._select(msg)
        if self.matches is not None and not self.matches(selected):
            return
        if not hasattr(selected, 'get_fields_and_field_types'):
            if self.include_message_info:
                print('---Got new message, message info:---')
                print(info)
                print('---Message data:---')
            print(selected, end='\n---\n')
        elif self.csv:
            text = message_to_csv(selected, **self.options)
            if self.include_message_info:
                text = ','.join(str(value) for value in info.values()) + ',' + text
            print(text)
        else:
            if self.include_message_info:
                print(yaml.dump(info), end='---\n')
            print(message_to_yaml(selected, flow_style=self.flow_style, **self.options),
                  end='---\n')
        sys.stdout.flush()
        self.printed += 1


def _report_lost_messages(status: Any) -> None:
    print('A message was lost!!!\n\ttotal count change:'
          f'{status.total_count_change}\n\ttotal count: {status.total_count}',
          end='---\n', flush=True)


def _subscribe(node: Any, message_class: Any, topic_name: str, callback: Any, qos: Any,
               report_lost: bool, raw: bool) -> None:
    from rclpy.event_handler import SubscriptionEventCallbacks, UnsupportedEventTypeError

    events = SubscriptionEventCallbacks(message_lost=_report_lost_messages) if report_lost \
        else None
    try:
        node.create_subscription(
            message_class, topic_name, callback, qos, event_callbacks=events, raw=raw)
    except UnsupportedEventTypeError:
        node.create_subscription(message_class, topic_name, callback, qos, raw=raw)


def main(args: argparse.Namespace) -> Optional[str]:
    """Subscribe (QoS adapted to the publishers) and print messages until done or Ctrl-C."""
    import rclpy

    printer = MessagePrinter(args)
    message_class = get_message(args.message_type) if args.message_type else None
    direct = DirectNode(args)
    node = direct.node
    topic_name = expand_topic_name(node, args.topic_name)
    if message_class is None:
        message_class = get_msg_class(node, args.topic_name, direct.discovery_deadline)
    if message_class is None:
        return 'Could not determine the type for the passed topic'
    qos = choose_qos(node, topic_name, args)
    _subscribe(node, message_class, topic_name, printer, qos,
               report_lost=not args.no_lost_messages, raw=args.raw)
    deadline = None if args.timeout is None else time.monotonic() + args.timeout
    while rclpy.ok() and not (args.once and printer.printed):
        timeout_s = SPIN_PERIOD_S
        if deadline is not None:
            timeout_s = min(timeout_s, deadline - time.monotonic())
            if timeout_s <= 0:
                break
        rclpy.spin_once(node, timeout_sec=timeout_s)
