"""
The ``fwmr_sim`` executable as its own process over real DDS, driven like a controller would.

Lockstep: one new frame per command, stamps strictly increasing by ``control_period``, never an
older frame after a newer one; the reset service answers after the new episode's first frame
(stamp and pose restart); with no command the last frame comes again with the same stamp; Ctrl-C
ends the node cleanly.
"""

import time

from geometry_msgs.msg import PointStamped, Twist, Vector3
from line_follow_contract.message_codecs import stamp_to_ns
from line_follow_contract.testing import NodeProcess, spin_until
from nav_msgs.msg import Odometry
import pytest
from rcl_interfaces.srv import SetParameters
import rclpy
from rclpy.parameter import Parameter
from rclpy.qos import qos_profile_sensor_data, QoSProfile
from sensor_msgs.msg import Image
from std_srvs.srv import Trigger

CONTROL_PERIOD = 0.1
REPUBLISH_PERIOD = 0.3
STEP_QOS = QoSProfile(depth=10)


def stamp_ns(msg) -> int:
    return stamp_to_ns(msg.header.stamp)


class Controller:
    """A stand-in controller: answers frames with Twists and records what the simulator says."""

    def __init__(self, node):
        self.node = node
        self.frames, self.odometry, self.ground_truth = [], [], []
        node.create_subscription(Image, '/camera/image_raw', self.frames.append,
                                 qos_profile_sensor_data)
        node.create_subscription(Odometry, '/odom', self.odometry.append, STEP_QOS)
        node.create_subscription(PointStamped, '/ground_truth/track_error',
                                 self.ground_truth.append, STEP_QOS)
        self.cmd_vel = node.create_publisher(Twist, '/cmd_vel', STEP_QOS)
        self.reset_client = node.create_client(Trigger, '/fwmr_sim/reset')

    def last_stamp(self) -> int:
        return stamp_ns(self.frames[-1])

    def wait_for_frame(self, timeout=20.0):
        spin_until(self.node, lambda: self.frames and self.cmd_vel.get_subscription_count() > 0
                   and self.odometry and self.ground_truth, timeout,
                   'the first frame, its odometry and ground truth, the /cmd_vel subscription')

    def step(self, linear_x, angular_z) -> Image:
        """Answer the last frame with a command; return the next new frame."""
        last = self.last_stamp()
        self.cmd_vel.publish(Twist(linear=Vector3(x=linear_x), angular=Vector3(z=angular_z)))
        spin_until(self.node, lambda: self.last_stamp() != last, 5.0, 'a new frame')
        return self.frames[-1]


@pytest.fixture(scope='module', autouse=True)
def ros_context():
    rclpy.init()
    yield
    rclpy.try_shutdown()


@pytest.fixture
def simulator(tmp_path):
    process = NodeProcess('fwmr_sim', 'fwmr_sim', log_dir=tmp_path, parameters={
        'control_period': CONTROL_PERIOD, 'lockstep_republish_period': REPUBLISH_PERIOD})
    yield process
    process.stop()


@pytest.fixture
def controller(simulator):
    node = rclpy.create_node('sim_graph_controller')
    controller = Controller(node)
    controller.wait_for_frame()
    yield controller
    node.destroy_node()


def distinct_stamps(frames):
    """Stamps in arrival order with consecutive repeats (republished frames) removed."""
    stamps = []
    for frame in frames:
        if not stamps or stamp_ns(frame) != stamps[-1]:
            stamps.append(stamp_ns(frame))
    return stamps


