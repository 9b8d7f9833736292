"""Output a list of available interface types within one package."""

import argparse
from typing import Optional

from ros2cli_compat.api.interface_files import add_kind_arguments, get_interfaces
from ros2cli_compat.api.interface_files import selected_kinds


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the arguments of ``ros2 interface package``."""
    add_kind_arguments(parser)
    parser.add_argument(
        'package_name', help="Name of the ROS package (e.g. 'example_interfaces')")


def main(args: argparse.Namespace) -> Optional[str]:
    """Print the package's interfaces as ``pkg/kind/Name``."""
    kinds = selected_kinds(args)
    try:
        interfaces = get_interfaces(args.package_name)
    except LookupError as error:
        return str(error)
    for name in interfaces[args.package_name]:
        if name.split('/')[0] in kinds:
            print(f'{args.package_name}/{name}')
    return None
