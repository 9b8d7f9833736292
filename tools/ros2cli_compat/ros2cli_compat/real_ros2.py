"""
Never shadow a real ``ros2``: find another ``ros2`` on ``PATH`` and hand the command over to it.

A candidate is any executable file named ``ros2`` on ``PATH`` that is neither this script
(compared by resolved path) nor another installation of this package (its console script
names ``ros2cli_compat``), so that two copies of this tool never hand over to each other.
"""

import os
import sys
from typing import Optional, Sequence

COMPAT_MARKER = b'ros2cli_compat'
SCRIPT_HEAD_BYTES = 4096


def _is_compat_script(path: str) -> bool:
    try:
        with open(path, 'rb') as script:
            return COMPAT_MARKER in script.read(SCRIPT_HEAD_BYTES)
    except OSError:
        return False


def find_other_ros2(own_path: str, search_path: Optional[str] = None) -> Optional[str]:
    """Return the first ``ros2`` on ``search_path`` (default ``PATH``) that is not this tool."""
    own = os.path.realpath(own_path)
    directories = (os.environ.get('PATH', '') if search_path is None else search_path)
    for directory in directories.split(os.pathsep):
        candidate = os.path.join(directory or os.curdir, 'ros2')
        if not (os.path.isfile(candidate) and os.access(candidate, os.X_OK)):
            continue
        if os.path.realpath(candidate) == own or _is_compat_script(candidate):
            continue
        return candidate
    return None


def defer_to_other_ros2(argv: Sequence[str]) -> None:
    """Replace this process by a real ``ros2`` with the same arguments, if there is one."""
    other = find_other_ros2(sys.argv[0])
    if other is None:
        return
    sys.stdout.flush()
    sys.stderr.flush()
    try:
        os.execv(other, [other, *argv])
    except OSError as error:
        print(f"ros2cli_compat: cannot run the ros2 found at '{other}' ({error.strerror}); "
              'using the compatible one', file=sys.stderr)
