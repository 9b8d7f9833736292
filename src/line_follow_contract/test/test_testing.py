"""The test isolation: a domain is never handed out twice, and what a module leaves is found."""

import fcntl
import mmap
import os
from pathlib import Path
import subprocess
import sys
import time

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


def _fastdds_files(shm_dir: Path, base: str, age_s: float = 60.0) -> list:
    files = [shm_dir / base, shm_dir / f'sem.{base}_mutex', shm_dir / f'{base}_el']
    for path in files:
        path.write_bytes(b'\0')
        os.utime(path, (time.time() - age_s,) * 2)
    return files


def test_shared_memory_files_nobody_holds_are_removed_and_the_rest_kept(tmp_path):
    orphan_port = _fastdds_files(tmp_path, 'fastrtps_port7661')
    orphan_segment = _fastdds_files(tmp_path, 'fastrtps_633622c768d5f5ae')
    orphan_segment[2].unlink()  # a killed process can leave a segment without its lock file
    locked = _fastdds_files(tmp_path, 'fastrtps_port7663')
    mapped = _fastdds_files(tmp_path, 'fastrtps_port7665')
    young = _fastdds_files(tmp_path, 'fastrtps_port7667', age_s=0.0)
    other = tmp_path / 'lttng-ust-wait-6'
    gone = subprocess.run([sys.executable, '-c', 'import os; print(os.getpid())'],
                          capture_output=True, text=True).stdout.strip()
    torch_of_ended, torch_of_live = (tmp_path / f'torch_{pid}_3503716122_0'
                                     for pid in (gone, os.getpid()))
    for path in (other, torch_of_ended, torch_of_live):
        path.write_bytes(b'')
        os.utime(path, (time.time() - 60.0,) * 2)
    lock_fd = os.open(locked[2], os.O_RDWR)
    fcntl.flock(lock_fd, fcntl.LOCK_EX)
    with mapped[0].open('rb') as mapped_file:
        view = mmap.mmap(mapped_file.fileno(), 1, access=mmap.ACCESS_READ)
    try:
        removed = testing.clean_stale_shm(tmp_path)
    finally:
        view.close()
        os.close(lock_fd)
    assert sorted(removed) == sorted(
        path.name for path in orphan_port + orphan_segment[:2] + [torch_of_ended])
    assert all(path.exists() for path in locked + mapped + young + [other, torch_of_live])
