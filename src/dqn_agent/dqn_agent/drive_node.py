"""
``ros2 run dqn_agent drive``: drive /cmd_vel with the greedy policy of a checkpoint.

Subscribes the DQN state ``/line_camera/state`` (mono8, the checkpoint network's input size,
which the started line_camera is given as ``state_size``) and answers every new frame
stamp exactly once with a Twist, which is what the simulator's lockstep mode needs. A
checkpoint trained with ``state_marks`` needs each frame's ``/line_error`` as well (the side
a lost line was last seen on): the node then pairs the two by stamp and answers the pair. A frame
whose stamp goes back in time, or comes after a gap, starts a new episode (the frame stack is
refilled). With no new frame for ``stall_timeout`` s it calls the simulator's reset service,
and on stop it sends a zero Twist (:class:`line_follow_contract.lockstep.LockstepController`).
A missing or unusable checkpoint is a clear error and exit code 1.

Unless ``start_graph`` is false it also starts, as child processes, the simulator on ``track``
(in ``mode``: ``realtime`` to watch, ``lockstep`` to run as fast as the computer allows) and
line_camera, so one command drives a checkpoint on any built-in, seeded or YAML track; a child
that dies ends the drive with exit code 1. It refuses (exit code 1) to start them beside a
simulator already running on its ROS domain, as ``train`` does.
"""

from dataclasses import dataclass
import os
from pathlib import Path
import signal
import sys
import tempfile
import time

from geometry_msgs.msg import PointStamped
from line_camera.measurement_codec import measurement_from_msgs
from line_follow_contract.image_conversion import ImageConversionError, state_to_ndarray
from line_follow_contract.launcher import ChildSpec, describe_exit
from line_follow_contract.lockstep import LockstepController, LockstepSettings, PendingFrames
from line_follow_contract.message_codecs import stamp_to_ns
from line_follow_contract.runtime import run_node
from line_follow_contract.settings import parameter_table, setting
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import Image
import torch

from .checkpoint import CheckpointError
from .config import NUMERICS_SETTINGS
from .policy import GreedyPolicy
from .supervisor import GraphSupervisor, nodes_already_running

NODE_NAME = 'dqn_drive'


@dataclass(frozen=True)
class DriveSettings(LockstepSettings):
    """Every setting of the drive node."""

    checkpoint: str = setting('', 'Checkpoint (.pt) whose greedy policy drives')
    device: str = setting('cpu', "torch device of the network ('cpu', 'cuda')")
    torch_threads: int = setting(1, 'torch intra-op threads', 1, 64)
    numerics: str = setting(
        'auto', 'How the network computes: auto = the fastest timed on this machine (cached), '
        'measure = time again, or one dqn_agent.numerics candidate', choices=NUMERICS_SETTINGS)
    episode_gap_s: float = setting(
        1.0, 'A frame this much later than the previous one (or earlier) starts a new episode',
        0.0, 3600.0)
    start_graph: bool = setting(
        True, 'Start fwmr_sim and line_camera as child processes (false: drive a graph that '
        'is already running)')
    track: str = setting(
        'default', "Track of the started simulator: a built-in name, 'seed:N' or a track YAML "
        "path, optionally prefixed 'reversed:'")
    mode: str = setting('realtime', 'Mode of the started simulator',
                        choices=('realtime', 'lockstep'))


PARAMETERS = parameter_table(DriveSettings)


