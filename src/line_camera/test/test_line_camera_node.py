"""LineCameraNode in-process over real DDS: frames in, error, state and debug image out."""

import math
import time

from geometry_msgs.msg import PointStamped
from line_camera.line_camera_node import LineCameraNode
from line_camera.perception import PerceptionConfig, preprocess_state
from line_camera.synthetic import line_frame, vertical_line
from line_follow_contract.image_conversion import image_to_ndarray, ndarray_to_image
import numpy as np
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import Image
from std_msgs.msg import Header

TIMEOUT_S = 10.0
# The setpoint's quantisation at the default work resolution (see test_perception).
TOLERANCE_PX = PerceptionConfig().downscale / 2.0


class Graph:
    """A LineCameraNode and a peer node that feeds it frames and records what it publishes."""

    def __init__(self, overrides=()):
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = LineCameraNode(context=self.context, parameter_overrides=list(overrides))
        self.peer = rclpy.create_node('line_camera_test_peer', context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.executor.add_node(self.peer)
        self.received = {'/line_error': [], '/line_camera/moment_error': [],
                         '/line_camera/state': []}
        for topic in ('/line_error', '/line_camera/moment_error'):
            self.peer.create_subscription(PointStamped, topic, self.received[topic].append, 10)
        self.peer.create_subscription(Image, '/line_camera/state',
                                      self.received['/line_camera/state'].append,
                                      qos_profile_sensor_data)
        self.images = self.peer.create_publisher(Image, '/camera/image_raw',
                                                 qos_profile_sensor_data)
        self.spin_until(lambda: self.images.get_subscription_count() > 0, 'node subscribed')
        self.spin_until(lambda: all(self.node.count_subscribers(topic) > 0
                                    for topic in self.received), 'peer subscribed')

    def spin_until(self, condition, what):
        """Spin both nodes until ``condition`` holds."""
        deadline = time.monotonic() + TIMEOUT_S
        while not condition():
            if time.monotonic() > deadline:
                raise TimeoutError(what)
            self.executor.spin_once(timeout_sec=0.02)

    def send_until_answered(self, msg: Image, answered) -> None:
        """Publish ``msg`` (best effort) every 0.5 s until ``answered()``."""
        deadline = time.monotonic() + TIMEOUT_S
        while not answered():
            if time.monotonic() > deadline:
                raise TimeoutError('no answer to the frame')
            self.images.publish(msg)
            resend = time.monotonic() + 0.5
            while not answered() and time.monotonic() < resend:
                self.executor.spin_once(timeout_sec=0.02)

    def close(self):
        """Destroy both nodes and the context."""
        self.executor.shutdown()
        self.node.destroy_node()
        self.peer.destroy_node()
        rclpy.shutdown(context=self.context)


@pytest.fixture
def graph():
    """Yield a running two-node graph in a context of its own."""
    running = Graph()
    yield running
    running.close()


def frame_message(frame: np.ndarray, sec: int, frame_id: str = 'camera_optical') -> Image:
    """Return an rgb8 message of ``frame`` stamped ``sec`` s + 250 ms."""
    header = Header(frame_id=frame_id)
    header.stamp.sec, header.stamp.nanosec = sec, 250_000_000
    return ndarray_to_image(frame, 'rgb8', header)


def stamped(messages, sec):
    """Return the messages whose stamp is ``sec`` s."""
    return [msg for msg in messages if msg.header.stamp.sec == sec]


def test_a_frame_gives_error_moment_and_state_with_its_header(graph):
    frame = line_frame(vertical_line(340), noise_sigma=3.0)
    msg = frame_message(frame, 12)
    graph.send_until_answered(msg, lambda: all(stamped(graph.received[topic], 12)
                                               for topic in graph.received))
    error = stamped(graph.received['/line_error'], 12)[0]
    assert error.header == msg.header
    assert error.point.x == pytest.approx(340.5 - 240.0, abs=TOLERANCE_PX)
    assert error.point.y == pytest.approx(340.5, abs=TOLERANCE_PX)
    assert error.point.z == 1.0
    moment = stamped(graph.received['/line_camera/moment_error'], 12)[0]
    assert moment.header == msg.header
    assert moment.point.x == pytest.approx(100.5, abs=TOLERANCE_PX) and moment.point.z == 1.0
    state = stamped(graph.received['/line_camera/state'], 12)[0]
    assert state.header == msg.header
    assert (state.encoding, state.height, state.width) == ('mono8', 84, 84)
    np.testing.assert_array_equal(image_to_ndarray(state), preprocess_state(frame))


def test_a_frame_without_line_reports_lost_as_nan(graph):
    graph.send_until_answered(frame_message(line_frame([], noise_sigma=5.0), 3),
                              lambda: stamped(graph.received['/line_error'], 3))
    error = stamped(graph.received['/line_error'], 3)[0]
    assert math.isnan(error.point.x) and math.isnan(error.point.y) and error.point.z == 0.0


def malformed_frames():
    """Return one bad frame of every kind the adapter rejects."""
    good = frame_message(line_frame(vertical_line(100)), 1)
    wrong_encoding = frame_message(line_frame(vertical_line(100)), 1)
    wrong_encoding.encoding = 'yuv422'
    zero_size = Image(encoding='rgb8', height=0, width=0, step=0)
    truncated = frame_message(line_frame(vertical_line(100)), 1)
    truncated.data = bytes(good.data)[:1000]
    short_step = frame_message(line_frame(vertical_line(100)), 1)
    short_step.step = 100
    short_step.data = bytes(100 * short_step.height)
    return [wrong_encoding, zero_size, truncated, short_step]


def test_malformed_frames_are_skipped_and_the_next_good_one_is_measured(graph):
    for count, msg in enumerate(malformed_frames(), start=1):
        graph.send_until_answered(msg, lambda: graph.node.frames_skipped >= count)
    assert not graph.received['/line_error'] and graph.node.frames_processed == 0
    graph.send_until_answered(frame_message(line_frame(vertical_line(100)), 7),
                              lambda: stamped(graph.received['/line_error'], 7))
    assert stamped(graph.received['/line_error'], 7)[0].point.x == pytest.approx(
        100.5 - 240.0, abs=TOLERANCE_PX)


def test_bad_frames_called_directly_never_raise(graph):
    for msg in malformed_frames():
        assert graph.node.on_image(msg) is None
    assert graph.node.frames_skipped == 4 and graph.node.frames_processed == 0


def test_debug_image_is_published_for_a_subscriber(graph):
    debug = []
    graph.peer.create_subscription(Image, '/line_camera/debug_image', debug.append,
                                   qos_profile_sensor_data)
    graph.spin_until(lambda: graph.node.count_subscribers('/line_camera/debug_image') > 0,
                     'debug subscriber')
    frame = line_frame([(240, 370), (240, 150), (470, 150)])
    graph.send_until_answered(frame_message(frame, 5), lambda: stamped(debug, 5))
    image = stamped(debug, 5)[0]
    assert (image.encoding, image.height, image.width) == ('rgb8', 360, 480)
    drawn = image_to_ndarray(image)
    assert not np.array_equal(drawn, frame)
    # The drawing covers little of the frame: the rest is the camera's picture.
    assert np.mean(np.all(drawn == frame, axis=2)) > 0.9


def test_mono8_frames_are_measured_too(graph):
    frame = line_frame(vertical_line(60))
    msg = ndarray_to_image(frame[:, :, 0], 'mono8', frame_message(frame, 9).header)
    graph.send_until_answered(msg, lambda: stamped(graph.received['/line_error'], 9))
    assert stamped(graph.received['/line_error'], 9)[0].point.x == pytest.approx(
        60.5 - 240.0, abs=TOLERANCE_PX)


def test_parameters_reach_the_perception_and_the_queue():
    graph = Graph([Parameter('roi_top', value=0.5), Parameter('queue_depth', value=4),
                   Parameter('downscale', value=4)])
    try:
        config = graph.node.perception.config
        assert (config.roi_top, config.downscale) == (0.5, 4)
        (image_subscription,) = [sub for sub in graph.node.subscriptions
                                 if sub.topic_name == '/camera/image_raw']
        assert image_subscription.qos_profile.depth == 4
    finally:
        graph.close()
