"""
The ``dqn_agent`` node of ``ros2 run dqn_agent train``: online DQN training through the graph.

Every frame's DQN state and line error come in over DDS and are paired by stamp; each pair is
one step of the TrainingSession, whose decision goes out on ``/cmd_vel`` and steps the
simulator one control period. Episodes begin by setting the simulator's track, seed and start
pose and calling its reset service; a stall resets it again. The command line around the node
(children, run directory, signals, checkpoints on the way out) is ``dqn_agent.train_cli``.
"""

from dataclasses import dataclass
import math
import time
from typing import Optional

from geometry_msgs.msg import PointStamped, Twist
from line_camera.perception import LineMeasurement
from line_follow_contract.image_conversion import ImageConversionError, state_to_ndarray
from line_follow_contract.parameters import declare
from line_follow_contract.runtime import ThrottledErrorLog
from line_follow_contract.settings import parameter_table, setting, Settings
from rcl_interfaces.srv import SetParameters
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import Image
from std_srvs.srv import Trigger

from .config import DqnConfig, preset
from .train_graph import SIM_NODE
from .training import Decision, TrainingSession

NODE_NAME = 'dqn_agent'


@dataclass(frozen=True)
class TrainNodeSettings(Settings):
    """The node's own settings; the DQN hyperparameters are ``DqnConfig``."""

    stall_timeout: float = setting(
        5.0, 'Seconds without a new frame before the episode is cut off and the simulator reset',
        0.1, 3600.0)
    reset_service: str = setting(f'{SIM_NODE}/reset',
                                 'std_srvs/Trigger service that starts an episode')
    simulator_node: str = setting(
        SIM_NODE, 'Node whose track and seed parameters are set before each reset')
    progress_period: float = setting(0.5, 'Seconds between progress bar updates', 0.05, 60.0)


def train_parameter_table(preset_name: str) -> dict:
    """Return the node's parameter table: the preset's hyperparameters, then its own."""
    return parameter_table(preset(preset_name), TrainNodeSettings)


PARAMETERS = train_parameter_table('default')
# Frames of different stamps kept while their other half is on its way.
MAX_PENDING_FRAMES = 8
# Seconds between two log lines about one kind of bad state image (as line_camera's default).
BAD_STATE_LOG_INTERVAL_S = 5.0


class _Frame:
    """The halves of one camera frame: DQN state and line error, plus ground truth."""

    __slots__ = ('state', 'measurement', 'ground_truth')

    def __init__(self):
        self.state = None
        self.measurement = None
        self.ground_truth = None


class _GroundTruth:
    """What the session reads of the simulator's ground truth."""

    __slots__ = ('cross_track_m', 'progress_m', 'laps')

    def __init__(self, msg: PointStamped):
        self.cross_track_m = msg.point.x
        self.progress_m = msg.point.y
        self.laps = msg.point.z


def measurement_from_msg(msg: PointStamped) -> LineMeasurement:
    """Turn a ``/line_error`` message back into a LineMeasurement (see ARCHITECTURE.md)."""
    seen = msg.point.z > 0.5 and math.isfinite(msg.point.x)
    return LineMeasurement(seen=seen, error_px=msg.point.x if seen else math.nan,
                           setpoint_x=msg.point.y if seen else math.nan,
                           feedback_x=math.nan, rect=None)