def test_lockstep_gives_one_new_frame_per_command_never_a_stale_one(controller):
    first = len(controller.frames) - 1
    commands = [(0.2, 0.0), (0.2, 0.3), (0.0, -0.5), (0.2, 0.0)] * 10
    for index, command in enumerate(commands, start=1):
        frame = controller.step(*command)
        assert stamp_ns(frame) == round(index * CONTROL_PERIOD * 1e9)
        # Every frame's odometry and ground truth carry its stamp (they follow the frame).
        # Waited for frame by frame: a reliable topic keeps only its last 10 messages for a
        # reader that acknowledges late (a loaded machine), so a burst could lose one.
        spin_until(controller.node, lambda: stamp_ns(controller.ground_truth[-1]) == stamp_ns(
            frame) and stamp_ns(controller.odometry[-1]) == stamp_ns(frame), 5.0,
            'the ground truth and odometry of the frame')
    stamps = distinct_stamps(controller.frames[first:])
    assert stamps == [round(k * CONTROL_PERIOD * 1e9) for k in range(len(commands) + 1)]
    assert set(stamps) <= {stamp_ns(msg) for msg in controller.odometry}
    assert set(stamps) <= {stamp_ns(msg) for msg in controller.ground_truth}
    assert controller.ground_truth[-1].point.y > 0.3


def test_reset_mid_episode_restarts_pose_and_keeps_time_increasing(controller):
    for _ in range(5):
        controller.step(0.2, 0.2)
    moved = controller.odometry[-1].pose.pose.position
    future = controller.reset_client.call_async(Trigger.Request())
    spin_until(controller.node, future.done, 10.0, 'the reset answer')
    assert future.result().success and 'episode 2' in future.result().message
    # The new episode's first frame was published before the answer, one period after the
    # last one (stamps never go back, so no frame is ever mistaken for an older one).
    first = round(6 * CONTROL_PERIOD * 1e9)
    spin_until(controller.node, lambda: controller.last_stamp() == first, 2.0,
               'the first frame of episode 2')
    spin_until(controller.node, lambda: stamp_ns(controller.odometry[-1]) == first, 2.0,
               'the odometry of that frame')
    start = controller.odometry[-1].pose.pose.position
    assert abs(start.x - moved.x) + abs(start.y - moved.y) > 0.05
    assert stamp_ns(controller.step(0.2, 0.0)) == round(7 * CONTROL_PERIOD * 1e9)
    assert controller.ground_truth[-1].point.y < 0.05


def test_track_seed_and_start_change_at_the_next_reset(controller):
    parameters = controller.node.create_client(SetParameters, '/fwmr_sim/set_parameters')
    assert parameters.wait_for_service(timeout_sec=10.0)
    request = SetParameters.Request(parameters=[
        Parameter('track', value='oval').to_parameter_msg(),
        Parameter('seed', value=7).to_parameter_msg(),
        Parameter('reset_pose', value='random').to_parameter_msg()])
    future = parameters.call_async(request)
    spin_until(controller.node, future.done, 10.0, 'the parameter answer')
    assert all(result.successful for result in future.result().results)
    future = controller.reset_client.call_async(Trigger.Request())
    spin_until(controller.node, future.done, 10.0, 'the reset answer')
    assert "'oval'" in future.result().message and 'random' in future.result().message

    bad = SetParameters.Request(parameters=[
        Parameter('track', value='no_such_track').to_parameter_msg()])
    future = parameters.call_async(bad)
    spin_until(controller.node, future.done, 10.0, 'the parameter answer')
    result = future.result().results[0]
    assert not result.successful and 'no_such_track' in result.reason


def test_idle_lockstep_republishes_the_last_frame_with_its_stamp(controller):
    controller.step(0.1, 0.0)
    count = len(controller.frames)
    deadline = time.monotonic() + 4.0 * REPUBLISH_PERIOD
    while time.monotonic() < deadline:
        rclpy.spin_once(controller.node, timeout_sec=0.05)
    repeats = controller.frames[count - 1:]
    assert len(repeats) >= 3
    assert {stamp_ns(frame) for frame in repeats} == {round(CONTROL_PERIOD * 1e9)}


def test_ctrl_c_stops_the_node_cleanly(simulator, controller):
    assert simulator.stop() == 0
    assert 'Traceback' not in simulator.output()
