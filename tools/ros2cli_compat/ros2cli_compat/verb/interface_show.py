"""Output the interface definition."""

import argparse
import sys
from typing import Optional

from ros2cli_compat.api.interface_files import definition_lines
from ros2cli_compat.api.options import add_switches


class _TypeOrStdin(argparse.Action):
    """Take the type from the argument, or from the first line of a stdin pipe for ``-``."""

    def __call__(self, parser, namespace, values, option_string=None):
        if values == '-':
            if sys.stdin.isatty():
                parser.error('expected stdin pipe')
            values = sys.stdin.readline().strip()
        if not values:
            parser.error('the passed value is empty')
        setattr(namespace, self.dest, values)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the arguments of ``ros2 interface show``."""
    add_switches(
        parser.add_mutually_exclusive_group(),
        ('--all-comments', 'Show all comments, including for nested interface definitions'),
        ('--no-comments', 'Show no comments or whitespace'))
    parser.add_argument(
        'type', action=_TypeOrStdin,
        help="Show an interface definition (e.g. 'example_interfaces/msg/String'). Passing '-' "
             "reads the argument from stdin (e.g. 'ros2 topic type /chatter | ros2 interface "
             "show -').")


def main(args: argparse.Namespace) -> Optional[str]:
    """Print the definition with its nested definitions expanded below their fields."""
    try:
        lines = list(definition_lines(args.type, comments=not args.no_comments,
                                      nested_comments=args.all_comments))
    except (ValueError, LookupError) as error:
        return str(error)
    for line in lines:
        print(line)
    return None
