"""Output the prefix path of a package."""

import argparse
import os
from typing import Optional

from ros2cli_compat.api.packages import get_prefix_path, PACKAGE_NOT_FOUND


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the arguments of ``ros2 pkg prefix``."""
    parser.add_argument('package_name', help='The package name')
    parser.add_argument(
        '--share', action='store_true', help='Show share directory for the package')


def main(args: argparse.Namespace) -> Optional[str]:
    """Print the install prefix (or share directory) of the package."""
    prefix = get_prefix_path(args.package_name)
    if prefix is None:
        return PACKAGE_NOT_FOUND
    print(os.path.join(prefix, 'share', args.package_name) if args.share else prefix)
