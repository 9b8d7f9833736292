"""The node runtime: the bounded teardown and the throttled log of bad input."""

import subprocess
import sys
import time

from line_follow_contract.runtime import TEARDOWN_TIMEOUT_S, ThrottledErrorLog
import pytest

# A node whose teardown hangs as Fast DDS's participant deletion sometimes does: in C code that
# keeps the GIL.
END_NODE = """
import ctypes
import rclpy
from line_follow_contract.runtime import end_node
rclpy.init()
node = rclpy.create_node('teardown_check')
if {hang}:
    node.destroy_node = lambda: ctypes.PyDLL(None).sleep(60)
end_node(node)
print('ended', flush=True)
"""


@pytest.mark.parametrize('hang', [False, True])
def test_end_node_bounds_a_hanging_teardown(hang):
    started = time.monotonic()
    result = subprocess.run([sys.executable, '-c', END_NODE.format(hang=hang)],
                            capture_output=True, text=True, timeout=30)
    if hang:
        assert result.returncode == 1
        assert result.stdout == ''
        assert 'Timeout' in result.stderr and 'end_node' in result.stderr
        assert time.monotonic() - started >= TEARDOWN_TIMEOUT_S
    else:
        assert (result.returncode, result.stdout, result.stderr) == (0, 'ended\n', '')


def test_throttled_error_log_logs_each_kind_once_per_interval():
    lines, now = [], [100.0]
    log = ThrottledErrorLog(lines.append, interval=5.0, clock=lambda: now[0])
    log.report('data_size', 'short 1')
    for index in range(50):
        now[0] += 0.01
        log.report('data_size', f'short {index + 2}')
        log.report('zero_size', 'empty')
    assert lines == ['skipping bad frame (data_size): short 1',
                     'skipping bad frame (zero_size): empty']
    now[0] = 105.2
    log.report('data_size', 'short 52')
    assert len(lines) == 3
    assert lines[2].startswith('skipped 51 bad frame(s) (data_size) in the last 5.2 s')
    assert lines[2].endswith('latest: short 52')
    now[0] = 105.3
    log.report('data_size', 'short 53')
    assert len(lines) == 3
