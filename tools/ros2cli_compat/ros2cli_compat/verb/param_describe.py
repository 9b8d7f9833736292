"""Show descriptive information about declared parameters."""

import argparse

from ros2cli_compat.api.parameters import (add_target_node_arguments, describe_parameters,
                                           target_node, TYPE_NAMES)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the arguments of ``ros2 param describe``."""
    add_target_node_arguments(parser)
    parser.add_argument('parameter_names', nargs='+', help='Names of the parameters')


def print_descriptor(descriptor) -> None:
    """Print one parameter descriptor: type, description and constraints, as ros2param."""
    print('Parameter name:', descriptor.name)
    print('  Type:', TYPE_NAMES[descriptor.type])
    if descriptor.description:
        print('  Description:', descriptor.description)
    print('  Constraints:')
    if descriptor.read_only:
        print('    Read only: true')
    ranges = list(descriptor.floating_point_range) + list(descriptor.integer_range)
    if ranges:
        print('    Min value:', ranges[0].from_value)
        print('    Max value:', ranges[0].to_value)
        if ranges[0].step:
            print('    Step:', ranges[0].step)
    if descriptor.additional_constraints:
        print('    Additional constraints:', descriptor.additional_constraints)


def main(args: argparse.Namespace) -> None:
    """Print the descriptor of each named parameter."""
    node, full_name = target_node(args)
    for descriptor in describe_parameters(node, full_name, args.parameter_names):
        print_descriptor(descriptor)
