"""The drive node: parameters match drive.yaml, one greedy Twist per frame, clean errors."""

import math
from pathlib import Path
import subprocess
import sys
import time
from types import SimpleNamespace

from builtin_interfaces.msg import Time
from dqn_agent.config import DqnConfig
from dqn_agent.drive_node import DqnDriveNode, NODE_NAME, PARAMETERS
from dqn_agent.policy import GreedyPolicy
from dqn_agent.training import TrainingSession
from geometry_msgs.msg import PointStamped, Twist
from line_follow_contract.image_conversion import ndarray_to_image
from line_follow_contract.message_codecs import encode_line_error
from line_follow_contract.settings import load_parameter_file, parameter_defaults
from line_follow_contract.testing import NodeProcess, run_beside_a_simulator
import numpy as np
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import Image
from std_msgs.msg import Header
from std_srvs.srv import Trigger
import torch

CONFIG = Path(__file__).resolve().parent.parent / 'config' / 'drive.yaml'


@pytest.fixture(scope='module')
def checkpoint(tmp_path_factory) -> Path:
    """Return the path of a real (untrained) checkpoint."""
    run_dir = tmp_path_factory.mktemp('run')
    session = TrainingSession(DqnConfig(replay_capacity=1_000, learner='sync', frame_stack=2),
                              run_dir, tensorboard=False)
    path = session.save()
    session.close()
    return path


def test_yaml_equals_the_declared_defaults(context):
    assert load_parameter_file(CONFIG, NODE_NAME) == parameter_defaults(PARAMETERS)
    node = DqnDriveNode(context=context)
    try:
        for name, default in parameter_defaults(PARAMETERS).items():
            assert node.get_parameter(name).value == default
            assert node.describe_parameters([name])[0].description
        assert node.get_name() == 'dqn_drive'
        assert node.policy is None
    finally:
        node.destroy_node()


def state_message(values: np.ndarray, seconds: int) -> Image:
    """Return a mono8 84x84 state image stamped ``seconds``."""
    return ndarray_to_image(values, 'mono8', Header(stamp=Time(sec=seconds), frame_id='camera'))


def drive_with_helper(context, checkpoint: Path, helper_name: str, **parameters):
    """Return a drive node (no graph of its own), a helper node, their executor, the Twists."""
    node = DqnDriveNode(context=context, parameter_overrides=[
        rclpy.parameter.Parameter(name, value=value) for name, value in
        {'checkpoint': str(checkpoint), 'start_graph': False, **parameters}.items()])
    helper = rclpy.create_node(helper_name, context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    executor.add_node(helper)
    commands = []
    helper.create_subscription(Twist, '/cmd_vel', commands.append, 10)
    return node, helper, executor, commands


def test_answers_each_frame_once_with_the_greedy_command(context, checkpoint):
    node, helper, executor, commands = drive_with_helper(context, checkpoint,
                                                         'drive_test_helper')
    publisher = helper.create_publisher(Image, '/line_camera/state', qos_profile_sensor_data)
    reference = GreedyPolicy.from_checkpoint(checkpoint)
    rng = np.random.default_rng(0)
    frames = [rng.integers(0, 256, (84, 84), dtype=np.uint8) for _ in range(3)]
    try:
        wait_until(executor, lambda: publisher.get_subscription_count() > 0
                   and helper.count_publishers('/cmd_vel') > 0)
        expected = []
        for second, frame in enumerate(frames, start=1):
            expected.append(reference.command(frame))
            publisher.publish(state_message(frame, second))
            publisher.publish(state_message(frame, second))  # same stamp: no second answer
            wait_until(executor, lambda: len(commands) >= second)
        # a frame of another size is skipped, not fatal
        publisher.publish(ndarray_to_image(np.zeros((10, 12), np.uint8), 'mono8',
                                           Header(stamp=Time(sec=9))))
        spin_for(executor, 0.3)
        assert [(twist.linear.x, twist.angular.z) for twist in commands] == expected
        node.stop()
        wait_until(executor, lambda: len(commands) == len(frames) + 1)
        assert (commands[-1].linear.x, commands[-1].angular.z) == (0.0, 0.0)
    finally:
        executor.shutdown()
        node.destroy_node()
        helper.destroy_node()


def test_a_stall_resets_the_simulator_once_and_the_next_frame_is_answered(context, checkpoint):
    node, helper, executor, commands = drive_with_helper(context, checkpoint,
                                                         'drive_stall_helper', stall_timeout=1.0)
    resets = []

    def reset(request, response):
        resets.append(time.monotonic())
        response.success = True
        return response

    helper.create_service(Trigger, '/fwmr_sim/reset', reset)
    publisher = helper.create_publisher(Image, '/line_camera/state', qos_profile_sensor_data)
    frame = np.full((84, 84), 200, dtype=np.uint8)
    try:
        wait_until(executor, lambda: publisher.get_subscription_count() > 0
                   and helper.count_publishers('/cmd_vel') > 0
                   and node.reset_client.service_is_ready())
        publisher.publish(state_message(frame, 1))
        wait_until(executor, lambda: len(commands) == 1)
        answered = time.monotonic()
        wait_until(executor, lambda: resets)
        # Margins of several tenths of a second: a busy CI machine can hold a spin that long.
        assert resets[0] - answered >= 0.7
        spin_for(executor, 0.5)  # re-armed by the answer: no second reset yet
        assert len(resets) == 1 and len(commands) == 1  # a stall never re-sends a command
        publisher.publish(state_message(frame, 1))  # the reset forgot the last stamp
        wait_until(executor, lambda: len(commands) == 2)
    finally:
        executor.shutdown()
        node.destroy_node()
        helper.destroy_node()


def test_a_policy_with_state_marks_answers_each_state_and_line_error_pair_once(
        context, tmp_path):
    session = TrainingSession(DqnConfig(replay_capacity=1_000, learner='sync', state_marks=True),
                              tmp_path / 'run', tensorboard=False)
    marked_checkpoint = session.save()
    session.close()
    node, helper, executor, commands = drive_with_helper(context, marked_checkpoint,
                                                         'drive_marks_helper')
    states = helper.create_publisher(Image, '/line_camera/state', qos_profile_sensor_data)
    errors = helper.create_publisher(PointStamped, '/line_error', 10)
    reference = GreedyPolicy.from_checkpoint(marked_checkpoint)
    rng = np.random.default_rng(1)
    # (the line's error in px, NaN: lost; whether the state comes before the error)
    frames = [(-150.0, True), (math.nan, False), (math.nan, True), (20.0, False)]
    try:
        wait_until(executor, lambda: states.get_subscription_count() > 0
                   and errors.get_subscription_count() > 0
                   and helper.count_publishers('/cmd_vel') > 0)
        expected = []
        for second, (error, state_first) in enumerate(frames, start=1):
            frame = rng.integers(100, 256, (84, 84), dtype=np.uint8)
            seen = math.isfinite(error)
            expected.append(reference.command(frame, SimpleNamespace(seen=seen, error_px=error)))
            header = Header(stamp=Time(sec=second), frame_id='camera')
            messages = [(states, state_message(frame, second)),
                        (errors, encode_line_error(header, error, 240.0 + error, seen))]
            first, last = messages if state_first else messages[::-1]
            first[0].publish(first[1])
            spin_for(executor, 0.2)
            assert len(commands) == second - 1  # one half alone is not answered
            last[0].publish(last[1])
            wait_until(executor, lambda: len(commands) >= second)
        spin_for(executor, 0.3)
        assert [(twist.linear.x, twist.angular.z) for twist in commands] == expected
    finally:
        executor.shutdown()
        node.destroy_node()
        helper.destroy_node()


def wait_until(executor, condition, timeout: float = 10.0) -> None:
    """Spin ``executor`` until ``condition()`` or fail after ``timeout`` s."""
    deadline = time.monotonic() + timeout
    while not condition():
        assert time.monotonic() < deadline, 'timed out'
        executor.spin_once(timeout_sec=0.05)


def spin_for(executor, seconds: float) -> None:
    """Spin ``executor`` for ``seconds``."""
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)


