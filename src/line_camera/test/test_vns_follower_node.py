"""VnsFollowerNode in-process over real DDS: one line error in, one /cmd_vel out."""

import math
import time

from builtin_interfaces.msg import Time
from geometry_msgs.msg import PointStamped, Twist
from line_camera.vns_follower_node import VnsFollowerNode
from line_follow_contract.message_codecs import encode_line_error
from line_follow_contract.testing import parameter_overrides, PeerGraph
import pytest
from std_msgs.msg import Header
from std_srvs.srv import Trigger

# rclpy's default context is up for the whole module (see conftest.py).
pytestmark = pytest.mark.usefixtures('rclpy_per_module')


class Graph(PeerGraph):
    """A VnsFollowerNode and a peer that sends it errors and records its commands."""

    def __init__(self, **parameters):
        self.node = VnsFollowerNode(parameter_overrides=parameter_overrides(parameters))
        super().__init__(self.node, 'vns_follower_test_peer')
        self.commands = []
        self.peer.create_subscription(Twist, '/cmd_vel', self.commands.append, 10)
        self.publishers = {topic: self.peer.create_publisher(PointStamped, topic, 10)
                           for topic in ('/line_error', '/line_camera/moment_error')}
        self.resets = 0
        self.peer.create_service(Trigger, '/fwmr_sim/reset', self._on_reset)
        self.spin_until(lambda: self.node.count_subscribers('/cmd_vel') > 0, 'peer subscribed')

    def _on_reset(self, request, response):
        self.resets += 1
        response.success = True
        return response

    def spin_for(self, seconds):
        """Spin both nodes for ``seconds``."""
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.02)

    def answer(self, error_px, sec, topic='/line_camera/moment_error', seen=True) -> Twist:
        """Send one error stamped ``sec`` s; return the command it is answered with."""
        expected = len(self.commands) + 1
        subscribed = self.publishers[topic]
        self.spin_until(lambda: subscribed.get_subscription_count() > 0, f'{topic} subscribed')
        subscribed.publish(error_message(error_px, sec, seen))
        self.spin_until(lambda: len(self.commands) >= expected, 'command')
        return self.commands[-1]

    def close(self):
        """Destroy both nodes."""
        super().close()
        self.node.destroy_node()


def error_message(error_px: float, sec: int, seen: bool = True) -> PointStamped:
    """Return a /line_error-layout message stamped ``sec`` s."""
    return encode_line_error(Header(stamp=Time(sec=sec), frame_id='camera_optical'), error_px,
                             240.0 + error_px, seen)


@pytest.fixture
def graph():
    """Yield a follower with its default parameters."""
    running = Graph()
    yield running
    running.close()


def twist(command: Twist):
    """Return ``(linear.x, angular.z)``."""
    return command.linear.x, command.angular.z


def test_each_error_is_answered_with_one_paper_action(graph):
    assert twist(graph.answer(0.0, 1)) == (0.2, 0.0)
    assert twist(graph.answer(85.0, 2)) == (0.0, -0.5)
    assert twist(graph.answer(-85.0, 3)) == (0.0, 0.5)
    assert twist(graph.answer(math.nan, 4, seen=False)) == (0.0, 0.5)  # no lean seen: left


def test_the_search_turns_where_the_rectangle_leaned_while_servoing_on_the_moment(graph):
    rectangle = graph.publishers['/line_error']
    graph.spin_until(lambda: rectangle.get_subscription_count() > 0, '/line_error subscribed')
    # An acute join to the right: the rectangle leans right while the centroid says a little left.
    rectangle.publish(error_message(100.0, 1))
    graph.spin_for(0.3)
    assert twist(graph.answer(-30.0, 1)) == (0.0, 0.5)
    assert twist(graph.answer(math.nan, 2, seen=False)) == (0.0, -0.5)


def test_a_republished_frame_is_not_answered_twice(graph):
    graph.answer(10.0, 7)
    graph.publishers['/line_camera/moment_error'].publish(error_message(10.0, 7))
    graph.spin_for(0.5)
    assert len(graph.commands) == 1 and graph.node.commands_sent == 1
    graph.answer(10.0, 8)
    assert len(graph.commands) == 2


def test_default_feature_ignores_the_rectangle_error(graph):
    graph.publishers['/line_error'].publish(error_message(50.0, 1))
    graph.spin_for(0.5)
    assert not graph.commands


def test_rect_feature_follows_line_error_and_continuous_mode_is_proportional():
    graph = Graph(feature='rect', mode='continuous', gain=0.01, slowdown_px=100.0)
    try:
        linear_x, angular_z = twist(graph.answer(30.0, 1, topic='/line_error'))
        assert angular_z == pytest.approx(-0.3) and linear_x == pytest.approx(0.14)
    finally:
        graph.close()


def test_search_lost_line_false_stands_still_where_the_line_is_lost():
    graph = Graph(search_lost_line=False)
    try:
        assert twist(graph.answer(85.0, 1)) == (0.0, -0.5)
        assert twist(graph.answer(math.nan, 2, seen=False)) == (0.0, 0.0)
    finally:
        graph.close()


def test_huge_and_infinite_errors_give_commands_within_the_limits(graph):
    for sec, error in enumerate((1e300, -math.inf, math.inf, -1e300), start=1):
        linear_x, angular_z = twist(graph.answer(error, sec))
        assert math.isfinite(linear_x) and abs(angular_z) <= 0.5


def test_stall_calls_the_reset_service_once_per_timeout():
    graph = Graph(stall_timeout=0.6)
    try:
        graph.spin_until(lambda: graph.resets >= 1, 'reset called', timeout=5.0)
        graph.spin_for(0.2)
        assert graph.resets == 1
        graph.answer(0.0, 1)
        graph.spin_until(lambda: graph.resets >= 2, 'reset called again', timeout=5.0)
    finally:
        graph.close()


def test_zero_twist_on_stop(graph):
    graph.answer(0.0, 1)
    graph.node.publish_stop()
    graph.spin_until(lambda: len(graph.commands) == 2, 'stop command')
    assert twist(graph.commands[-1]) == (0.0, 0.0)


@pytest.mark.parametrize('name, value', [('mode', 'fast'), ('feature', 'area')])
def test_bad_choices_are_rejected_by_name(name, value):
    with pytest.raises(ValueError, match=f'{name}={value!r} is not one of'):
        VnsFollowerNode(parameter_overrides=parameter_overrides({name: value}))
