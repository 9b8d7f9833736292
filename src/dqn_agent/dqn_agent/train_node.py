"""
The ``dqn_agent`` node of ``ros2 run dqn_agent train``: online DQN training through the graph.

Every frame's DQN state and line error come in over DDS and are paired by stamp (with the
image moment's error too where the config uses it: ``reward_error: moment`` or
demonstrations, whose VNS servoes on it); each pair is one step of the TrainingSession, whose
decision goes out on ``/cmd_vel`` and steps the simulator one control period. Episodes begin
by setting the simulator's track, seed and start pose and calling its reset service; a stall
cuts the episode off and begins the next (:class:`line_follow_contract.lockstep.
LockstepController`). The command line around the node (children, run directory, signals,
checkpoints on the way out) is ``dqn_agent.train_cli``.

With several robots there is one node per robot, in the robot's namespace, all members of one
``dqn_agent.fleet.Fleet``: a node pairs its robot's frames and hands them to the fleet, which
decides for the robots together; a robot whose resets go unanswered ``STALLS_TO_LEAVE``
times in a row leaves the fleet, and rejoins it with its next frame.
"""

from dataclasses import dataclass
from typing import Optional

from geometry_msgs.msg import PointStamped
from line_camera.measurement_codec import measurement_from_msgs
from line_follow_contract.image_conversion import ImageConversionError, state_to_ndarray
from line_follow_contract.lockstep import LockstepController, LockstepSettings, PendingFrames
from line_follow_contract.message_codecs import decode_track_error, stamp_to_ns
from line_follow_contract.parameters import declare
from line_follow_contract.runtime import ThrottledErrorLog
from line_follow_contract.settings import parameter_table, setting
from rcl_interfaces.srv import SetParameters
from rclpy.parameter import Parameter
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import Image
from std_srvs.srv import Trigger

from .config import DqnConfig, preset
from .fleet import BATCH_WAIT_S
from .train_graph import SIM_NODE

NODE_NAME = 'dqn_agent'


@dataclass(frozen=True)
class TrainNodeSettings(LockstepSettings):
    """The node's own settings, the lockstep ones first; the hyperparameters are ``DqnConfig``."""

    simulator_node: str = setting(
        SIM_NODE, 'Node whose track and seed parameters are set before each reset')
    progress_period: float = setting(0.5, 'Seconds between progress bar updates', 0.05, 60.0)
    min_robots: int = setting(1, 'With robots > 1: end the run (saving) when fewer robots are '
                                 'left in the fleet (a robot leaves when its simulator or '
                                 'camera dies or stops answering)', 1, 64)
    batch_wait: float = setting(BATCH_WAIT_S, 'With robots > 1: seconds a waiting frame waits '
                                              'for the robots still on their way, so that one '
                                              'forward pass decides for them all (0 = decide '
                                              'for each frame as it comes: on 2 vCPUs the '
                                              'faster)', 0.0, 1.0)


def train_parameter_table(preset_name: str) -> dict:
    """Return the node's parameter table: the preset's hyperparameters, then its own."""
    return parameter_table(preset(preset_name), TrainNodeSettings)


PARAMETERS = train_parameter_table('default')
# Seconds between two log lines about one kind of bad state image (as line_camera's default).
BAD_STATE_LOG_INTERVAL_S = 5.0
# Stalls in a row (each stall_timeout s without a frame, then a reset) before a robot of a
# fleet of several leaves it.
STALLS_TO_LEAVE = 3


class _Frame:
    """The parts of one camera frame: DQN state, line and moment errors, ground truth."""

    __slots__ = ('state', 'line_error', 'moment_error', 'ground_truth')

    def __init__(self):
        self.state = None
        self.line_error = None
        self.moment_error = None
        self.ground_truth = None