@pytest.mark.parametrize('content, message', [
    (None, 'does not exist'),
    (b'not a checkpoint at all', 'cannot be read'),
    ('nan', "action 'F0.2' drives at nan m/s"),
])
def test_missing_corrupt_or_crafted_checkpoint_exits_1_with_a_clear_message(
        tmp_path, checkpoint, content, message):
    path = tmp_path / 'last.pt'
    if isinstance(content, bytes):
        path.write_bytes(content)
    elif content is not None:  # a loadable checkpoint whose forward action is no speed
        crafted = torch.load(checkpoint, weights_only=True)
        crafted['actions'][1][1] = float(content)
        torch.save(crafted, path)
    result = subprocess.run(
        [sys.executable, '-m', 'dqn_agent.drive_node', '--ros-args', '-p',
         f'checkpoint:={path}'], capture_output=True, text=True, timeout=60)
    assert result.returncode == 1
    assert message in result.stderr
    assert 'Traceback' not in result.stderr


def test_drive_executable_drives_then_stops_with_a_zero_twist(context, checkpoint, tmp_path):
    helper = rclpy.create_node('drive_process_helper', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(helper)
    commands = []
    helper.create_subscription(Twist, '/cmd_vel', commands.append, 10)
    publisher = helper.create_publisher(Image, '/line_camera/state', qos_profile_sensor_data)
    frame = np.full((84, 84), 200, dtype=np.uint8)
    with NodeProcess('dqn_agent', 'drive', log_dir=tmp_path,
                     parameters={'checkpoint': str(checkpoint), 'start_graph': False}) as drive:
        try:
            second = 0
            deadline = time.monotonic() + 30.0
            while not commands:
                assert time.monotonic() < deadline, drive.output()
                second += 1
                publisher.publish(state_message(frame, second))
                spin_for(executor, 0.2)
            spin_for(executor, 0.5)  # answers to frames still in flight
            answered = len(commands)
            assert all((twist.linear.x, twist.angular.z) != (0.0, 0.0) for twist in commands)
            drive.interrupt()
            assert drive.wait(timeout=30) == 0, drive.output()
            wait_until(executor, lambda: len(commands) > answered)
            twists = [(twist.linear.x, twist.angular.z) for twist in commands]
            assert twists[-1] == (0.0, 0.0), (twists, drive.output())
        finally:
            executor.shutdown()
            helper.destroy_node()


def test_drive_refuses_to_start_its_graph_beside_a_simulator_already_on_its_domain(
        checkpoint, tmp_path):
    code, output = run_beside_a_simulator(
        lambda: NodeProcess('dqn_agent', 'drive', log_dir=tmp_path / 'drive',
                            parameters={'checkpoint': str(checkpoint)}), tmp_path / 'other')
    assert code == 1, output
    assert 'error: /fwmr_sim already runs on ROS_DOMAIN_ID=' in output, output
    assert 'start_graph:=false' in output
    assert 'started fwmr_sim' not in output  # it started no graph of its own
