"""Output a list of available services."""

import argparse

from ros2cli_compat.api.graph import (add_list_arguments, get_service_names_and_types,
                                      print_names_and_types)
from ros2cli_compat.api.node import DirectNode


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the arguments of ``ros2 service list``."""
    add_list_arguments(parser, 'service')


def main(args: argparse.Namespace) -> None:
    """Print the services of the graph (sorted), with their types when asked."""
    direct = DirectNode(args)
    services = get_service_names_and_types(direct.node, args.include_hidden_services)
    if args.count_services:
        print(len(services))
    else:
        print_names_and_types(services, args.show_types)
