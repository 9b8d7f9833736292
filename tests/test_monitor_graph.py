"""The `monitor` executable as its own process, fed by a separate publisher process."""

import csv
import os
import signal
import subprocess
import sys

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from line_follow_contract.testing import NodeProcess, spin_until
import pytest

# A stand-alone process publishing a known sequence on /line_error and the ground truth:
# 10 frames, errors -90, -70, ..., 90 px with every fourth frame lost, progress 0.02 m per
# frame; then it spins until interrupted.
PUBLISHER = r"""
import math, sys, time
import rclpy
from geometry_msgs.msg import PointStamped
from rclpy.executors import ExternalShutdownException
from rclpy.qos import QoSProfile

rclpy.init()
node = rclpy.create_node('fake_line_camera')
qos = QoSProfile(depth=100)
errors = node.create_publisher(PointStamped, '/line_error', qos)
truth = node.create_publisher(PointStamped, '/ground_truth/track_error', qos)
deadline = time.monotonic() + 20.0
while errors.get_subscription_count() == 0 or truth.get_subscription_count() == 0:
    if time.monotonic() > deadline:
        sys.exit('the monitor never subscribed')
    time.sleep(0.05)
for step in range(10):
    stamp = node.get_clock().now().to_msg()
    gt = PointStamped()
    gt.header.stamp, gt.header.frame_id = stamp, 'track'
    gt.point.x, gt.point.y, gt.point.z = 0.01, 0.02 * (step + 1), 0.0
    truth.publish(gt)
    msg = PointStamped()
    msg.header.stamp, msg.header.frame_id = stamp, 'camera_optical_frame'
    lost = step % 4 == 3
    msg.point.x = math.nan if lost else -90.0 + 20.0 * step
    msg.point.y = math.nan if lost else 240.0
    msg.point.z = 0.0 if lost else 1.0
    errors.publish(msg)
    time.sleep(0.02)
print('published', flush=True)
try:
    rclpy.spin(node)
except (KeyboardInterrupt, ExternalShutdownException):
    pass
"""


@pytest.fixture
def publisher_process(tmp_path):
    log = open(tmp_path / 'publisher.log', 'wb')
    process = subprocess.Popen([sys.executable, '-c', PUBLISHER], stdout=log,
                               stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                               env={**os.environ, 'PYTHONUNBUFFERED': '1'})
    yield process
    process.send_signal(signal.SIGINT)
    try:
        process.wait(timeout=10.0)
    except subprocess.TimeoutExpired:
        process.kill()
        process.wait()
    log.close()


def _values(array):
    return {item.key: item.value for item in array.status[0].values}


def test_monitor_process_reports_a_publisher_process(ros_node, tmp_path, request):
    received = []
    ros_node.create_subscription(DiagnosticArray, '/diagnostics', received.append, 10)
    steps_csv = tmp_path / 'steps.csv'
    with NodeProcess('line_error_monitor', 'monitor', log_dir=tmp_path,
                     parameters={'publish_period': 0.2, 'csv_path': str(steps_csv)}) as monitor:
        spin_until(ros_node, lambda: received, 20.0, 'first /diagnostics from the monitor')
        assert _values(received[-1])['steps'] == '0'
        request.getfixturevalue('publisher_process')
        spin_until(ros_node, lambda: _values(received[-1])['steps'] == '10', 20.0,
                   '/diagnostics counting 10 steps')
        assert monitor.is_running(), monitor.output()
    assert monitor.process.returncode == 0, monitor.output()
    status = received[-1].status[0]
    values = _values(received[-1])
    lost_steps = [step for step in range(10) if step % 4 == 3]
    seen_errors = [-90.0 + 20.0 * step for step in range(10) if step not in lost_steps]
    assert status.name == 'line_error_monitor: tracking'
    assert status.hardware_id == 'sim'
    assert status.level == DiagnosticStatus.WARN  # 2 of 10 lost >= warn_lost_share 0.2
    assert values['lost_steps'] == str(len(lost_steps))
    assert float(values['mean_error_px']) == pytest.approx(
        sum(seen_errors) / len(seen_errors), rel=1e-5)
    assert float(values['max_abs_error_px']) == 90.0
    assert float(values['progress_m']) == pytest.approx(0.2)
    assert values['ground_truth_steps'] == '10'
    rows = list(csv.DictReader(steps_csv.open()))  # closed on SIGINT shutdown
    assert len(rows) == 10
    assert [index for index, row in enumerate(rows) if row['seen'] == '0'] == lost_steps


def test_monitor_process_rejects_an_unwritable_recording(tmp_path):
    not_a_directory = tmp_path / 'file.txt'
    not_a_directory.write_text('')
    process = NodeProcess('line_error_monitor', 'monitor', log_dir=tmp_path,
                          parameters={'record_path': str(not_a_directory / 'run.mcap')})
    try:
        code = process.wait(timeout=30.0)
    finally:
        process.stop()
    output = process.log_path.read_text()
    assert code == 1, output
    assert 'Traceback' not in output
    lines = output.strip().splitlines()
    assert len(lines) == 1, output
    assert lines[0].startswith(
        f'line_error_monitor: error: cannot create recording {not_a_directory}/run.mcap: ')