class DqnTrainNode(LockstepController):
    """Online DQN trainer: /line_camera/state + /line_error in, /cmd_vel out, one per frame."""

    def __init__(self, config_preset: str = 'default', robot: int = 0, **kwargs):
        super().__init__(NODE_NAME, TrainNodeSettings, **kwargs)
        self.config = declare(self, DqnConfig, preset(config_preset))
        self.robot = robot
        self.label = self.get_namespace() if self.get_namespace() != '/' else 'the robot'
        # Set by Fleet.join; in_flight: a command of this robot is on its way.
        self.fleet = None
        self.in_flight = False
        self._stalls = 0
        self._frames = PendingFrames(_Frame)
        self._current_track = None
        # Frames count from the first reset on; earlier ones only tell the stamp to beat.
        self.started = False
        self._bad_states = ThrottledErrorLog(self.get_logger().warning, BAD_STATE_LOG_INTERVAL_S)
        self.create_subscription(Image, 'line_camera/state', self._on_state,
                                 qos_profile_sensor_data)
        self.create_subscription(PointStamped, 'line_error', self._on_error, 10)
        self._needs_moment = (self.config.reward_error == 'moment'
                              or self.config.demonstration_share > 0.0)
        if self._needs_moment:
            self.create_subscription(PointStamped, 'line_camera/moment_error', self._on_moment,
                                     10)
        self.create_subscription(PointStamped, 'ground_truth/track_error',
                                 self._on_ground_truth, 10)
        self._sim_parameters = self.create_client(
            SetParameters, f'{self.settings.simulator_node}/set_parameters')

    @property
    def session(self):
        """Return the fleet's TrainingSession."""
        return self.fleet.session

    # --- frames -------------------------------------------------------------------------
    def _frame(self, stamp_ns: int) -> Optional[_Frame]:
        last = self.last_stamp_ns
        if last is not None and stamp_ns <= last:
            return None  # a republished or late copy of a frame already answered
        return self._frames.parts(stamp_ns)

    def _on_state(self, msg: Image) -> None:
        stamp_ns = stamp_to_ns(msg.header.stamp)
        frame = self._frame(stamp_ns)
        if frame is None:
            return
        try:
            frame.state = state_to_ndarray(msg, self.session.agent.online.size)
        except ImageConversionError as error:
            self._bad_states.report(error.kind, str(error))
            self._skip_frame(stamp_ns)
            return
        self._maybe_decide(stamp_ns, frame)

    def _skip_frame(self, stamp_ns: int) -> None:
        """Forget a frame without a usable state, and cut off the episode it would continue."""
        self._frames.drop(stamp_ns)
        # Between episodes the stall timer resets again: a camera sending only bad states
        # costs one reset per stall_timeout, not a loop of them.
        if (self.started and self.session.robot_in_episode(self.robot)
                and not self.session.done):
            self.session.abort_episode('bad state image', self.robot)
            self.begin_episode()

    def _on_error(self, msg: PointStamped) -> None:
        self._keep_error(msg, 'line_error')

    def _on_moment(self, msg: PointStamped) -> None:
        self._keep_error(msg, 'moment_error')

    def _keep_error(self, msg: PointStamped, part: str) -> None:
        stamp_ns = stamp_to_ns(msg.header.stamp)
        frame = self._frame(stamp_ns)
        if frame is None:
            return
        setattr(frame, part, msg)
        self._maybe_decide(stamp_ns, frame)

    def _on_ground_truth(self, msg: PointStamped) -> None:
        truth = decode_track_error(msg)
        frame = self._frame(truth.stamp_ns)
        if frame is not None:
            frame.ground_truth = truth

    def _maybe_decide(self, stamp_ns: int, frame: _Frame) -> None:
        if frame.state is None or frame.line_error is None or (
                self._needs_moment and frame.moment_error is None):
            return
        self._frames.take(stamp_ns)
        self.accept_frame(stamp_ns)
        if not self.started:
            return  # a frame from before our first reset: only its stamp matters
        self._stalls = 0
        if self not in self.fleet.active:
            self._current_track = None  # a restarted simulator has its own
            self.fleet.rejoin(self)  # this frame only says it is back: a reset follows
            return
        measurement = measurement_from_msgs(frame.line_error, frame.moment_error)
        self.fleet.offer(self, frame.state, measurement, frame.ground_truth)

    # --- episodes -----------------------------------------------------------------------
    @property
    def graph_ready(self) -> bool:
        """Tell whether a frame came through and the simulator's services are up."""
        return (self.last_stamp_ns is not None and self.reset_client.service_is_ready()
                and self._sim_parameters.service_is_ready())

    def begin_episode(self) -> None:
        """Ask the simulator for the session's next episode (track, seed, start pose)."""
        self.started = True
        self.in_flight = False
        plan = self.session.next_episode(self.robot)
        parameters = [Parameter('seed', value=plan.seed),
                      Parameter('reset_pose', value=plan.reset_pose)]
        if plan.track != self._current_track:
            parameters.append(Parameter('track', value=plan.track))
            self._current_track = plan.track
        self.rearm()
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
        self.reset_client.call_async(Trigger.Request())

    def stall_armed(self) -> bool:
        """Tell whether a stall matters: from the first episode on, in the fleet, till the stop."""
        return (self.started and self.fleet.stop_reason is None
                and self in self.fleet.active)

    def on_stall(self, idle_s: float) -> None:
        """Cut the episode off and begin the next one; in a fleet, leave it after a few."""
        self._stalls += 1
        if len(self.fleet.members) > 1 and self._stalls >= STALLS_TO_LEAVE:
            self.fleet.leave(self, f'no new frame for {idle_s:.1f} s after '
                                   f'{self._stalls - 1} resets in a row')
            return
        if self.session.robot_in_episode(self.robot):
            self.get_logger().warning(f'no new frame for {idle_s:.1f} s: cutting the episode '
                                      'off and resetting the simulator')
            self.session.abort_episode('stalled', self.robot)
        self.begin_episode()

    def stop(self, reason: str, exit_code: int = 0) -> None:
        """Make the spin loop end (first reason wins)."""
        self.fleet.stop(reason, exit_code)
