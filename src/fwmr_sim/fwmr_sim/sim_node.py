"""
Node ``fwmr_sim``: the simulated four-wheel robot and its camera, in lockstep or real time.

Subscribes ``/cmd_vel`` (``geometry_msgs/Twist``; ``linear.x`` and ``angular.z`` are used).
Publishes, all stamped with the simulation time, in this order (what a lockstep controller
waits for first): ``/camera/image_raw`` (rgb8, sensor QoS, ``camera_optical_frame``),
``/ground_truth/track_error`` (``PointStamped``: x cross-track m, y progress m, z laps),
``/camera/camera_info``, ``/odom`` (true pose, ``odom`` -> ``base_link``) and ``/clock``; the
ground truth, camera info and odometry only while someone subscribes. Service ``~/reset``
(``std_srvs/Trigger``) starts a new episode and answers after its first frame is out.

* ``mode: lockstep`` (training): every ``/cmd_vel`` advances exactly one control period and
  publishes the new frame. With no command for ``lockstep_republish_period`` s the last frame
  and its messages go out again with the SAME stamp, so a lost best-effort frame never stalls
  the loop (a controller answers each stamp at most once).
* ``mode: realtime`` (watching, driving): a wall-clock timer steps every ``control_period`` s
  with the latest command; a command older than ``cmd_timeout`` s stops the robot.

A NaN or infinite command is replaced by zero velocity with a (throttled) warning; finite
commands are clipped to the speed limits. Run the other nodes with ``use_sim_time:=true``.

A ``track`` set at run time (SetParameters, which any peer on the domain may call) loads in a
thread of its own, bounded in time by the track loader, while the simulator goes on stepping
and publishing; the answer says why a track was refused. Such a track's files must lie in the
working directory unless the node was started with ``allow_any_track_path:=true``.
"""

from collections import OrderedDict
from dataclasses import dataclass
import math
import sys
import threading
import time
from typing import Dict, Optional, Tuple

from builtin_interfaces.msg import Time
from fwmr_sim.builtin_tracks import BUILTIN_TRACKS
from fwmr_sim.simulation import FwmrSimulation, SimConfig
from fwmr_sim.track import TrackError
from fwmr_sim.track_specs import resolve_track
from geometry_msgs.msg import PointStamped, Twist
from line_follow_contract.image_conversion import ndarray_to_image
from line_follow_contract.message_codecs import (encode_track_error,
                                                 NANOSECONDS_PER_SECOND, stamp_from_ns)
from line_follow_contract.parameters import declare
from line_follow_contract.runtime import run_node
from line_follow_contract.settings import parameter_table, setting, Settings
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter_service import ParameterService
from rclpy.qos import qos_profile_sensor_data, QoSProfile
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import CameraInfo, Image
from std_msgs.msg import Header
from std_srvs.srv import Trigger

NODE_NAME = 'fwmr_sim'
CAMERA_FRAME = 'camera_optical_frame'
ODOM_FRAME = 'odom'
BASE_FRAME = 'base_link'
TRACK_FRAME = 'track'
MODES = ('lockstep', 'realtime')
RESET_POSES = ('start', 'random', 'join')
# Parameters a running simulator takes; the others are fixed at start-up.
RUNTIME_PARAMETERS = ('track', 'seed', 'reset_pose', 'use_sim_time')
# Reliable with room for bursts: every lockstep command and every step's messages count.
STEP_QOS = QoSProfile(depth=10)
WARNING_THROTTLE_S = 5.0
# How long a stop waits for the parameter services' thread to leave its wait (it wakes at once).
PARAMETER_THREAD_JOIN_S = 2.0
# Simulations kept for switching tracks (a PyBullet world and a floor texture, 35-65 MB
# each): the default training set of 12 track specs fits, as it must, since training names
# them in turn and a smaller LRU cache would rebuild a world (0.3-1.3 s) every episode; past
# that the least recently used one is closed, so a peer naming ever new tracks cannot grow
# the process without bound.
SIMULATION_CACHE_SIZE = 12


