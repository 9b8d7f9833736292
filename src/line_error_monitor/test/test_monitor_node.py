"""The monitor node in-process over real DDS: diagnostics, CSV, MCAP, parameters, sim time."""

import csv
import math
import os
from pathlib import Path
import subprocess
import sys

from ament_index_python.packages import get_package_share_directory
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PointStamped, Twist
from line_error_monitor.monitor_node import (LineErrorMonitorNode, MonitorSetupError, PARAMETERS,
                                             STATUS_NAME)
from line_follow_contract.settings import load_parameter_file, parameter_defaults
from line_follow_contract.testing import parameter_overrides, PeerGraph
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from nav_msgs.msg import Odometry
import pytest
from rclpy.exceptions import ParameterException
from rclpy.parameter import Parameter
from rclpy.qos import qos_profile_sensor_data, QoSProfile
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Image

STEP_QOS = QoSProfile(depth=100)

# rclpy's default context is up for the whole module (see conftest.py).
pytestmark = pytest.mark.usefixtures('rclpy_per_module')


class Graph(PeerGraph):
    """The monitor under test plus a node that feeds it and listens to /diagnostics."""

    def __init__(self, **parameters):
        self.monitor = LineErrorMonitorNode(parameter_overrides=parameter_overrides(parameters))
        super().__init__(self.monitor, 'monitor_test_peer')
        self.line_error = self.peer.create_publisher(PointStamped, '/line_error', STEP_QOS)
        self.ground_truth = self.peer.create_publisher(
            PointStamped, '/ground_truth/track_error', STEP_QOS)
        self.diagnostics = []
        self.peer.create_subscription(DiagnosticArray, '/diagnostics', self.diagnostics.append,
                                      10)
        self.spin_until(lambda: (self.line_error.get_subscription_count() > 0
                                 and self.peer.count_publishers('/diagnostics') > 0),
                        'discovery')

    def send(self, stamp_s, error_px, seen=True, ground_truth=None):
        stamp = Time(sec=int(stamp_s), nanosec=int(round((stamp_s % 1) * 1e9)))
        if ground_truth is not None:
            truth = PointStamped()
            truth.header.stamp = stamp
            truth.header.frame_id = 'track'
            truth.point.x, truth.point.y, truth.point.z = ground_truth
            self.ground_truth.publish(truth)
        msg = PointStamped()
        msg.header.stamp = stamp
        msg.header.frame_id = 'camera_optical_frame'
        msg.point.x = error_px if seen else math.nan
        msg.point.y = 240.0 if seen else math.nan
        msg.point.z = 1.0 if seen else 0.0
        self.line_error.publish(msg)

    def latest_values(self):
        status = self.diagnostics[-1].status[0]
        return status, {item.key: item.value for item in status.values}

    def wait_for_steps(self, steps):
        def reached():
            return (self.diagnostics
                    and self.latest_values()[1]['steps'] == str(steps))
        self.spin_until(reached, f'/diagnostics reporting {steps} steps')
        return self.latest_values()

    def stop_monitor(self):
        """Destroy the monitor (closing its files), keeping the peer."""
        if self.monitor is not None:
            self.executor.remove_node(self.monitor)
            self.monitor.destroy_node()
            self.monitor = None

    def close(self):
        self.stop_monitor()
        super().close()


@pytest.fixture
def graph_factory():
    graphs = []

    def make(**parameters):
        graphs.append(Graph(**parameters))
        return graphs[-1]

    yield make
    for graph in graphs:
        graph.close()


def test_yaml_defaults_match_declared_parameters():
    path = Path(get_package_share_directory('line_error_monitor')) / 'config' / 'monitor.yaml'
    from_yaml = load_parameter_file(path, 'line_error_monitor')
    node = LineErrorMonitorNode()
    try:
        declared = {name: node.get_parameter(name).value for name in PARAMETERS}
        for name in PARAMETERS:
            assert node.describe_parameter(name).description, name
    finally:
        node.destroy_node()
    assert from_yaml == declared == parameter_defaults(PARAMETERS)


