"""
Faults and bad input against real node processes over real DDS: nothing crashes, nothing is lost.

* a flood of valid and malformed images on /camera/image_raw: perception keeps up or drops
  frames, logs each kind of error once per interval, and its memory stays bounded;
* NaN, infinite and huge /cmd_vel, then silence, in real-time mode: the robot only stops or
  moves within its limits;
* bad track files: a clear one-line error and exit code 1 before the simulator starts, and a
  bad first training track is reported with its reason and leaves no checkpoint;
* a checkpoint that cannot be written: a clear error, and the previous checkpoint stays
  loadable; a run directory that cannot be made: one line, exit code 1;
* the learner process killed, SIGHUP or SIGTERM to train's process group: the run ends with
  one line naming the cause and a checkpoint of the step it reached, which resumes;
* state images of a wrong size or encoding: skipped, logged once per kind, the episode cut
  off, training goes on;
* a disk that fills under the monitor: one line per file, its CSV ends at a complete row, it
  runs on.
"""

import csv
import math
import os
from pathlib import Path
import resource
import signal
import time

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray
from dqn_agent.checkpoint import load_checkpoint
from geometry_msgs.msg import PointStamped, Twist
from line_camera.synthetic import line_frame, vertical_line
from line_follow_contract.image_conversion import ndarray_to_image
from line_follow_contract.testing import NodeProcess, spin_until, wait_for
from nav_msgs.msg import Odometry
import numpy as np
import pytest
import rclpy
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import Image

from test_train_graph import episode_rows, QUICK, start_train

MAX_LINEAR = 0.3
MAX_ANGULAR = 1.0


def resident_kib(pid: int) -> int:
    """Return the resident memory of a process in KiB."""
    for line in Path(f'/proc/{pid}/status').read_text().splitlines():
        if line.startswith('VmRSS:'):
            return int(line.split()[1])
    raise RuntimeError(f'no VmRSS for pid {pid}')


def malformed_images(header) -> list:
    """One image of each kind of malformation the camera may send."""
    valid = ndarray_to_image(line_frame(vertical_line(280.0)), 'rgb8', header)
    wrong_encoding = ndarray_to_image(line_frame(vertical_line(280.0)), 'rgb8', header)
    wrong_encoding.encoding = 'yuv422_yuy2'
    wrong_size = ndarray_to_image(line_frame(vertical_line(280.0)), 'rgb8', header)
    wrong_size.width = 640
    zero_size = Image(header=header, height=0, width=0, encoding='rgb8', step=0)
    truncated = ndarray_to_image(line_frame(vertical_line(280.0)), 'rgb8', header)
    truncated.data = bytes(valid.data[:1000])
    return [wrong_encoding, wrong_size, zero_size, truncated]


def send_until_measured(ros_node, publisher, image: Image, errors: list) -> None:
    """Publish ``image`` until a /line_error with its stamp arrives (best effort drops some)."""
    deadline = time.monotonic() + 30.0
    while not any(msg.header.stamp == image.header.stamp for msg in errors):
        assert time.monotonic() < deadline, f'no /line_error for the frame of {image.header.stamp}'
        publisher.publish(image)
        rclpy.spin_once(ros_node, timeout_sec=0.2)


def test_image_flood_with_malformed_frames(ros_node, tmp_path):
    errors = []
    ros_node.create_subscription(PointStamped, '/line_error', errors.append, 100)
    publisher = ros_node.create_publisher(Image, '/camera/image_raw', qos_profile_sensor_data)
    with NodeProcess('line_camera', 'line_camera', log_dir=tmp_path) as camera:
        wait_for(lambda: ros_node.count_subscribers('/camera/image_raw') > 0, 30,
                 what='line_camera subscribed')
        header = Image().header
        valid = ndarray_to_image(line_frame(vertical_line(280.0)), 'rgb8', header)
        send_until_measured(ros_node, publisher, valid, errors)
        memory_before = resident_kib(camera.pid)
        bad = malformed_images(header)
        sent, started = 0, time.monotonic()
        while time.monotonic() - started < 4.0:
            for message in (*bad, valid):
                message.header.stamp.nanosec = sent
                publisher.publish(message)
                sent += 1
            rclpy.spin_once(ros_node, timeout_sec=0.0)
        rate = sent / (time.monotonic() - started)
        received_during_flood = len(errors)
        errors.clear()
        time.sleep(0.5)
        for stamp in range(5):
            valid.header.stamp.sec = 1000 + stamp
            send_until_measured(ros_node, publisher, valid, errors)
        assert camera.is_running()
        memory_growth = resident_kib(camera.pid) - memory_before
        log = camera.output()
    assert rate > 200, f'the flood was only {rate:.0f} images/s'
    assert received_during_flood > 0
    assert abs(errors[-1].point.x - 40.0) < 5.0
    for kind in ('unsupported_encoding', 'data_size', 'zero_size'):
        mentions = log.count(kind)
        assert 1 <= mentions <= 3, f'{kind} logged {mentions} times:\n{log}'
    assert memory_growth < 50_000, f'resident memory grew by {memory_growth} KiB'


