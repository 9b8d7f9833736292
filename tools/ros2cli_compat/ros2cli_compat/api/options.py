"""Parsers of option values shared by the verbs (argparse ``type=`` functions, ``--filter``)."""

import argparse
import sys
from typing import Any, Callable, Optional, Tuple

_MESSAGE_TYPE_HELP = "Type of the ROS message (e.g. 'std_msgs/msg/String')"


def _number(text: str, parse: Callable[[str], Any], is_valid: Callable[[Any], bool],
            requirement: str) -> Any:
    try:
        value = parse(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'value must be {requirement}') from None
    if not is_valid(value):
        raise argparse.ArgumentTypeError(f'value must be {requirement}')
    return value


def non_negative_int(text: str) -> int:
    """Parse a non-negative integer."""
    return _number(text, int, lambda value: value >= 0, 'non-negative integer')


def positive_int(text: str) -> int:
    """Parse a positive integer."""
    return _number(text, int, lambda value: value > 0, 'a positive integer')


def positive_float(text: str) -> float:
    """Parse a positive, finite number."""
    return _number(text, float, lambda value: 0 < value < float('inf'), 'a positive number')


def compile_filter(expression: Optional[str]) -> Optional[Callable[[Any], bool]]:
    """
    Compile a ``--filter`` Python expression into a predicate of the message ``m``.

    :raises RuntimeError: when the expression is not valid Python; the predicate raises it
        when the expression fails on a message.
    """
    if not expression:
        return None
    try:
        code = compile(expression, '<filter>', 'eval')
    except SyntaxError as error:
        raise RuntimeError(f"Invalid filter expression '{expression}': {error.msg}") from None

    def matches(m: Any) -> bool:
        try:
            return bool(eval(code, {}, {'m': m}))
        except Exception as error:
            raise RuntimeError(
                f"Filter expression '{expression}' failed: {type(error).__name__}: {error}"
            ) from None
    return matches


def add_switches(parser: Any, *switches: Tuple[str, ...]) -> None:
    """
    Add a ``store_true`` option to ``parser`` (or a group) for each switch, in order.

    :param switches: each its option strings, then its help, e.g. ``('--raw', '-r', 'Raw')``.
    """
    for *option_strings, help_text in switches:
        parser.add_argument(*option_strings, action='store_true', help=help_text)


def add_topic_name_argument(parser: argparse.ArgumentParser, purpose: str) -> None:
    """Add ros2topic's positional ``topic_name``: the topic to ``purpose`` (``'listen to'``)."""
    parser.add_argument('topic_name', help=f"Name of the ROS topic to {purpose} (e.g. '/chatter')")


def add_message_type_argument(parser: argparse.ArgumentParser, optional: bool = False) -> None:
    """Add the positional ``message_type``; an ``optional`` one is taken from the graph."""
    if optional:
        parser.add_argument(
            'message_type', nargs='?',
            help=f'{_MESSAGE_TYPE_HELP}; without it the type is taken from the graph')
    else:
        parser.add_argument('message_type', help=_MESSAGE_TYPE_HELP)


def add_window_argument(parser: argparse.ArgumentParser, parse: Callable[[str], int],
                        default: int, description: str, **options: Any) -> None:
    """Add ``--window``/``-w``: ``description`` with ``(default: N)`` is its help."""
    parser.add_argument('--window', '-w', type=parse, default=default,
                        help=f'{description} (default: {default})', **options)


def add_values_argument(parser: argparse.ArgumentParser, filled: str, example: str) -> None:
    """Add the optional positional YAML ``values`` that fill ``filled`` (``pub``/``call``)."""
    parser.add_argument(
        'values', nargs='?', default='{}',
        help=f'Values to fill the {filled} with in YAML format (e.g. "{example}"), '
             f'otherwise the {filled} will be published with default values')


def add_stdin_argument(parser: argparse.ArgumentParser) -> None:
    """Add ``--stdin``: the YAML values are read from standard input instead of the argument."""
    parser.add_argument(
        '--stdin', action='store_true',
        help='Read values from standard input')


def values_text(args: argparse.Namespace) -> str:
    """Return the YAML values of ``pub``/``service call``: standard input with ``--stdin``."""
    return sys.stdin.read() if args.stdin else args.values
