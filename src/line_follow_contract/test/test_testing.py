"""The test isolation: a domain is never handed out twice, and what a module leaves is found."""

import os
from pathlib import Path
import subprocess
import sys

from line_follow_contract import testing


def test_a_process_never_gets_a_domain_it_has_used_before():
    first = testing.isolate_ros_graph()
    second = testing.isolate_ros_graph()
    third = testing.isolate_ros_graph()
    assert len({first, second, third, int(os.environ['ROS_DOMAIN_ID'])}) == 3
    assert os.environ['ROS_DOMAIN_ID'] == str(third)


def test_another_process_cannot_take_a_domain_this_one_holds():
    held = testing.isolate_ros_graph()
    probe = ('from line_follow_contract import testing\n'
             'taken = set()\n'
             'try:\n'
             '    while True:\n'
             '        taken.add(testing.allocate_domain_id())\n'
             'except RuntimeError:\n'
             f'    print(len(taken) > 0 and {held} not in taken)')
    result = subprocess.run([sys.executable, '-c', probe], capture_output=True, text=True,
                            timeout=30)
    assert result.stdout.strip() == 'True', result.stderr


def test_a_process_left_running_in_the_domain_is_found_and_killed():
    domain_id = testing.isolate_ros_graph()
    orphan = subprocess.Popen([sys.executable, '-c', 'import time; time.sleep(60)'])
    try:
        assert set(testing.leftover_processes(domain_id)) == {orphan.pid}
        testing.LEFTOVER_GRACE_S, grace = 0.2, testing.LEFTOVER_GRACE_S
        try:
            assert set(testing.reap_leftovers(domain_id)) == {orphan.pid}
        finally:
            testing.LEFTOVER_GRACE_S = grace
        assert orphan.wait(timeout=5) == -9
        assert testing.leftover_processes(domain_id) == {}
    finally:
        orphan.kill()
        orphan.wait()


def test_a_process_of_another_domain_is_not_a_leftover():
    other = subprocess.Popen([sys.executable, '-c', 'import time; time.sleep(60)'])
    try:
        testing.isolate_ros_graph()
        assert other.pid not in testing.leftover_processes(int(os.environ['ROS_DOMAIN_ID']))
    finally:
        other.kill()
        other.wait()


def test_the_multiprocessing_resource_tracker_is_not_a_leftover():
    from multiprocessing import resource_tracker

    domain_id = testing.isolate_ros_graph()
    tracker = resource_tracker.ResourceTracker()  # started now, so it carries the domain
    tracker.ensure_running()
    try:
        environ = Path(f'/proc/{tracker._pid}/environ')
        testing.wait_for(lambda: environ.read_bytes(), 5.0, what='the tracker has exec-ed')
        assert f'ROS_DOMAIN_ID={domain_id}'.encode() in environ.read_bytes().split(b'\0')
        assert tracker._pid not in testing.leftover_processes(domain_id)
    finally:
        os.close(tracker._fd)  # the tracker ends when its pipe closes
        os.waitpid(tracker._pid, 0)