def wait_for_command_subscriber(ros_node, commands) -> None:
    """Spin until the simulator has matched ``commands``: a command sent before is lost."""
    spin_until(ros_node, lambda: commands.get_subscription_count() > 0, 30,
               what='the simulator subscribing to /cmd_vel')


def test_bad_and_missing_commands_never_move_the_robot_out_of_limits(ros_node, tmp_path):
    odometry = []
    ros_node.create_subscription(Odometry, '/odom', odometry.append, 100)
    commands = ros_node.create_publisher(Twist, '/cmd_vel', 10)
    parameters = {'mode': 'realtime', 'max_linear_speed': MAX_LINEAR,
                  'max_angular_speed': MAX_ANGULAR, 'cmd_timeout': 0.3}
    with NodeProcess('fwmr_sim', 'fwmr_sim', parameters=parameters, log_dir=tmp_path) as sim:
        spin_until(ros_node, lambda: odometry, 30, what='odometry')
        wait_for_command_subscriber(ros_node, commands)
        for value in (math.nan, math.inf, -math.inf, 1e308, -1e308, 5.0):
            deadline = time.monotonic() + 0.4
            while time.monotonic() < deadline:
                command = Twist()
                command.linear.x = value
                command.angular.z = value
                commands.publish(command)
                rclpy.spin_once(ros_node, timeout_sec=0.02)
        odometry.clear()
        spin_until(ros_node, lambda: len(odometry) > 20, 10, what='odometry after silence')
        assert sim.is_running()
        log = sim.output()
    twists = [msg.twist.twist for msg in odometry]
    for msg in odometry:
        pose = msg.pose.pose.position
        assert all(math.isfinite(v) for v in (pose.x, pose.y, pose.z))
    assert 'zero velocity' in log
    # silence (no command for longer than cmd_timeout) has stopped the robot
    assert abs(twists[-1].linear.x) < 0.02 and abs(twists[-1].angular.z) < 0.05


def test_commands_are_clipped_to_the_limits(ros_node, tmp_path):
    odometry = []
    ros_node.create_subscription(Odometry, '/odom', odometry.append, 100)
    commands = ros_node.create_publisher(Twist, '/cmd_vel', 10)
    parameters = {'mode': 'realtime', 'max_linear_speed': MAX_LINEAR,
                  'max_angular_speed': MAX_ANGULAR}
    with NodeProcess('fwmr_sim', 'fwmr_sim', parameters=parameters, log_dir=tmp_path):
        spin_until(ros_node, lambda: odometry, 30, what='odometry')
        wait_for_command_subscriber(ros_node, commands)
        for linear, angular in ((1e6, 0.0), (0.0, -1e6)):
            odometry.clear()
            deadline = time.monotonic() + 1.5
            while time.monotonic() < deadline:
                command = Twist()
                command.linear.x, command.angular.z = linear, angular
                commands.publish(command)
                rclpy.spin_once(ros_node, timeout_sec=0.02)
            speeds = [(msg.twist.twist.linear.x, msg.twist.twist.angular.z) for msg in odometry]
            assert max(abs(v) for v, _ in speeds) <= MAX_LINEAR * 1.15
            assert max(abs(w) for _, w in speeds) <= MAX_ANGULAR * 1.15


def _write_png_header(path: Path, width: int, height: int) -> None:
    """Write the start of a PNG whose header claims ``width`` x ``height`` pixels."""
    import struct
    import zlib

    ihdr = struct.pack('>IIBBBBB', width, height, 8, 0, 0, 0, 0)
    chunk = b'IHDR' + ihdr
    path.write_bytes(b'\x89PNG\r\n\x1a\n' + struct.pack('>I', len(ihdr)) + chunk
                     + struct.pack('>I', zlib.crc32(chunk)))