def test_diagnostics_report_the_statistics(graph_factory):
    graph = graph_factory(publish_period=0.1, warn_lost_share=0.3)
    errors = [20.0, -40.0, 100.0, None, 250.0]  # None: line lost
    for step, error in enumerate(errors):
        graph.send(1.0 + 0.1 * step, error or 0.0, seen=error is not None,
                   ground_truth=(0.01 * (step + 1), 0.02 * (step + 1), 0.0))
    status, values = graph.wait_for_steps(len(errors))
    assert status.name == STATUS_NAME
    assert status.hardware_id == 'sim'
    assert status.level == DiagnosticStatus.OK
    assert list(values)[:3] == ['progress_m', 'laps', 'moving_share']
    assert float(values['progress_m']) == pytest.approx(0.10)
    assert float(values['moving_share']) == pytest.approx(1.0)
    assert values['lost_steps'] == '1'
    assert float(values['mean_error_px']) == pytest.approx(330.0 / 4, rel=1e-5)
    mse = (400 + 1600 + 10000 + 62500) / 4
    assert float(values['mse_px2']) == pytest.approx(mse, rel=1e-5)
    assert float(values['mse_m2']) == pytest.approx(mse / 3779.52 ** 2, rel=1e-5)
    assert float(values['within_100px_share']) == pytest.approx(3 / 5, rel=1e-5)
    assert values['ground_truth_steps'] == '5'
    assert float(values['cross_track_max_abs_m']) == pytest.approx(0.05)


def test_works_without_ground_truth_and_flags_lost_line(graph_factory):
    graph = graph_factory(publish_period=0.1, warn_lost_share=0.2, error_lost_share=0.5)
    for step in range(4):
        graph.send(2.0 + 0.1 * step, 10.0, seen=step == 0)
    status, values = graph.wait_for_steps(4)
    assert status.level == DiagnosticStatus.ERROR
    assert 'lost' in status.message
    assert values['ground_truth_steps'] == '0'
    assert values['progress_m'] == '0'


def test_no_data_is_a_warning(graph_factory):
    graph = graph_factory(publish_period=0.05)
    graph.spin_until(lambda: graph.diagnostics, 'first /diagnostics')
    status, values = graph.latest_values()
    assert status.level == DiagnosticStatus.WARN
    assert values['steps'] == '0'


def test_parked_robot_is_a_warning(graph_factory):
    graph = graph_factory(publish_period=0.1, warn_moving_share=0.5)
    for step in range(5):
        graph.send(3.0 + 0.1 * step, 0.0, ground_truth=(0.0, 0.0, 0.0))
    status, values = graph.wait_for_steps(5)
    assert status.level == DiagnosticStatus.WARN
    assert values['mse_px2'] == '0'
    assert values['moving_share'] == '0'


def test_episode_restart_resets_when_asked(graph_factory):
    graph = graph_factory(publish_period=0.1, reset_on_episode=True)
    for step in range(6):
        graph.send(4.0 + 0.1 * step, 50.0, ground_truth=(0.0, 2.0 + 0.02 * step, 0.0))
    graph.wait_for_steps(6)
    for step in range(2):  # the reset: progress back near 0
        graph.send(5.0 + 0.1 * step, -10.0, ground_truth=(0.0, 0.02 * step, 0.0))
    status, values = graph.wait_for_steps(2)
    assert values['episode'] == '2'
    assert float(values['mean_error_px']) == pytest.approx(-10.0)


def test_csv_logs(graph_factory, tmp_path):
    steps_path, summary_path = tmp_path / 'steps.csv', tmp_path / 'summary.csv'
    graph = graph_factory(publish_period=0.1, csv_path=str(steps_path),
                          summary_csv_path=str(summary_path))
    graph.send(6.0, 12.5, ground_truth=(0.01, 0.02, 0.0))
    graph.send(6.1, 0.0, seen=False, ground_truth=(0.02, 0.04, 0.0))
    graph.wait_for_steps(2)
    graph.monitor.publish_diagnostics()
    rows = list(csv.DictReader(steps_path.open()))
    assert [row['seen'] for row in rows] == ['1', '0']
    assert float(rows[0]['error_px']) == 12.5 and rows[1]['error_px'] == 'nan'
    assert float(rows[1]['progress_m']) == pytest.approx(0.04)
    assert float(rows[1]['stamp_s']) == pytest.approx(6.1)
    summaries = list(csv.DictReader(summary_path.open()))
    assert summaries[-1]['steps'] == '2'
    assert summaries[-1]['level'] == '2'  # ERROR: half the steps lost
    assert float(summaries[-1]['progress_m']) == pytest.approx(0.04)


