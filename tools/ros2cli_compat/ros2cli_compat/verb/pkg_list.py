"""Output a list of available packages."""

import argparse

from ros2cli_compat.api.packages import get_package_names


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the arguments of ``ros2 pkg list`` (none)."""


def main(args: argparse.Namespace) -> None:
    """Print the name of every package of the ament index, sorted."""
    for package_name in get_package_names():
        print(package_name)
