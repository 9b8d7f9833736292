"""Load parameter file for a node."""

import argparse
import sys

from ros2cli_compat.api.options import add_switches
from ros2cli_compat.api.parameters import (add_target_node_arguments, parameters_from_file,
                                           result_line, set_parameters, target_node)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the arguments of ``ros2 param load``."""
    add_target_node_arguments(parser)
    parser.add_argument('parameter_file', help='Parameter file')
    add_switches(
        parser, ('--use-wildcard', "Load parameters in the '/**' namespace into the node"))


def main(args: argparse.Namespace) -> None:
    """Set each parameter of the file's section for the node; print the node's answer to each."""
    node, full_name = target_node(args)
    parameters = parameters_from_file(args.parameter_file, full_name, args.use_wildcard)
    results = set_parameters(node, full_name, parameters)
    for parameter, result in zip(parameters, results):
        text, succeeded = result_line(result, f'Set parameter {parameter.name} successful',
                                      f'Set parameter {parameter.name} failed')
        print(text, file=sys.stdout if succeeded else sys.stderr)