class DqnTrainNode(Node):
    """Online DQN trainer: /line_camera/state + /line_error in, /cmd_vel out, one per frame."""

    def __init__(self, session: Optional[TrainingSession] = None, config_preset: str = 'default',
                 **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        self.config = declare(self, DqnConfig, preset(config_preset))
        self.settings = declare(self, TrainNodeSettings)
        self.session = session
        self._frames: dict = {}
        self._last_stamp = -1
        self._last_frame_time = time.monotonic()
        self._current_track = None
        # Frames count from the first reset on; earlier ones only tell the stamp to beat.
        self.started = False
        self.stop_reason: Optional[str] = None
        self.exit_code = 0
        self._bad_states = ThrottledErrorLog(self.get_logger().warning, BAD_STATE_LOG_INTERVAL_S)
        self._cmd_pub = self.create_publisher(Twist, 'cmd_vel', 10)
        self.create_subscription(Image, 'line_camera/state', self._on_state,
                                 qos_profile_sensor_data)
        self.create_subscription(PointStamped, 'line_error', self._on_error, 10)
        self.create_subscription(PointStamped, 'ground_truth/track_error',
                                 self._on_ground_truth, 10)
        self._reset_client = self.create_client(Trigger, self.settings.reset_service)
        self._sim_parameters = self.create_client(
            SetParameters, f'{self.settings.simulator_node}/set_parameters')
        self.create_timer(min(1.0, self.settings.stall_timeout / 4), self._check_stall)

    # --- frames -------------------------------------------------------------------------
    def _frame(self, stamp) -> Optional[_Frame]:
        stamp_ns = stamp.sec * 1_000_000_000 + stamp.nanosec
        if stamp_ns <= self._last_stamp:
            return None  # a republished or late copy of a frame already answered
        frame = self._frames.get(stamp_ns)
        if frame is None:
            frame = self._frames[stamp_ns] = _Frame()
            while len(self._frames) > MAX_PENDING_FRAMES:
                del self._frames[min(self._frames)]
        return frame

    def _on_state(self, msg: Image) -> None:
        frame = self._frame(msg.header.stamp)
        if frame is None:
            return
        try:
            frame.state = state_to_ndarray(msg, self.session.agent.online.size)
        except ImageConversionError as error:
            self._bad_states.report(error.kind, str(error))
            self._skip_frame(msg.header.stamp)
            return
        self._maybe_decide(msg.header.stamp, frame)

    def _skip_frame(self, stamp) -> None:
        """Forget a frame without a usable state, and cut off the episode it would continue."""
        self._frames.pop(stamp.sec * 1_000_000_000 + stamp.nanosec, None)
        # Between episodes the stall timer resets again: a camera sending only bad states
        # costs one reset per stall_timeout, not a loop of them.
        if self.started and self.session.in_episode and not self.session.done:
            self.session.abort_episode('bad state image')
            self.begin_episode()

    def _on_error(self, msg: PointStamped) -> None:
        frame = self._frame(msg.header.stamp)
        if frame is None:
            return
        frame.measurement = measurement_from_msg(msg)
        self._maybe_decide(msg.header.stamp, frame)

    def _on_ground_truth(self, msg: PointStamped) -> None:
        frame = self._frame(msg.header.stamp)
        if frame is not None:
            frame.ground_truth = _GroundTruth(msg)

    def _maybe_decide(self, stamp, frame: _Frame) -> None:
        if frame.state is None or frame.measurement is None:
            return
        stamp_ns = stamp.sec * 1_000_000_000 + stamp.nanosec
        for older in [key for key in self._frames if key <= stamp_ns]:
            del self._frames[older]
        self._last_stamp = stamp_ns
        self._last_frame_time = time.monotonic()
        if not self.started:
            return  # a frame from before our first reset: only its stamp matters
        if self.session.done:
            self.stop(f'trained {self.session.steps} steps')
            return
        decision = self.session.on_frame(frame.state, frame.measurement, frame.ground_truth)
        if self.session.done:
            self.stop(f'trained {self.session.steps} steps')
        elif decision.episode_over:
            self.begin_episode()
        else:
            self._publish(decision)

    def _publish(self, decision: Decision) -> None:
        msg = Twist()
        msg.linear.x = float(decision.linear_x)
        msg.angular.z = float(decision.angular_z)
        self._cmd_pub.publish(msg)

    def publish_stop(self) -> None:
        """Send a zero Twist: the robot must not keep moving when training stops."""
        self._cmd_pub.publish(Twist())

    # --- episodes -----------------------------------------------------------------------
    @property
    def graph_ready(self) -> bool:
        """Tell whether a frame came through and the simulator's services are up."""
        return (self._last_stamp >= 0 and self._reset_client.service_is_ready()
                and self._sim_parameters.service_is_ready())

    def begin_episode(self) -> None:
        """Ask the simulator for the session's next episode (track, seed, start pose)."""
        self.started = True
        plan = self.session.next_episode()
        parameters = [Parameter('seed', value=plan.seed),
                      Parameter('reset_pose', value='random' if plan.random_start else 'start')]
        if plan.track != self._current_track:
            parameters.append(Parameter('track', value=plan.track))
            self._current_track = plan.track
        self._last_frame_time = time.monotonic()
        if not self._sim_parameters.service_is_ready():
            self._request_reset()
            return
        request = SetParameters.Request(
            parameters=[parameter.to_parameter_msg() for parameter in parameters])
        self._sim_parameters.call_async(request).add_done_callback(self._on_parameters_set)

    def _on_parameters_set(self, future) -> None:
        for result in future.result().results:
            if not result.successful:
                self.stop(f'the simulator refused the episode settings: {result.reason}', 1)
                return
        self._request_reset()

    def _request_reset(self) -> None:
        # The reset's first frame has a new stamp: it starts the episode when it arrives, so
        # the response itself is not awaited (it would only add latency).
        self._reset_client.call_async(Trigger.Request())

    def _check_stall(self) -> None:
        if not self.started or self.stop_reason is not None:
            return
        silent = time.monotonic() - self._last_frame_time
        if silent < self.settings.stall_timeout:
            return
        if not self._reset_client.service_is_ready():
            self.get_logger().warn(f'waiting for {self.settings.reset_service}',
                                   throttle_duration_sec=10.0)
            return
        if self.session.in_episode:
            self.get_logger().warn(f'no new frame for {silent:.1f} s: cutting the episode off '
                                   'and resetting the simulator')
            self.session.abort_episode('stalled')
        self.begin_episode()

    def stop(self, reason: str, exit_code: int = 0) -> None:
        """Make the spin loop end (first reason wins)."""
        if self.stop_reason is None:
            self.stop_reason = reason
            self.exit_code = exit_code