def _bad_track(tmp_path: Path, case: str) -> str:
    yaml_path = tmp_path / 'track.yaml'
    body = 'image: track.png\nresolution: 0.005\norigin: [0.0, 0.0, 0.0]\nstart: [0, 0, 0]\n'
    if case == 'missing':
        return str(tmp_path / 'no_such_track.yaml')
    if case == 'not_yaml':
        yaml_path.write_text('image: [unclosed\n  : : :\n')
    elif case == 'image_missing':
        yaml_path.write_text(body)
    elif case == 'bomb':
        yaml_path.write_text(body)
        _write_png_header(tmp_path / 'track.png', 100_000, 100_000)
    elif case == 'no_dark_pixels':
        import cv2

        yaml_path.write_text(body)
        cv2.imwrite(str(tmp_path / 'track.png'), np.full((200, 200), 255, np.uint8))
    return str(yaml_path)


@pytest.mark.parametrize('case', ['missing', 'not_yaml', 'image_missing', 'bomb',
                                  'no_dark_pixels'])
def test_bad_track_file_is_a_clear_error_before_the_simulator_starts(tmp_path, case):
    track = _bad_track(tmp_path, case)
    started = time.monotonic()
    sim = NodeProcess('fwmr_sim', 'fwmr_sim', parameters={'track': track}, log_dir=tmp_path)
    code = sim.wait(timeout=60)
    output = sim.output().strip()
    assert code == 1, output
    assert 'Traceback' not in output, output
    assert 'track' in output.splitlines()[-1].lower(), output
    assert time.monotonic() - started < 30


def _limit_file_size(limit_bytes: int):
    def apply():
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit_bytes, limit_bytes))
    return apply


def test_unwritable_checkpoint_keeps_the_previous_one(tmp_path):
    run_dir = tmp_path / 'run'
    with start_train(run_dir, 200) as first:
        assert first.wait(timeout=240) == 0, first.output()
    before = (run_dir / 'last.pt').read_bytes()
    # A file-size limit makes every write past 2 MB fail (EFBIG), as a full disk would: the
    # logs stay below it, the 7.6 MB checkpoint does not.
    blocked = start_train(run_dir, 400, '--resume', str(run_dir),
                          preexec=_limit_file_size(2 * 1024 * 1024))
    try:
        code = blocked.wait(timeout=240)
    finally:
        blocked.stop()
    output = blocked.output()
    assert code == 1, output
    assert 'cannot write checkpoint' in output, output
    assert (run_dir / 'last.pt').read_bytes() == before
    assert load_checkpoint(run_dir / 'last.pt')['agent']['steps'] == 200
    assert not list(run_dir.glob('*.tmp*'))


def _learner_pid(train_pid: int) -> int:
    """Return the pid of train's learner process (multiprocessing's spawned child)."""
    for task in Path(f'/proc/{train_pid}/task').iterdir():
        for child in (task / 'children').read_text().split():
            if b'spawn_main' in Path(f'/proc/{child}/cmdline').read_bytes():
                return int(child)
    raise AssertionError(f'train ({train_pid}) has no learner process')


def _train_until_learning(run_dir: Path) -> NodeProcess:
    """Start train with no periodic checkpoint (only the exit save); wait for updates."""
    train = start_train(run_dir, 100_000, checkpoint_interval=100_000)

    def learning() -> bool:
        rows = episode_rows(run_dir)
        return bool(rows) and int(rows[-1]['total_steps']) > QUICK['learning_starts'] + 8

    try:
        wait_for(lambda: learning() or not train.is_running(), 120, what='learning episodes')
        assert train.is_running(), train.output()
    except BaseException:
        train.stop()
        raise
    return train


def _exit_output(train: NodeProcess, expected_code: int) -> str:
    """Wait for train to end; check its exit code and that it printed no traceback."""
    code = train.wait(timeout=60)
    output = train.output()
    assert code == expected_code, output
    assert 'Traceback' not in output, output
    return output


def _exit_line(output: str) -> str:
    """Return train's last word: the line that says why it stopped and what it saved."""
    lines = [line for line in output.splitlines()
             if 'checkpoint saved' in line or 'no checkpoint written' in line]
    assert len(lines) == 1, output
    return lines[0]


