"""Set parameter."""

import argparse
import sys

from ros2cli_compat.api.parameters import (add_target_node_arguments, parameter_from_string,
                                           result_line, set_parameters, target_node)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the arguments of ``ros2 param set``."""
    add_target_node_arguments(parser)
    parser.add_argument('parameter_name', help='Name of the parameter')
    parser.add_argument('value', help='Value of the parameter')


def main(args: argparse.Namespace) -> None:
    """
    Ask the node to set the parameter and print its answer.

    The value is read as YAML (``7`` an integer, ``true`` a boolean, ``seed:7`` a string). The
    node's refusal goes to stderr; as ros2cli, the exit status stays 0 then.
    """
    node, full_name = target_node(args)
    (result,) = set_parameters(
        node, full_name, [parameter_from_string(args.parameter_name, args.value)])
    text, succeeded = result_line(result, 'Set parameter successful', 'Setting parameter failed')
    print(text, file=sys.stdout if succeeded else sys.stderr)