@dataclass(frozen=True)
class SimNodeSettings(Settings):
    """The node's own settings; the simulation's are ``SimConfig``."""

    track: str = setting(
        'default', 'track: a built-in name (' + ', '.join(BUILTIN_TRACKS) + '), seed:N '
        '(procedural) or a map_server-style track YAML path; prefix reversed: to drive it the '
        'other way')
    mode: str = setting(
        'lockstep', "'lockstep': each /cmd_vel advances one control period; 'realtime': a "
        'wall-clock timer steps with the latest command', choices=MODES)
    reset_pose: str = setting(
        'start', "where episodes start: 'start' (the track's start pose), 'random' (a seeded "
        "random pose on the line) or 'join' (0.3-1.2 m before the track's join, a turn of "
        "more than 120 degrees within 20 cm; 'random' on a track without one)",
        choices=RESET_POSES)
    cmd_timeout: float = setting(
        0.5, 'realtime: a command older than this (s, wall clock) stops the robot', 0.01, 60.0)
    lockstep_republish_period: float = setting(
        0.5, 'lockstep: with no command for this long (s, wall clock) the last frame and its '
        'messages are published again with the same stamp', 0.05, 60.0)
    allow_any_track_path: bool = setting(
        False, 'let a track set at run time name files anywhere (absolute paths, ..); off, its '
        "YAML must lie in the working directory and its image in the YAML's folder, so that "
        'a peer cannot probe which files exist')


PARAMETERS = parameter_table(SimNodeSettings, SimConfig)


class _ServicesElsewhere:
    """
    A node as ParameterService sees it, whose services are created on another node.

    rclpy answers SetParameters in the thread that spins the node holding the service, and a
    new track takes up to seconds to load: with the parameter services on a hidden node that
    a thread of its own spins, the simulator's executor goes on stepping and publishing, and
    its main loop sees Ctrl-C, while the answer still waits for the load and its outcome.
    """

    def __init__(self, node: Node, host: Node):
        self._node, self._host = node, host

    def create_service(self, *args, **kwargs):
        """Create the service on the host node."""
        return self._host.create_service(*args, **kwargs)

    def __getattr__(self, name: str):
        return getattr(self._node, name)


