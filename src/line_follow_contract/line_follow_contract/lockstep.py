"""
The base of every controller node in the lockstep loop (``vns_follower``, ``train``, ``drive``).

In lockstep mode each ``/cmd_vel`` message advances the simulator one control period, so a
controller must answer each frame exactly once (docs/ARCHITECTURE.md, "Lockstep protocol"):

* a frame whose stamp was already answered (the simulator publishes a frame again after a lost
  message) is skipped: :meth:`LockstepController.accept_frame`;
* with no new frame for ``stall_timeout`` seconds of wall-clock time (the loop lost a message
  for good, or the simulator restarted) the controller calls the simulator's reset service,
  never re-sends a command, which would double-step: :meth:`LockstepController.on_stall`;
* on stop it sends a zero Twist, so the robot does not keep the last command:
  :meth:`LockstepController.publish_stop`.

A controller that needs several messages of one frame (state, errors, ground truth) collects
them by stamp in :class:`PendingFrames`.
"""

from dataclasses import dataclass
import time
from typing import Callable, Dict, Generic, Optional, Type, TypeVar

from geometry_msgs.msg import Twist
from line_follow_contract.parameters import declare
from line_follow_contract.settings import setting, Settings, SettingsT
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.node import Node
from std_srvs.srv import Trigger

CMD_VEL_TOPIC = 'cmd_vel'
STOP_ACK_TIMEOUT_S = 1.0
# The stall check runs at least this often (and four times per stall_timeout).
MAX_STALL_CHECK_PERIOD_S = 1.0
# Frames of different stamps kept while their other parts are on their way.
MAX_PENDING_FRAMES = 8

PartsT = TypeVar('PartsT')


class PendingFrames(Generic[PartsT]):
    """
    The parts of frames still coming in, by stamp: at most ``limit`` frames, the oldest dropped.

    ``parts(stamp)`` returns the frame's parts (``new_parts()`` for a stamp not seen yet);
    ``take(stamp)`` removes them, and every older frame's, once the frame is answered;
    ``drop(stamp)`` forgets one frame.
    """

    def __init__(self, new_parts: Callable[[], PartsT], limit: int = MAX_PENDING_FRAMES):
        self._new_parts = new_parts
        self._limit = limit
        self._frames: Dict[int, PartsT] = {}

    def __len__(self) -> int:
        return len(self._frames)

    def parts(self, stamp_ns: int) -> PartsT:
        """Return the parts of the frame stamped ``stamp_ns``, new ones for a new stamp."""
        parts = self._frames.get(stamp_ns)
        if parts is None:
            parts = self._frames[stamp_ns] = self._new_parts()
            while len(self._frames) > self._limit:
                del self._frames[min(self._frames)]
        return parts

    def take(self, stamp_ns: int) -> PartsT:
        """Remove and return the frame's parts; older frames are forgotten with it."""
        parts = self._frames[stamp_ns]
        for older in [key for key in self._frames if key <= stamp_ns]:
            del self._frames[older]
        return parts

    def drop(self, stamp_ns: int) -> None:
        """Forget the frame stamped ``stamp_ns`` (if it is kept)."""
        self._frames.pop(stamp_ns, None)


@dataclass(frozen=True)
class LockstepSettings(Settings):
    """What every lockstep controller is told: when it has stalled and whom to ask for a reset."""

    stall_timeout: float = setting(
        5.0, 'call reset_service after this long without a new frame (s, wall clock); '
        '0 = never', 0.0, 3600.0)
    reset_service: str = setting('fwmr_sim/reset',
                                 'std_srvs/Trigger service that restarts the episode')


class LockstepController(Node):
    """
    A node that answers each new frame with one ``/cmd_vel`` command and recovers from stalls.

    ``settings_class`` (a :class:`LockstepSettings` subclass) is declared as the node's
    parameters and kept as ``self.settings``. Subclasses call :meth:`accept_frame` for every
    frame, :meth:`publish_command` to answer it, and override :meth:`on_reset` (forget the
    episode) or, for a reset of their own, :meth:`on_stall`.
    """

    def __init__(self, node_name: str, settings_class: Type[SettingsT], **kwargs):
        super().__init__(node_name, **kwargs)
        self.settings = declare(self, settings_class)
        self.commands_sent = 0
        self._last_stamp_ns: Optional[int] = None
        self._last_frame_time = time.monotonic()
        self._reset_pending = False
        self._cmd_pub = self.create_publisher(Twist, CMD_VEL_TOPIC, 10)
        self.reset_client = self.create_client(Trigger, self.settings.reset_service)
        timeout = self.settings.stall_timeout
        if timeout > 0.0:
            # Steady time: with use_sim_time a stalled loop would also stop the ROS clock.
            self.create_timer(min(timeout / 4.0, MAX_STALL_CHECK_PERIOD_S), self._check_stall,
                              clock=Clock(clock_type=ClockType.STEADY_TIME))

    @property
    def last_stamp_ns(self) -> Optional[int]:
        """Return the stamp of the last frame accepted (None: none since the start or reset)."""
        return self._last_stamp_ns

    def forget_last_frame(self) -> None:
        """Take the next frame as new whatever its stamp (its simulator may have restarted)."""
        self._last_stamp_ns = None

    def accept_frame(self, stamp_ns: int) -> bool:
        """Tell whether a frame is new (not the last one answered); a new one re-arms the timer."""
        if stamp_ns == self._last_stamp_ns:
            return False
        self._last_stamp_ns = stamp_ns
        self.rearm()
        return True

    def rearm(self) -> None:
        """Start the stall timeout from now (a frame came, or a reset was just requested)."""
        self._last_frame_time = time.monotonic()

    def publish_command(self, linear_x: float, angular_z: float) -> Twist:
        """Publish one body Twist on ``cmd_vel`` and return it."""
        command = Twist()
        command.linear.x = float(linear_x)
        command.angular.z = float(angular_z)
        self._cmd_pub.publish(command)
        self.commands_sent += 1
        return command

    def stall_armed(self) -> bool:
        """Tell whether a stall now calls for a reset (override: e.g. not before a start)."""
        return True

    def on_stall(self, idle_s: float) -> None:
        """React to ``idle_s`` s without a new frame: by default :meth:`request_reset`."""
        self.get_logger().info(f'no new frame for {idle_s:.1f} s: calling '
                               f'{self.reset_client.srv_name}')
        self.request_reset()

    def on_reset(self) -> None:
        """Forget the episode before a reset (override: a controller's or policy's state)."""

    def request_reset(self) -> None:
        """Forget the episode and call the reset service; the timer re-arms when it answers."""
        self._reset_pending = True
        self._last_stamp_ns = None
        self.on_reset()
        self.reset_client.call_async(Trigger.Request()).add_done_callback(self._on_reset_done)

    def _on_reset_done(self, future) -> None:
        self._reset_pending = False
        self.rearm()

    def _check_stall(self) -> None:
        idle = time.monotonic() - self._last_frame_time
        if self._reset_pending or idle < self.settings.stall_timeout or not self.stall_armed():
            return
        if not self.reset_client.service_is_ready():
            self.get_logger().warning(
                f'no new frame for {idle:.1f} s and {self.reset_client.srv_name} is not '
                'available: waiting', throttle_duration_sec=max(self.settings.stall_timeout, 5.0))
            return
        self.on_stall(idle)

    def publish_stop(self) -> None:
        """Send a zero Twist and wait (briefly) until the subscribers have it."""
        self._cmd_pub.publish(Twist())
        self._cmd_pub.wait_for_all_acked(timeout=Duration(seconds=STOP_ACK_TIMEOUT_S))
