"""Output a list of package specific executables."""

import argparse
import os

from ros2cli_compat.api.packages import get_executable_paths, get_package_names


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the arguments of ``ros2 pkg executables``."""
    parser.add_argument('package_name', nargs='?', help='The package name')
    parser.add_argument(
        '--full-path', action='store_true', help='Show the full path of each executable')


def main(args: argparse.Namespace) -> None:
    """Print ``<package> <executable>`` (or the full path) of each executable, sorted."""
    package_names = [args.package_name] if args.package_name else get_package_names()
    for package_name in package_names:
        for path in get_executable_paths(package_name):
            print(path if args.full_path else f'{package_name} {os.path.basename(path)}')
