"""Show all of the parameters of a node in a YAML file format."""

import argparse

from ros2cli_compat.api.parameters import (add_target_node_arguments, dump_yaml,
                                           get_parameter_values, list_parameter_names,
                                           parameters_as_dict, target_node)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the arguments of ``ros2 param dump``."""
    add_target_node_arguments(parser)


def main(args: argparse.Namespace) -> None:
    """Print the node's parameters as a parameter file (``--params-file``, ``param load``)."""
    node, full_name = target_node(args)
    names = list_parameter_names(node, full_name)
    values = get_parameter_values(node, full_name, names) if names else []
    # print() adds a blank line after the YAML, as ros2param's output has.
    print(dump_yaml(full_name, parameters_as_dict(names, values)))
