"""Run a package specific executable."""

import argparse
import os
import shlex
import sys
from typing import List, Optional

from ros2cli_compat.api.packages import get_executable_path, get_prefix_path


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the arguments of ``ros2 run``."""
    parser.add_argument(
        '--prefix', metavar='PREFIX',
        help='Prefix command, which should go before the executable. Command must be wrapped in '
             "quotes if it contains spaces (e.g. --prefix 'gdb -ex run --args').")
    parser.add_argument('package_name', help='Name of the ROS package')
    parser.add_argument('executable_name', help='Name of the executable')
    parser.add_argument(
        'argv', nargs=argparse.REMAINDER,
        help='Pass arbitrary arguments to the executable (including --ros-args ...)')


def exec_executable(path: str, argv: List[str], prefix: Optional[List[str]] = None) -> str:
    """
    Replace this process by the executable, so that it gets signals and its exit status is ours.

    Returns only when the executable cannot be started, with the reason.
    """
    command = (prefix or []) + [path] + argv
    sys.stdout.flush()
    sys.stderr.flush()
    try:
        os.execvp(command[0], command)
    except OSError as error:
        return f"Failed to execute '{command[0]}': {error.strerror}"


def main(args: argparse.Namespace) -> str:
    """Find the executable in the ament index and run it with the remaining arguments."""
    if get_prefix_path(args.package_name) is None:
        return f"Package '{args.package_name}' not found"
    path = get_executable_path(args.package_name, args.executable_name)
    if path is None:
        return 'No executable found'
    try:
        prefix = shlex.split(args.prefix) if args.prefix else None
    except ValueError as error:
        return f'Invalid --prefix: {error}'
    return exec_executable(path, args.argv, prefix)
