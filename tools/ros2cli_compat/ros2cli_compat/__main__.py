"""``python -m ros2cli_compat``: the same as the ``ros2`` console script."""

import sys

from ros2cli_compat.cli import main

sys.exit(main())