class DqnDriveNode(LockstepController):
    """Greedy DQN driver: /line_camera/state in, /cmd_vel out, one command per frame."""

    def __init__(self, **kwargs) -> None:
        discovery_started = time.monotonic()
        super().__init__(NODE_NAME, DriveSettings, **kwargs)
        settings = self.settings
        self.policy: GreedyPolicy | None = None
        if settings.checkpoint:
            torch.set_num_threads(settings.torch_threads)
            try:
                torch.empty(0, device=settings.device)
            except (RuntimeError, ValueError) as error:
                raise ValueError(f'device {settings.device!r} is not usable: {error}') from None
            self.policy = GreedyPolicy.from_checkpoint(settings.checkpoint, settings.device,
                                                       settings.numerics)
            self.get_logger().info(f'driving with {settings.checkpoint} (actions '
                                   f'{", ".join(self.policy.names)}; numerics '
                                   f'{self.policy.network.numerics.name}; state '
                                   f'{self.policy.network.size} px)')
        self._episode_gap_ns = int(settings.episode_gap_s * 1e9)
        # Frames waiting for their other half (state marks): [state, measurement].
        self._pending = PendingFrames(lambda: [None, None])
        self.create_subscription(Image, 'line_camera/state', self._on_state,
                                 qos_profile_sensor_data)
        if self.policy is not None and self.policy.needs_measurement:
            self.create_subscription(PointStamped, 'line_error', self._on_line_error, 10)
        self.supervisor: GraphSupervisor | None = None
        self.child_failure = ''
        if settings.start_graph and self.policy is not None:
            self._refuse_a_running_graph(discovery_started)
            self._start_graph(settings.track, settings.mode)

    def _refuse_a_running_graph(self, since: float) -> None:
        """Raise ValueError when the simulator this drive would start already runs."""
        if nodes_already_running(self, {'/fwmr_sim'}, since):
            raise ValueError(
                f'/fwmr_sim already runs on ROS_DOMAIN_ID={os.environ.get("ROS_DOMAIN_ID", "0")} '
                '(a training, or a graph started by hand): the simulator this drive would '
                'start would take its commands. Stop it, give this drive a domain of its own '
                '(ROS_DOMAIN_ID=N ros2 run dqn_agent drive ...), or drive that graph with -p '
                'start_graph:=false')

    def _start_graph(self, track: str, mode: str) -> None:
        log_dir = Path(tempfile.mkdtemp(prefix='dqn_drive_'))
        self.supervisor = GraphSupervisor([
            ChildSpec('fwmr_sim', 'fwmr_sim', 'fwmr_sim', {'track': track, 'mode': mode}),
            ChildSpec('line_camera', 'line_camera', 'line_camera',
                      {'use_sim_time': mode == 'lockstep',
                       'state_size': self.policy.network.size}),
        ], log_dir)
        self.supervisor.start(self._on_child_exit)
        self.get_logger().info(f'started fwmr_sim ({mode}, track {track!r}) and line_camera; '
                               f'their logs: {log_dir}')

    def _on_child_exit(self, child, code: int) -> None:
        if self.child_failure:
            return  # the first child to end is the cause; the stop is on its way
        self.child_failure = (f"child process '{child.spec.name}' ended unexpectedly "
                              f'({describe_exit(code)}); its log: {child.log_path}')
        self.get_logger().error(self.child_failure)
        os.kill(os.getpid(), signal.SIGTERM)

    def _on_state(self, msg: Image) -> None:
        if self.policy is None:
            return
        stamp_ns = stamp_to_ns(msg.header.stamp)
        if stamp_ns == self.last_stamp_ns:
            return
        try:
            state = state_to_ndarray(msg, self.policy.network.size)
        except ImageConversionError as error:
            self.get_logger().warning(f'skipping a bad state image: {error}',
                                      throttle_duration_sec=5.0)
            return
        if self.policy.needs_measurement:
            self._pair(stamp_ns, 0, state)
        else:
            self._drive(stamp_ns, state, None)

    def _on_line_error(self, msg: PointStamped) -> None:
        self._pair(stamp_to_ns(msg.header.stamp), 1, measurement_from_msgs(msg))

    def _pair(self, stamp_ns: int, part: int, value) -> None:
        """Keep one half of a frame; drive once both halves of a stamp are in."""
        if stamp_ns == self.last_stamp_ns:
            return
        halves = self._pending.parts(stamp_ns)
        halves[part] = value
        if all(half is not None for half in halves):
            self._drive(stamp_ns, *self._pending.take(stamp_ns))

    def _drive(self, stamp_ns: int, state, measurement) -> None:
        last = self.last_stamp_ns
        if not self.accept_frame(stamp_ns):
            return
        if last is None or stamp_ns < last or stamp_ns - last > self._episode_gap_ns:
            self.policy.reset()
        self.publish_command(*self.policy.command(state, measurement))

    def stop(self) -> None:
        """Send a zero Twist so the robot does not keep the last command; stop the children."""
        self.publish_stop()
        if self.supervisor is not None:
            self.supervisor.stop()


def _node_with_policy() -> DqnDriveNode:
    """Build the node; a missing or unusable checkpoint is a user error (ValueError)."""
    try:
        node = DqnDriveNode()
    except CheckpointError as error:
        raise ValueError(str(error)) from None
    if node.policy is None:
        node.destroy_node()
        raise ValueError('no checkpoint given: use --ros-args -p checkpoint:=RUN_DIR/last.pt')
    return node


def main(args: list[str] | None = None) -> int:
    """Drive until Ctrl-C / SIGTERM (then a zero Twist); 1 on a bad checkpoint or dead child."""
    failures = []

    def stop(node: DqnDriveNode) -> None:
        node.stop()
        failures.append(node.child_failure)

    code = run_node(NODE_NAME, _node_with_policy, args=args, on_stop=stop,
                    summary=__doc__.strip().splitlines()[0], parameters=PARAMETERS)
    return 1 if any(failures) else code


if __name__ == '__main__':
    sys.exit(main())