class FwmrSimNode(Node):
    """The simulated robot: /cmd_vel in; camera, odometry, ground truth and /clock out."""

    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, start_parameter_services=False, **kwargs)
        # One simulation per track, kept (least recently used first): training switches
        # tracks between episodes. The lock: run-time tracks load in the parameter thread.
        self._simulations: Dict[str, FwmrSimulation] = OrderedDict()
        self._simulations_lock = threading.Lock()
        self.sim = self._next_simulation = None
        settings = declare(self, SimNodeSettings)
        self.mode = settings.mode
        self.reset_pose = settings.reset_pose
        self._cmd_timeout = settings.cmd_timeout
        self._republish_period = settings.lockstep_republish_period
        config = self._config = declare(self, SimConfig)
        self._confined = not settings.allow_any_track_path
        self.sim = self._use_next(settings.track, confined=False)
        track = self.sim.track
        self._next_seed: Optional[int] = None
        # Stamps keep increasing across episodes (the sim time restarts at 0 on reset), so
        # /clock never jumps back and every frame's stamp is unique.
        self._episode_time_offset = 0.0
        self.episode = 0
        self._image_msg: Optional[Image] = None
        self._last_publish = -math.inf
        self._latest_command: Tuple[float, float] = (0.0, 0.0)
        self._latest_command_time = -math.inf

        self._publishers = [
            self.create_publisher(Image, 'camera/image_raw', qos_profile_sensor_data),
            self.create_publisher(PointStamped, 'ground_truth/track_error', STEP_QOS),
            self.create_publisher(CameraInfo, 'camera/camera_info', qos_profile_sensor_data),
            self.create_publisher(Odometry, 'odom', STEP_QOS),
            self.create_publisher(ClockMsg, '/clock', STEP_QOS),
        ]
        self._camera_info = self._make_camera_info()
        self.create_subscription(Twist, 'cmd_vel', self._on_cmd_vel, STEP_QOS)
        self.create_service(Trigger, '~/reset', self._on_reset)
        # Wall-clock timers: the node is the clock, so they must not wait on sim time.
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        if self.mode == 'lockstep':
            self.create_timer(self._republish_period / 4.0, self._on_republish_timer,
                              clock=steady)
        else:
            self.create_timer(config.control_period, self._on_realtime_timer, clock=steady)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self._parameter_host = Node(f'_{self.get_name()}_parameters',
                                    namespace=self.get_namespace(), context=self.context,
                                    use_global_arguments=False, start_parameter_services=False)
        self._parameter_view = _ServicesElsewhere(self, self._parameter_host)
        ParameterService(self._parameter_view)
        self._parameter_executor = SingleThreadedExecutor(context=self.context)
        self._parameter_executor.add_node(self._parameter_host)
        self._parameter_thread = threading.Thread(
            target=self._spin_parameter_services, name='parameter services', daemon=True)
        self._parameter_thread.start()
        self.start_episode()
        self.get_logger().info(
            f'{self.mode} on track {track.name!r} ({track.length:.2f} m), renderer '
            f'{config.renderer}, {config.image_width}x{config.image_height}, control period '
            f'{config.control_period} s')

    def _spin_parameter_services(self) -> None:
        try:
            self._parameter_executor.spin()
        except Exception:
            # Shutting down while a request was being answered; anything else is a fault.
            if self.context.ok():
                raise

    def _use_next(self, track_spec: str, confined: bool) -> FwmrSimulation:
        """Make the simulation of a track spec the next episode's, building it the first time."""
        with self._simulations_lock:
            if track_spec in self._simulations:
                return self._select(track_spec)
        # Built outside the lock: the executor thread must not wait for a load to reset.
        built = FwmrSimulation(resolve_track(track_spec, confined=confined), self._config)
        with self._simulations_lock:
            if track_spec not in self._simulations:
                self._simulations[track_spec], built = built, None
            simulation = self._select(track_spec)
        if built is not None:
            built.close()  # the other thread built one meanwhile
        return simulation

    def _select(self, track_spec: str) -> FwmrSimulation:
        """Make a kept simulation the next one; close the least recently used beyond the cap."""
        self._simulations.move_to_end(track_spec)
        simulation = self._next_simulation = self._simulations[track_spec]
        for spec, old in list(self._simulations.items()):
            if len(self._simulations) <= SIMULATION_CACHE_SIZE:
                break
            if old is not self.sim and old is not simulation:
                del self._simulations[spec]
                old.close()
        return simulation

    def _on_set_parameters(self, parameters) -> SetParametersResult:
        """Accept ``track``, ``seed`` and ``reset_pose`` changes; they apply at the next reset."""
        for parameter in parameters:
            if parameter.name == 'track':
                try:
                    self._use_next(parameter.value, self._confined)
                except (TrackError, ValueError) as error:
                    return SetParametersResult(successful=False, reason=str(error))
                except Exception as error:
                    # Any peer names the track: what it breaks refuses that change only,
                    # instead of ending the thread that serves every parameter request.
                    reason = f'track {parameter.value!r} failed to load: {error!r}'[:500]
                    self.get_logger().error(reason)
                    return SetParametersResult(successful=False, reason=reason)
            elif parameter.name == 'seed':
                self._next_seed = int(parameter.value)
            elif parameter.name == 'reset_pose':
                if parameter.value not in RESET_POSES:
                    return SetParametersResult(
                        successful=False, reason=f'reset_pose must be one of {RESET_POSES}')
                self.reset_pose = parameter.value
            elif parameter.name not in RUNTIME_PARAMETERS:
                return SetParametersResult(
                    successful=False, reason=f'{parameter.name} can only be set at start-up')
        return SetParametersResult(successful=True)

    def start_episode(self) -> str:
        """Reset the simulation per ``reset_pose``, publish the first frame; describe it."""
        if self.episode > 0:
            self._episode_time_offset += self.sim.sim_time + self._config.control_period
        with self._simulations_lock:
            self.sim = self._next_simulation
        self.sim.reset(seed=self._next_seed, random_start=self.reset_pose != 'start',
                       before_join=self.reset_pose == 'join')
        self._next_seed = None
        self.episode += 1
        self._latest_command = (0.0, 0.0)
        self._latest_command_time = -math.inf
        self._publish_step()
        x, y, yaw = self.sim.pose
        return (f'episode {self.episode} on {self.sim.track.name!r} at the {self.reset_pose} '
                f'pose x={x:.3f} m '
                f'y={y:.3f} m yaw={yaw:.3f} rad')

    def _on_reset(self, request: Trigger.Request, response: Trigger.Response):
        response.message = self.start_episode()
        response.success = True
        self.get_logger().info(response.message)
        return response

    def _on_cmd_vel(self, msg: Twist) -> None:
        if self.mode == 'lockstep':
            self._step(msg.linear.x, msg.angular.z)
        else:
            self._latest_command = (msg.linear.x, msg.angular.z)
            self._latest_command_time = time.monotonic()

    def _on_realtime_timer(self) -> None:
        if time.monotonic() - self._latest_command_time > self._cmd_timeout:
            self._step(0.0, 0.0)
        else:
            self._step(*self._latest_command)

    def _on_republish_timer(self) -> None:
        if time.monotonic() - self._last_publish >= self._republish_period:
            self._publish_again()

    def _step(self, linear_x: float, angular_z: float) -> None:
        try:
            self.sim.step(linear_x, angular_z)
        except ValueError as error:
            self.get_logger().warning(f'{error}: driving with zero velocity instead',
                                      throttle_duration_sec=WARNING_THROTTLE_S)
            self.sim.step(0.0, 0.0)
        self._publish_step()

    def _publish_step(self) -> None:
        """Render the current step's frame and publish it with the step's other messages."""
        seconds = self._episode_time_offset + self.sim.sim_time
        header = Header(stamp=stamp_from_ns(round(seconds * NANOSECONDS_PER_SECOND)),
                        frame_id=CAMERA_FRAME)
        self._image_msg = ndarray_to_image(self.sim.render(), 'rgb8', header)
        self._publish_again()

    def _ground_truth_msg(self, stamp: Time) -> PointStamped:
        truth = self.sim.ground_truth()
        return encode_track_error(Header(stamp=stamp, frame_id=TRACK_FRAME),
                                  truth.cross_track_m, truth.progress_m, truth.laps)

    def _odometry_msg(self, stamp: Time) -> Odometry:
        state = self.sim.body_state()
        msg = Odometry(header=Header(stamp=stamp, frame_id=ODOM_FRAME),
                       child_frame_id=BASE_FRAME)
        pose = msg.pose.pose
        pose.position.x, pose.position.y, pose.position.z = (float(v) for v in state.position)
        (pose.orientation.x, pose.orientation.y, pose.orientation.z,
         pose.orientation.w) = state.quaternion
        twist = msg.twist.twist
        twist.linear.x, twist.linear.y, twist.linear.z = (
            float(v) for v in state.linear_velocity)
        twist.angular.x, twist.angular.y, twist.angular.z = (
            float(v) for v in state.angular_velocity)
        return msg

    def _publish_again(self) -> None:
        """Publish the current step's messages, all stamped with the frame's sim time."""
        image, ground_truth, camera_info, odometry, clock = self._publishers
        header = self._image_msg.header
        image.publish(self._image_msg)
        # The others only while someone listens: in the lockstep training graph every message
        # costs the loop time, and camera_info and odom have no subscriber there.
        if ground_truth.get_subscription_count() > 0:
            ground_truth.publish(self._ground_truth_msg(header.stamp))
        if camera_info.get_subscription_count() > 0:
            self._camera_info.header = header
            camera_info.publish(self._camera_info)
        if odometry.get_subscription_count() > 0:
            odometry.publish(self._odometry_msg(header.stamp))
        clock.publish(ClockMsg(clock=header.stamp))
        self._last_publish = time.monotonic()

    def _make_camera_info(self) -> CameraInfo:
        camera = self.sim.camera
        k = camera.intrinsics
        info = CameraInfo(width=camera.width, height=camera.height,
                          distortion_model='plumb_bob')
        info.d = [0.0] * 5
        info.k = [float(v) for v in k.flatten()]
        info.r = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
        info.p = [k[0, 0], 0.0, k[0, 2], 0.0, 0.0, k[1, 1], k[1, 2], 0.0, 0.0, 0.0, 1.0, 0.0]
        return info

    def destroy_node(self) -> None:
        """Close the simulations and the parameter services with the node."""
        if hasattr(self, '_parameter_thread'):
            # The thread must be out of its wait before the node goes: a wait still running
            # as the interpreter ends aborts the process ('terminate called without an active
            # exception', exit code 134, on about half of the Ctrl-Cs). A track still loading
            # there is not waited for: it ends with the process.
            self._parameter_executor.shutdown(timeout_sec=0.0)
            self._parameter_thread.join(timeout=PARAMETER_THREAD_JOIN_S)
            self._parameter_host.destroy_node()
        with self._simulations_lock:
            for sim in self._simulations.values():
                sim.close()
            self._simulations.clear()
        super().destroy_node()


def main(args=None) -> int:
    """Run the simulator node until Ctrl-C; exit 1 with one error line on a bad setting."""
    return run_node(NODE_NAME, FwmrSimNode, args, summary=FwmrSimNode.__doc__,
                    parameters=PARAMETERS)


if __name__ == '__main__':
    sys.exit(main())
