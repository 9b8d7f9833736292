"""Get parameter."""

import argparse
from typing import Optional

from ros2cli_compat.api.parameters import (add_target_node_arguments, get_parameter_values,
                                           target_node, VALUE_LABELS)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the arguments of ``ros2 param get``."""
    add_target_node_arguments(parser)
    parser.add_argument('parameter_name', help='Name of the parameter')
    parser.add_argument('--hide-type', action='store_true', help='Hide the type information')


def main(args: argparse.Namespace) -> Optional[str]:
    """Print the parameter's value after a label naming its type (``String value is: x``)."""
    node, full_name = target_node(args)
    values = get_parameter_values(node, full_name, [args.parameter_name])
    if not values:
        return 'Parameter not set'
    value = values[0]
    if value.type == 0:
        print(None if args.hide_type else 'Parameter not set.')
        return None
    if value.type not in VALUE_LABELS:
        return f"Unknown parameter type '{value.type}'"
    label, field = VALUE_LABELS[value.type]
    shown = getattr(value, field)
    print(shown if args.hide_type else f'{label} {shown}')
    return None