def _assert_saved_within_an_episode(run_dir: Path, fault_step: int) -> dict:
    """Check that last.pt loads and holds the step the run reached; return its agent state."""
    saved = load_checkpoint(run_dir / 'last.pt')['agent']
    last_episode_end = int(episode_rows(run_dir)[-1]['total_steps'])
    assert fault_step <= last_episode_end <= saved['steps']
    assert saved['steps'] - last_episode_end <= QUICK['max_episode_steps']
    return saved


def test_a_killed_learner_ends_the_run_with_a_checkpoint_that_resumes(tmp_path):
    run_dir = tmp_path / 'run'
    with _train_until_learning(run_dir) as train:
        fault_step = int(episode_rows(run_dir)[-1]['total_steps'])
        os.kill(_learner_pid(train.pid), signal.SIGKILL)  # as the kernel's OOM killer does
        output = _exit_output(train, 1)
    line = _exit_line(output)
    assert line.startswith('the learner process ended unexpectedly (killed by SIGKILL); its '
                           'optimizer state and target network are lost'), line
    saved = _assert_saved_within_an_episode(run_dir, fault_step)
    assert 'killed by SIGKILL' in saved['learner_lost']

    with start_train(run_dir, saved['steps'] + 100, '--resume', str(run_dir)) as resumed:
        code = resumed.wait(timeout=240)
    assert code == 0, resumed.output()
    assert f'resumed at step {saved["steps"]}' in resumed.output()
    again = load_checkpoint(run_dir / 'last.pt')['agent']
    assert again['steps'] == saved['steps'] + 100 and 'learner_lost' not in again


@pytest.mark.parametrize('signum, expected_code, reason', [
    (signal.SIGHUP, 129, 'stopped by SIGHUP (the terminal or session closed)'),
    (signal.SIGTERM, 0, 'stopped by SIGTERM'),
])
def test_sighup_or_sigterm_to_the_process_group_saves_first(
        tmp_path, signum, expected_code, reason):
    run_dir = tmp_path / 'run'
    with _train_until_learning(run_dir) as train:
        fault_step = int(episode_rows(run_dir)[-1]['total_steps'])
        # The whole group, learner included, as a closed terminal, systemd or kill -- -PGID.
        os.killpg(train.pid, signum)
        output = _exit_output(train, expected_code)
    assert _exit_line(output).startswith(f'{reason}; checkpoint saved'), output
    saved = _assert_saved_within_an_episode(run_dir, fault_step)
    assert 'learner_lost' not in saved and saved['optimizer']['state']  # the learner lived


def test_state_images_of_a_wrong_kind_are_skipped_and_cut_the_episode_off(ros_node, tmp_path):
    run_dir = tmp_path / 'run'
    states = ros_node.create_publisher(Image, '/line_camera/state', qos_profile_sensor_data)
    errors = ros_node.create_publisher(PointStamped, '/line_error', 10)
    bad = {'wrong_size': ndarray_to_image(np.zeros((10, 10), np.uint8), 'mono8'),
           'wrong_encoding': ndarray_to_image(np.zeros((84, 84), np.uint16), 'mono16')}
    with _train_until_learning(run_dir) as train:
        wait_for(lambda: states.get_subscription_count() > 0
                 and errors.get_subscription_count() > 1, 30, what='train subscribed')
        episodes_before = len(episode_rows(run_dir))

        def cut_off() -> bool:
            return any(row['terminated'] == row['truncated'] == '0'
                       for row in episode_rows(run_dir)[episodes_before:])

        stamp = Time(sec=1_000_000)  # frames of their own, far ahead of the simulator's
        deadline = time.monotonic() + 60.0
        # Until one lands in an episode (not between two): best effort, and the run's row of
        # the cut-off episode can come a while after on a busy machine.
        while not cut_off() and time.monotonic() < deadline:
            for image in bad.values():  # the second of a kind is counted, not logged
                stamp.sec += 1
                image.header.stamp = stamp
                error = PointStamped()  # the /line_error that completes the frame
                error.header.stamp = stamp
                error.point.z = 1.0
                errors.publish(error)
                states.publish(image)
                time.sleep(0.3)
        assert cut_off(), train.output()
        episodes_after = len(episode_rows(run_dir))
        wait_for(lambda: len(episode_rows(run_dir)) >= episodes_after + 3
                 or not train.is_running(), 120, what='training on after the bad states')
        assert train.is_running(), train.output()
        train.interrupt()
        output = _exit_output(train, 0)
    for kind in bad:
        assert output.count(f'skipping bad frame ({kind})') == 1, output
    last_episode_end = int(episode_rows(run_dir)[-1]['total_steps'])
    assert load_checkpoint(run_dir / 'last.pt')['agent']['steps'] >= last_episode_end


