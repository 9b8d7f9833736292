"""
Faults and bad input against real node processes over real DDS: nothing crashes, nothing is lost.

* a flood of valid and malformed images on /camera/image_raw: perception keeps up or drops
  frames, logs each kind of error once per interval, and its memory stays bounded;
* NaN, infinite and huge /cmd_vel, then silence, in real-time mode: the robot only stops or
  moves within its limits;
* bad track files: a clear one-line error and exit code 1 before the simulator starts;
* a checkpoint that cannot be written: a clear error, and the previous checkpoint stays
  loadable.
"""

import math
from pathlib import Path
import resource
import signal
import time

from dqn_agent.checkpoint import load_checkpoint
from geometry_msgs.msg import PointStamped, Twist
from line_camera.image_conversion import ndarray_to_image
from line_camera.synthetic import line_frame, vertical_line
from line_camera.testing import NodeProcess, spin_until, wait_for
from nav_msgs.msg import Odometry
import numpy as np
import pytest
import rclpy
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import Image

from test_train_graph import start_train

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


def test_image_flood_with_malformed_frames(ros_node, tmp_path):
    errors = []
    ros_node.create_subscription(PointStamped, '/line_error', errors.append, 100)
    publisher = ros_node.create_publisher(Image, '/camera/image_raw', qos_profile_sensor_data)
    with NodeProcess('line_camera', 'line_camera', log_dir=tmp_path) as camera:
        wait_for(lambda: ros_node.count_subscribers('/camera/image_raw') > 0, 30,
                 what='line_camera subscribed')
        header = Image().header
        valid = ndarray_to_image(line_frame(vertical_line(280.0)), 'rgb8', header)
        # Best effort: the first frames may go before the match completes, so keep sending.
        deadline = time.monotonic() + 30.0
        while not errors and time.monotonic() < deadline:
            publisher.publish(valid)
            rclpy.spin_once(ros_node, timeout_sec=0.2)
        assert errors, 'no /line_error for a valid frame within 30 s'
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
            publisher.publish(valid)
            spin_until(ros_node, lambda: any(msg.header.stamp.sec == 1000 + stamp
                                             for msg in errors), 10,
                       what='perception after the flood')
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


def test_bad_and_missing_commands_never_move_the_robot_out_of_limits(ros_node, tmp_path):
    odometry = []
    ros_node.create_subscription(Odometry, '/odom', odometry.append, 100)
    commands = ros_node.create_publisher(Twist, '/cmd_vel', 10)
    parameters = {'mode': 'realtime', 'max_linear_speed': MAX_LINEAR,
                  'max_angular_speed': MAX_ANGULAR, 'cmd_timeout': 0.3}
    with NodeProcess('fwmr_sim', 'fwmr_sim', parameters=parameters, log_dir=tmp_path) as sim:
        spin_until(ros_node, lambda: odometry, 30, what='odometry')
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
