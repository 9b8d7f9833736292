"""The exit timer that bounds a command's teardown, in processes of their own."""

import subprocess
import sys

ARM = 'from ros2cli_compat.api.exit_timer import exit_after; print(exit_after({}, 7), flush=True)'
# ctypes.PyDLL keeps the GIL during the call, as rclpy does while it destroys a node.
HOLD_THE_GIL = 'import ctypes; ctypes.PyDLL(None).sleep(60)'
RUN_TIMEOUT_S = 30.0


def run_python(*statements: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, '-c', '; '.join(statements)], capture_output=True,
                          text=True, timeout=RUN_TIMEOUT_S)


def test_the_timer_ends_a_process_stuck_in_c_code_that_holds_the_gil():
    result = run_python(ARM.format(0.5), HOLD_THE_GIL)
    assert (result.stdout, result.stderr, result.returncode) == ('True\n', '', 7)


def test_a_process_that_ends_first_keeps_its_own_exit_status():
    result = run_python(ARM.format(60), 'import sys', 'sys.exit(3)')
    assert (result.stdout, result.returncode) == ('True\n', 3)
