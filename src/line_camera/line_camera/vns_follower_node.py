"""
The VNS baseline as a node: one line-error message in, one ``/cmd_vel`` Twist out.

Subscribes ``/line_camera/moment_error`` (``feature: moment``, the image-moment servoing of the
paper's reference [33]) or ``/line_error`` (``feature: rect``) and answers every frame with one
command from :class:`line_camera.vns.VnsController`, so in the simulator's lockstep mode each
frame advances the simulation exactly one step. A frame the simulator publishes again (the same
stamp, after a lost message) is not answered twice. With no new frame for ``stall_timeout``
seconds the node calls the simulator's reset service (never re-sends a command, which would
double-step). On shutdown it sends a zero Twist.
"""

from dataclasses import dataclass
import math
import sys
import time
from typing import List, Optional, Tuple

from geometry_msgs.msg import PointStamped, Twist
from line_camera.line_camera_node import ERROR_QOS, LINE_ERROR_TOPIC, MOMENT_ERROR_TOPIC
from line_camera.vns import FEATURES, VnsController
from line_follow_contract.parameters import declare
from line_follow_contract.runtime import run_node
from line_follow_contract.settings import parameter_table, setting, Settings
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.node import Node
from std_srvs.srv import Trigger

NODE_NAME = 'vns_follower'
CMD_VEL_TOPIC = 'cmd_vel'
MODES = ('discrete', 'continuous')
STOP_ACK_TIMEOUT_S = 1.0
TOPIC_OF_FEATURE = {'moment': MOMENT_ERROR_TOPIC, 'rect': LINE_ERROR_TOPIC}

_VNS = VnsController()


@dataclass(frozen=True)
class VnsFollowerSettings(Settings):
    """Every setting of the node: the controller's (defaults: ``VnsController``'s) and its own."""

    mode: str = setting(
        'discrete', "'discrete': the paper's three actions (left, forward, right); "
        "'continuous': proportional angular_z = -gain * error", choices=MODES)
    feature: str = setting(
        _VNS.feature, "error servoed on: 'moment' (line centroid, /line_camera/moment_error) "
        "or 'rect' (rectangle centre, /line_error)", choices=FEATURES)
    dead_band_px: float = setting(
        _VNS.dead_band_px, 'discrete: |error| up to this (px of a 480-px frame) drives forward',
        0.0, 480.0)
    linear_speed: float = setting(_VNS.linear_speed, 'forward speed (m/s)', 0.0, 2.0)
    angular_speed: float = setting(
        _VNS.angular_speed, 'turn rate of the left/right actions and the continuous limit '
        '(rad/s)', 0.0, 5.0)
    gain: float = setting(_VNS.gain, 'continuous: angular_z per px of error (rad/s/px)',
                          0.0, 1.0)
    slowdown_px: float = setting(
        _VNS.slowdown_px, 'continuous: linear_x falls linearly to 0 at this |error| (px)',
        1.0, 10_000.0)
    search_lost_line: bool = setting(
        _VNS.search_lost_line, 'a lost line: turn in place toward the side where it was last '
        'seen (true) or stand still (false)')
    stall_timeout: float = setting(
        5.0, 'call reset_service after this long without a new frame (s, wall clock); '
        '0 = never', 0.0, 3600.0)
    reset_service: str = setting('fwmr_sim/reset',
                                 'std_srvs/Trigger service that restarts the episode')


PARAMETERS = parameter_table(VnsFollowerSettings)


class VnsFollowerNode(Node):
    """Image-moment visual servoing: a line error in, one /cmd_vel Twist out per frame."""

    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        settings = declare(self, VnsFollowerSettings)
        self.controller = VnsController(
            dead_band_px=settings.dead_band_px, continuous=settings.mode == 'continuous',
            feature=settings.feature, linear_speed=settings.linear_speed,
            angular_speed=settings.angular_speed, gain=settings.gain,
            slowdown_px=settings.slowdown_px, search_lost_line=settings.search_lost_line)
        self._stall_timeout = settings.stall_timeout
        self._last_stamp: Optional[Tuple[int, int]] = None
        self._last_frame_time = time.monotonic()
        self._reset_pending = False
        self.commands_sent = 0
        self._cmd_pub = self.create_publisher(Twist, CMD_VEL_TOPIC, 10)
        self.create_subscription(PointStamped, TOPIC_OF_FEATURE[settings.feature],
                                 self.on_error, ERROR_QOS)
        self._reset_client = self.create_client(Trigger, settings.reset_service)
        if self._stall_timeout > 0.0:
            self.create_timer(min(self._stall_timeout / 4.0, 1.0), self._check_stall,
                              clock=Clock(clock_type=ClockType.STEADY_TIME))

    def on_error(self, msg: PointStamped) -> Optional[Twist]:
        """Answer a new frame's error with one command; return it (None: already answered)."""
        stamp = (msg.header.stamp.sec, msg.header.stamp.nanosec)
        if stamp == self._last_stamp:
            return None
        self._last_stamp = stamp
        self._last_frame_time = time.monotonic()
        seen = msg.point.z > 0.5
        linear_x, angular_z = self.controller.command_error(msg.point.x if seen else math.nan)
        command = Twist()
        command.linear.x = linear_x
        command.angular.z = angular_z
        self._cmd_pub.publish(command)
        self.commands_sent += 1
        return command

    def _check_stall(self) -> None:
        idle = time.monotonic() - self._last_frame_time
        if self._reset_pending or idle < self._stall_timeout:
            return
        if not self._reset_client.service_is_ready():
            self.get_logger().warning(
                f'no new frame for {idle:.1f} s and {self._reset_client.srv_name} is not '
                'available: waiting', throttle_duration_sec=max(self._stall_timeout, 5.0))
            return
        self.get_logger().info(f'no new frame for {idle:.1f} s: calling '
                               f'{self._reset_client.srv_name}')
        self._reset_pending = True
        self._last_stamp = None
        self.controller.reset()
        self._reset_client.call_async(Trigger.Request()).add_done_callback(self._on_reset_done)

    def _on_reset_done(self, future) -> None:
        self._reset_pending = False
        self._last_frame_time = time.monotonic()

    def stop(self) -> None:
        """Send a zero Twist and wait (briefly) until subscribers have it."""
        self._cmd_pub.publish(Twist())
        self._cmd_pub.wait_for_all_acked(timeout=Duration(seconds=STOP_ACK_TIMEOUT_S))


def main(args: Optional[List[str]] = None) -> int:
    """Run the follower until Ctrl-C (then a zero Twist); exit 1 on a bad setting."""
    return run_node(NODE_NAME, VnsFollowerNode, args, on_stop=VnsFollowerNode.stop,
                    summary=VnsFollowerNode.__doc__, parameters=PARAMETERS)


if __name__ == '__main__':
    sys.exit(main())
