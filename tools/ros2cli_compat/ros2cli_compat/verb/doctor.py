"""Check ROS setup and other potential issues."""

import argparse
from typing import Optional

from ros2cli_compat.api.doctor import (environment_report, network_report, platform_report,
                                       rmw_report, topic_report)
from ros2cli_compat.api.graph import get_topic_names_and_types
from ros2cli_compat.api.node import DirectNode


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the arguments of ``ros2 doctor``."""
    parser.add_argument('--report', '-r', action='store_true', help='Print out doctor report.')


def main(args: argparse.Namespace) -> Optional[str]:
    """Print the report's sections: network, platform, middleware, environment, topics."""
    if not args.report:
        return 'Only `ros2 doctor --report` is provided by this ros2 (no checks)'
    for report in (network_report(), platform_report(), rmw_report(), environment_report()):
        print(report)
    direct = DirectNode(args)
    names = [name for name, _ in get_topic_names_and_types(direct.node)]
    print(topic_report(direct.node, names))
    return None
