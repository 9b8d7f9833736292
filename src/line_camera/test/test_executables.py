"""The installed executables as separate processes: shutdown and bad settings."""

import signal
import subprocess

from geometry_msgs.msg import PointStamped, Twist
from line_follow_contract.launcher import find_executable
from line_follow_contract.testing import NodeProcess, spin_until
import pytest

START_TIMEOUT_S = 20.0


# A closed terminal (SIGHUP) stops a node as Ctrl-C does: killed by it, a node would leave its
# Fast DDS files behind and never send the zero Twist.
@pytest.mark.parametrize('stop_signal', [signal.SIGINT, signal.SIGHUP])
def test_vns_follower_answers_and_stops_the_robot_on_ctrl_c(ros_node, tmp_path, stop_signal):
    commands = []
    listener = ros_node.create_subscription(Twist, '/cmd_vel', commands.append, 10)
    errors = ros_node.create_publisher(PointStamped, '/line_camera/moment_error', 10)
    with NodeProcess('line_camera', 'vns_follower', log_dir=tmp_path) as follower:
        # Both ways matched: a command to a listener not yet matched would be lost.
        spin_until(ros_node, lambda: errors.get_subscription_count() > 0
                   and listener.get_publisher_count() > 0, START_TIMEOUT_S,
                   'vns_follower subscribed and publishing')
        msg = PointStamped()
        msg.header.stamp.sec = 1
        msg.point.x, msg.point.y, msg.point.z = 100.0, 340.0, 1.0
        errors.publish(msg)
        spin_until(ros_node, lambda: commands, 5.0, 'a command')
        assert (commands[0].linear.x, commands[0].angular.z) == (0.0, -0.5)
        follower.process.send_signal(stop_signal)
        assert follower.process.wait(timeout=5.0) == 0
        spin_until(ros_node, lambda: len(commands) == 2, 5.0, 'the zero Twist')
    assert (commands[1].linear.x, commands[1].angular.z) == (0.0, 0.0)
    assert 'Traceback' not in follower.log_path.read_text()


def test_line_camera_ends_cleanly_on_sigterm(ros_node, tmp_path):
    with NodeProcess('line_camera', 'line_camera', log_dir=tmp_path) as camera:
        spin_until(ros_node, lambda: ros_node.count_publishers('/line_error') > 0, START_TIMEOUT_S,
                   'line_camera started')
        camera.process.terminate()
        assert camera.wait(timeout=5.0) == 0
    assert 'Traceback' not in camera.log_path.read_text()


@pytest.mark.parametrize('package_executable, parameters, message', [
    ('vns_follower', {'mode': 'fast'}, "vns_follower: error: mode='fast' is not one of"),
    ('line_camera', {'threshold': 'adaptive'}, "line_camera: error: threshold='adaptive' is "
                                               'not one of otsu, fixed'),
    ('line_camera', {'queue_depth': 9}, 'line_camera: error: '),
    ('line_camera', {'roi_top': 0.9, 'roi_bottom': 0.2}, 'need roi_top < roi_bottom'),
])
def test_bad_settings_exit_1_with_one_clear_line(package_executable, parameters, message,
                                                 tmp_path):
    process = NodeProcess('line_camera', package_executable, parameters=parameters,
                          log_dir=tmp_path)
    assert process.wait(timeout=START_TIMEOUT_S) == 1
    process.stop()
    output = process.log_path.read_text()
    assert message in output and 'Traceback' not in output


@pytest.mark.parametrize('executable, parameter', [('line_camera', 'min_blob_area'),
                                                   ('vns_follower', 'dead_band_px')])
def test_help_lists_the_parameters_and_exits(executable, parameter):
    result = subprocess.run([str(find_executable('line_camera', executable)), '--help'],
                            capture_output=True, text=True, timeout=START_TIMEOUT_S)
    assert result.returncode == 0, result.stderr
    assert result.stdout.startswith(f'usage: {executable}')
    assert parameter in result.stdout
