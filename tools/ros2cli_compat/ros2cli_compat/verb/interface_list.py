"""List all interface types available."""

import argparse

from ros2cli_compat.api.interface_files import add_kind_arguments, get_interfaces
from ros2cli_compat.api.interface_files import selected_kinds

_HEADINGS = {'msg': 'Messages:', 'srv': 'Services:', 'action': 'Actions:'}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the arguments of ``ros2 interface list``."""
    add_kind_arguments(parser)


def main(args: argparse.Namespace) -> None:
    """Print the messages, services and actions of every package, sorted, under a heading."""
    interfaces = get_interfaces()
    for kind in selected_kinds(args):
        print(_HEADINGS[kind])
        for package_name in sorted(interfaces):
            for name in interfaces[package_name]:
                if name.startswith(kind + '/'):
                    print(f'    {package_name}/{name}')
