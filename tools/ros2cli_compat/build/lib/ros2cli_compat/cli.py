"""Entry point of the compatible ``ros2`` command."""
import sys


def main() -> int:
    """Run the ros2 command."""
    print('ros2cli_compat: not implemented yet', file=sys.stderr)
    return 1