def test_mcap_recording_reads_back(graph_factory, tmp_path):
    path = tmp_path / 'run.mcap'
    graph = graph_factory(publish_period=0.1, record_path=str(path))
    peer = graph.peer
    image_pub = peer.create_publisher(Image, '/camera/image_raw', qos_profile_sensor_data)
    cmd_pub = peer.create_publisher(Twist, '/cmd_vel', 10)
    odom_pub = peer.create_publisher(Odometry, '/odom', 10)
    graph.spin_until(lambda: all(pub.get_subscription_count() > 0
                                 for pub in (image_pub, cmd_pub, odom_pub)), 'recorder')
    image = Image(height=360, width=480, encoding='rgb8', step=480 * 3)
    image.data = bytes(range(256)) * (360 * 480 * 3 // 256)
    image.header.frame_id = 'camera_optical_frame'
    for step in range(3):
        image.header.stamp = Time(sec=7, nanosec=step * 100_000_000)
        image_pub.publish(image)
        cmd_pub.publish(Twist())
        odom = Odometry()
        odom.pose.pose.position.x = 1.0 + step
        odom_pub.publish(odom)
        graph.send(7.0 + 0.1 * step, 5.0 * step, ground_truth=(0.0, 0.02 * step, 0.0))
        # images are best effort: let each one through before the next
        graph.spin_until(lambda: graph.monitor.recorder.message_count >= 5 * (step + 1),
                         f'recording of step {step}')
    graph.stop_monitor()  # closes the file

    by_topic = {}
    with path.open('rb') as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == 'ros2'
        for schema, channel, _, decoded in reader.iter_decoded_messages():
            by_topic.setdefault(channel.topic, []).append((schema, decoded))
    assert {topic: len(items) for topic, items in by_topic.items()} == {
        '/camera/image_raw': 3, '/line_error': 3, '/cmd_vel': 3, '/odom': 3,
        '/ground_truth/track_error': 3}
    schema = by_topic['/line_error'][0][0]
    assert (schema.name, schema.encoding) == ('geometry_msgs/msg/PointStamped', 'ros2msg')
    assert [msg.point.x for _, msg in by_topic['/line_error']] == [0.0, 5.0, 10.0]
    assert [msg.pose.pose.position.x for _, msg in by_topic['/odom']] == [1.0, 2.0, 3.0]
    decoded_image = by_topic['/camera/image_raw'][2][1]
    assert (decoded_image.width, decoded_image.height, decoded_image.encoding) == (
        480, 360, 'rgb8')
    assert bytes(decoded_image.data) == bytes(image.data)
    assert decoded_image.header.stamp.nanosec == 200_000_000


def test_sim_time_stamps_the_diagnostics(graph_factory):
    graph = graph_factory(publish_period=0.5, use_sim_time=True)
    clock_pub = graph.peer.create_publisher(Clock, '/clock', 10)
    graph.spin_until(lambda: clock_pub.get_subscription_count() > 0, '/clock subscription')
    sim_seconds = 1000
    # The timer runs on sim time: only the clock advancing fires it.
    while not graph.diagnostics:
        sim_seconds += 1
        clock_pub.publish(Clock(clock=Time(sec=sim_seconds)))
        for _ in range(5):
            graph.executor.spin_once(timeout_sec=0.01)
        assert sim_seconds < 1100, 'no /diagnostics on sim time'
    assert 1000 < graph.diagnostics[-1].header.stamp.sec <= sim_seconds


def test_unwritable_output_is_a_setup_error(tmp_path):
    steps_csv = tmp_path / 'steps.csv'
    with pytest.raises(MonitorSetupError, match='cannot create recording'):
        LineErrorMonitorNode(parameter_overrides=[
            Parameter('csv_path', value=str(steps_csv)),
            Parameter('record_path', value=str(steps_csv / 'run.mcap'))])
    with pytest.raises(ValueError, match='warn_lost_share must not exceed error_lost_share'):
        LineErrorMonitorNode(parameter_overrides=[Parameter('warn_lost_share', value=0.9)])


@pytest.mark.parametrize('source', ['-p', '--params-file'])
def test_main_exits_1_with_one_line_on_bad_parameters(tmp_path, source):
    bad_path = f'{tmp_path}/missing/steps.csv'
    if source == '-p':
        arguments = ['-p', f'csv_path:={bad_path}']
    else:
        params = tmp_path / 'monitor.yaml'
        params.write_text(f"line_error_monitor:\n  ros__parameters:\n    csv_path: '{bad_path}'\n")
        arguments = ['--params-file', str(params)]
    result = subprocess.run(
        [sys.executable, '-m', 'line_error_monitor.monitor_node', '--ros-args', *arguments],
        capture_output=True, text=True, timeout=30, env=dict(os.environ))
    assert result.returncode == 1
    assert result.stderr.strip().splitlines() == [
        f'line_error_monitor: error: cannot write CSV {bad_path}: No such file or directory']


def test_out_of_range_parameter_is_refused():
    with pytest.raises(ParameterException):
        LineErrorMonitorNode(parameter_overrides=[Parameter('publish_period', value=0.0)])