def test_a_bad_first_track_is_reported_with_its_reason_and_leaves_no_checkpoint(tmp_path):
    track = _bad_track(tmp_path, 'no_dark_pixels')
    run_dir = tmp_path / 'run'
    with start_train(run_dir, 1000, train_tracks=[track]) as train:
        code = train.wait(timeout=120)
    output = train.output()
    assert code == 1, output
    line = _exit_line(output)
    assert "child process 'fwmr_sim' ended unexpectedly (exit code 1: fwmr_sim: error:" in line
    assert 'track.yaml' in line and 'its log:' in line, line
    assert line.endswith('nothing trained, no checkpoint written'), line
    # No step-0 last.pt: the same command, once the track is fixed, is not refused.
    assert not (run_dir / 'last.pt').exists()


@pytest.mark.parametrize('where', ['under_a_file', '/proc'])
def test_an_unusable_run_directory_is_one_line_and_exit_code_1(tmp_path, where):
    (tmp_path / 'file').write_text('')
    run_dir = tmp_path / 'file' / 'run' if where == 'under_a_file' else Path('/proc/no_run')
    train = NodeProcess('dqn_agent', 'train', ['--run-dir', str(run_dir), '--no-progress'],
                        log_dir=tmp_path / 'logs')
    code = train.wait(timeout=120)
    output = train.output().strip()
    assert code == 1, output
    assert 'Traceback' not in output, output
    assert output.splitlines()[-1].startswith(f'error: cannot use {run_dir} as the run '
                                              'directory: '), output


def test_a_full_disk_stops_the_monitor_csv_at_a_whole_row_and_the_monitor_runs_on(
        ros_node, tmp_path):
    path = tmp_path / 'monitor.csv'
    limit = 16 * 1024
    errors = ros_node.create_publisher(PointStamped, '/line_error', 100)
    images = ros_node.create_publisher(Image, '/camera/image_raw', qos_profile_sensor_data)
    diagnostics = []
    ros_node.create_subscription(DiagnosticArray, '/diagnostics', diagnostics.append, 10)
    parameters = {'csv_path': str(path), 'record_path': str(tmp_path / 'run.mcap'),
                  'publish_period': 0.2}
    failures = ('cannot write CSV', 'cannot write recording')
    # A file-size limit makes the write past it fail (EFBIG), as a full disk would.
    with NodeProcess('line_error_monitor', 'monitor', parameters=parameters, log_dir=tmp_path,
                     preexec=_limit_file_size(limit)) as monitor:
        wait_for(lambda: errors.get_subscription_count() > 0
                 and images.get_subscription_count() > 0, 30, what='monitor subscribed')
        message = PointStamped()
        message.point.x, message.point.y, message.point.z = 12.5, 252.5, 1.0
        image = ndarray_to_image(line_frame(vertical_line(280.0)), 'rgb8')
        step, deadline = 0, time.monotonic() + 60
        # Until both files reach the limit (a slow monitor may drop some of a burst).
        while (not all(failure in monitor.output() for failure in failures)
               and time.monotonic() < deadline):
            for _ in range(100):
                step += 1
                message.header.stamp = Time(sec=step // 10, nanosec=step % 10 * 100_000_000)
                errors.publish(message)
            images.publish(image)  # the recording's 1 MB chunks fill with frames
            rclpy.spin_once(ros_node, timeout_sec=0.05)
        diagnostics.clear()
        spin_until(ros_node, lambda: len(diagnostics) >= 2, 10, what='diagnostics after it')
        assert monitor.is_running()
        log = monitor.output()
    assert 'Traceback' not in log, log
    for failure in failures:
        assert log.count(failure) == 1, log
    data = path.read_bytes()
    assert 0 < len(data) <= limit and data.endswith(b'\r\n')
    rows = list(csv.reader(data.decode().splitlines()))
    assert len(rows) > 100 and all(len(row) == len(rows[0]) for row in rows)
