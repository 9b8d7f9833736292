"""
The VNS baseline as a node: one line-error message in, one ``/cmd_vel`` Twist out.

Subscribes ``/line_camera/moment_error`` (``feature: moment``, the image-moment servoing of the
paper's reference [33]) or ``/line_error`` (``feature: rect``) and answers every frame with one
command from :class:`line_camera.vns.VnsController`, so in the simulator's lockstep mode each
frame advances the simulation exactly one step. A frame the simulator publishes again (the same
stamp, after a lost message) is not answered twice. With no new frame for ``stall_timeout``
seconds the node calls the simulator's reset service (never re-sends a command, which would
double-step). On shutdown it sends a zero Twist. That lockstep behaviour is
:class:`line_follow_contract.lockstep.LockstepController`'s.

The side a lost line is searched on comes from the line's rectangle, ``/line_error``, whatever
the feature (``VnsController.observe_rectangle``): with ``feature: moment`` the node subscribes
it as well. A frame's two messages may arrive in either order; the side a search takes was
noted frames before the line left the view, so that order does not change it.
"""

from dataclasses import dataclass
import sys
from typing import List, Optional

from geometry_msgs.msg import PointStamped, Twist
from line_camera.line_camera_node import ERROR_QOS, LINE_ERROR_TOPIC, MOMENT_ERROR_TOPIC
from line_camera.vns import FEATURES, VnsController
from line_follow_contract.lockstep import LockstepController, LockstepSettings
from line_follow_contract.message_codecs import decode_line_error
from line_follow_contract.runtime import run_node
from line_follow_contract.settings import parameter_table, setting

NODE_NAME = 'vns_follower'
MODES = ('discrete', 'continuous')
TOPIC_OF_FEATURE = {'moment': MOMENT_ERROR_TOPIC, 'rect': LINE_ERROR_TOPIC}

_VNS = VnsController()


@dataclass(frozen=True)
class VnsFollowerSettings(LockstepSettings):
    """Every setting of the node: the lockstep ones, the controller's (``VnsController``'s)."""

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
        _VNS.search_lost_line, 'a lost line: turn in place toward the side the line turns to '
        '(where its /line_error rectangle last leaned past 80 px) (true) '
        'or stand still (false)')


PARAMETERS = parameter_table(VnsFollowerSettings)


class VnsFollowerNode(LockstepController):
    """Image-moment visual servoing: a line error in, one /cmd_vel Twist out per frame."""

    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, VnsFollowerSettings, **kwargs)
        settings = self.settings
        self.controller = VnsController(
            dead_band_px=settings.dead_band_px, continuous=settings.mode == 'continuous',
            feature=settings.feature, linear_speed=settings.linear_speed,
            angular_speed=settings.angular_speed, gain=settings.gain,
            slowdown_px=settings.slowdown_px, search_lost_line=settings.search_lost_line)
        self.create_subscription(PointStamped, TOPIC_OF_FEATURE[settings.feature],
                                 self.on_error, ERROR_QOS)
        if settings.feature != 'rect':
            self.create_subscription(PointStamped, LINE_ERROR_TOPIC, self.on_rectangle,
                                     ERROR_QOS)

    def on_error(self, msg: PointStamped) -> Optional[Twist]:
        """Answer a new frame's error with one command; return it (None: already answered)."""
        line = decode_line_error(msg)
        if not self.accept_frame(line.stamp_ns):
            return None
        if self.settings.feature == 'rect':
            self.controller.observe_rectangle(line.error_px)
        return self.publish_command(*self.controller.command_error(line.error_px))

    def on_rectangle(self, msg: PointStamped) -> None:
        """Note the side the line turns to from its rectangle (``/line_error``)."""
        self.controller.observe_rectangle(decode_line_error(msg).error_px)

    def on_reset(self) -> None:
        """Start the next episode with a fresh controller (its memory of the lost side)."""
        self.controller.reset()


def main(args: Optional[List[str]] = None) -> int:
    """Run the follower until Ctrl-C (then a zero Twist); exit 1 on a bad setting."""
    return run_node(NODE_NAME, VnsFollowerNode, args, on_stop=VnsFollowerNode.publish_stop,
                    summary=VnsFollowerNode.__doc__, parameters=PARAMETERS)


if __name__ == '__main__':
    sys.exit(main())
