"""
``ros2 run dqn_agent train``: the product's main job.

With no arguments it starts the graph it needs as child processes (``fwmr_sim`` in lockstep,
``line_camera``, ``line_error_monitor``), on the user's ``ROS_DOMAIN_ID`` and localhost-only
discovery unless ``ROS_AUTOMATIC_DISCOVERY_RANGE`` says otherwise, then trains the DQN online
through that graph: every frame's DQN state and line error come in over DDS, every decision goes
out on ``/cmd_vel``, which steps the simulator one control period. ``--attach`` trains against
a graph that is already running instead.

Nothing is lost: checkpoints are written atomically every ``checkpoint_interval`` steps, on
Ctrl-C (SIGINT/SIGTERM), on SIGHUP (exit code 129), when a child process or the learner process
dies, and when a callback raises (exit code 1, one line naming the cause); ``--resume``
continues a run.
"""

import argparse
from datetime import datetime
import math
import os
from pathlib import Path
import signal
import sys
import time
import traceback
from typing import Optional

from fwmr_sim.track import track_spec_file
from geometry_msgs.msg import PointStamped, Twist
from line_camera.image_conversion import image_to_mono, ImageConversionError
from line_camera.line_camera_node import ThrottledErrorLog
from line_camera.node_runner import end_node, make_executor, parameter_help, prepare_process
from line_camera.parameters import declare_parameters
from line_camera.perception import LineMeasurement
from rcl_interfaces.srv import SetParameters
import rclpy
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import qos_profile_sensor_data
from rclpy.signals import SignalHandlerOptions
from sensor_msgs.msg import Image
from std_srvs.srv import Trigger

from .agent import LearnerError, SUPERVISED_SIGNALS
from .checkpoint import CheckpointError
from .config import ConfigError, describe, DqnConfig, parameter_names, preset, PRESETS
from .supervisor import ChildError, ChildSpec, describe_exit, GraphSupervisor
from .training import Decision, load_run_config, TrainingError, TrainingSession

NODE_NAME = 'dqn_agent'
SIM_NODE = 'fwmr_sim'
RUNS_DIR = Path('runs')
# Parameters of the node itself (the DQN hyperparameters come from DqnConfig).
NODE_PARAMETERS = {
    'stall_timeout': (5.0, 'Seconds without a new frame before the episode is cut off and the '
                           'simulator reset', (0.1, 3600.0)),
    'reset_service': (f'{SIM_NODE}/reset', 'std_srvs/Trigger service that starts an episode',
                      None),
    'simulator_node': (SIM_NODE, 'Node whose track and seed parameters are set before each '
                       'reset', None),
    'progress_period': (0.5, 'Seconds between progress bar updates', (0.05, 60.0)),
}
STARTUP_TIMEOUT_S = 60.0
# Frames of different stamps kept while their other half is on its way.
MAX_PENDING_FRAMES = 8
# Seconds between two log lines about one kind of bad state image (as line_camera's default).
BAD_STATE_LOG_INTERVAL_S = 5.0
ERROR_LOG = 'dqn_agent_error.log'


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


def hyperparameter_table(preset_name: str) -> dict:
    """Return the DQN hyperparameters as a parameter table, with the preset's defaults."""
    base = preset(preset_name)
    return {name: (getattr(base, name), *describe(name)) for name in parameter_names()}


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
        self.config = DqnConfig.from_ros_parameters(
            declare_parameters(self, hyperparameter_table(config_preset)))
        self.settings = declare_parameters(self, NODE_PARAMETERS)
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
        self._reset_client = self.create_client(Trigger, self.settings['reset_service'])
        self._sim_parameters = self.create_client(
            SetParameters, f"{self.settings['simulator_node']}/set_parameters")
        self.create_timer(min(1.0, self.settings['stall_timeout'] / 4), self._check_stall)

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
            frame.state = self._state_of(msg)
        except ImageConversionError as error:
            self._bad_states.report(error.kind, str(error))
            self._skip_frame(msg.header.stamp)
            return
        self._maybe_decide(msg.header.stamp, frame)

    def _state_of(self, msg: Image):
        """Return the DQN state of ``msg``; raise ImageConversionError for one of a wrong kind."""
        if msg.encoding != 'mono8':
            raise ImageConversionError('wrong_encoding', f'a DQN state is mono8, not '
                                       f'{msg.encoding[:20]!r}')
        state = image_to_mono(msg)
        size = self.session.agent.online.size
        if state.shape != (size, size):
            raise ImageConversionError('wrong_size', f'a DQN state of {msg.width}x{msg.height} '
                                       f'px (expected {size}x{size})')
        return state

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
        if silent < self.settings['stall_timeout']:
            return
        if not self._reset_client.service_is_ready():
            self.get_logger().warn(f"waiting for {self.settings['reset_service']}",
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


def _parse_arguments(argv) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        prog='ros2 run dqn_agent train',
        description='Train the DQN line follower online through the ROS 2 graph. '
                    'Hyperparameters are ROS parameters: --ros-args -p name:=value or '
                    '--params-file FILE (defaults: share/dqn_agent/config/train.yaml).',
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog=parameter_help({**hyperparameter_table('default'), **NODE_PARAMETERS}))
    parser.add_argument('--run-dir', type=Path,
                        help='where logs and checkpoints go (default: runs/<date-time>)')
    parser.add_argument('--resume', nargs='?', const='latest', metavar='RUN_DIR',
                        help='continue a run (default: the newest under runs/)')
    parser.add_argument('--preset', choices=sorted(PRESETS), default='default',
                        help="'paper' reproduces the paper exactly; 'default' is the corrected "
                             'setup (precision reward, Double DQN, Huber, 3-step returns, '
                             'random starts, both directions)')
    parser.add_argument('--attach', action='store_true',
                        help='train against a graph that is already running (start no children)')
    parser.add_argument('--record', action='store_true',
                        help='record the graph to <run-dir>/recording.mcap (monitor option)')
    parser.add_argument('--no-monitor', action='store_true',
                        help='start no line_error_monitor (no /diagnostics, no monitor.csv): '
                             'simulator, perception and agent alone, about 1 ms less CPU per '
                             'step')
    parser.add_argument('--no-progress', action='store_true', help='no progress bar')
    options = parser.parse_args(argv)
    if options.record and options.no_monitor:
        parser.error('--record is a monitor option: leave out --no-monitor')
    return options


def _run_dir(args: argparse.Namespace) -> Path:
    if args.resume == 'latest':
        runs = sorted(path.parent for path in RUNS_DIR.glob('*/last.pt'))
        if not runs:
            raise TrainingError(f'nothing to resume: no {RUNS_DIR}/*/last.pt')
        return runs[-1]
    if args.resume:
        return Path(args.resume)
    if args.run_dir:
        return args.run_dir
    return RUNS_DIR / datetime.now().strftime('%Y%m%d-%H%M%S')


def graph_children(config: DqnConfig, run_dir: Path, record: bool = False,
                   with_monitor: bool = True) -> list:
    """Return the child processes a training run starts."""
    first_track = config.train_tracks[0]
    monitor = {'csv_path': str(run_dir / 'monitor.csv'), 'use_sim_time': True}
    if record:
        monitor['record_path'] = str(run_dir / 'recording.mcap')
    children = [
        ChildSpec(SIM_NODE, 'fwmr_sim', 'fwmr_sim',
                  {'mode': 'lockstep', 'track': first_track, 'seed': config.seed,
                   'reset_pose': 'random' if config.random_start else 'start',
                   # The user's own track files, wherever they are, are set at run time.
                   'allow_any_track_path': any(map(track_spec_file, config.train_tracks))}),
        ChildSpec('line_camera', 'line_camera', 'line_camera', {'use_sim_time': True}),
    ]
    if with_monitor:
        children.append(ChildSpec('line_error_monitor', 'line_error_monitor', 'monitor', monitor))
    return children


class ProgressBar:
    """One status line: a live bar on a terminal, a log line every 10 s otherwise."""

    def __init__(self, stream=sys.stderr, enabled: bool = True):
        self._stream = stream
        self._live = enabled and stream.isatty()
        self._enabled = enabled
        self._last_log = 0.0

    def show(self, session: TrainingSession) -> None:
        """Draw the current progress, after the session's notices (shown even without a bar)."""
        for notice in session.take_notices():
            self.message(notice)
        if not self._enabled:
            return
        progress, health = session.progress(), session.health
        share = progress.steps / max(progress.total_steps, 1)
        eta = '--:--' if not math.isfinite(progress.eta_s) else \
            time.strftime('%H:%M:%S', time.gmtime(progress.eta_s))
        line = (f'{share:6.1%} | step {progress.steps:,}/{progress.total_steps:,} | '
                f'ep {progress.episodes} | eps {progress.epsilon:.2f} | '
                f'avg R {progress.mean_reward:7.2f} | {progress.steps_per_s:5.1f} steps/s | '
                f'ETA {eta} | fwd {health.forward_share:.0%} | '
                f'progress {health.progress_m:.1f} m'
                + (f' | {progress.evaluation}' if progress.evaluation else ''))
        if self._live:
            width = 28
            filled = int(share * width)
            self._write('\r[' + '#' * filled + '.' * (width - filled) + '] ' + line + '\033[K')
        elif time.monotonic() - self._last_log >= 10.0:
            self._last_log = time.monotonic()
            self._write(line + '\n')
        if health.warning:
            self.message(f'WARNING: {health.warning}', throttle_s=60.0)

    def message(self, text: str, throttle_s: float = 0.0) -> None:
        """Print a message on its own line without breaking the bar."""
        now = time.monotonic()
        if throttle_s and now - getattr(self, '_last_message', -math.inf) < throttle_s:
            return
        self._last_message = now
        self._write(('\r\033[K' if self._live else '') + text + '\n')

    def _write(self, text: str) -> None:
        # A closed terminal (SIGHUP) must not stop the save that follows.
        try:
            self._stream.write(text)
            self._stream.flush()
        except OSError:
            pass


def _wait_and_train(node: DqnTrainNode, executor, bar: ProgressBar, stop_signal: list) -> None:
    """Wait for the graph, then train until done or stopped (a callback's error propagates)."""
    deadline = time.monotonic() + STARTUP_TIMEOUT_S
    while not node.graph_ready and node.stop_reason is None and not stop_signal:
        if time.monotonic() > deadline:
            node.stop(f'no frame from the graph within {STARTUP_TIMEOUT_S:.0f} s (are '
                      'fwmr_sim and line_camera running on this ROS_DOMAIN_ID?)', 1)
        executor.spin_once(timeout_sec=0.1)
    if node.stop_reason is None and not stop_signal:
        node.create_timer(node.settings['progress_period'], lambda: bar.show(node.session))
        node.begin_episode()
    while rclpy.ok() and node.stop_reason is None and not stop_signal:
        executor.spin_once(timeout_sec=0.1)


def _failure(error: Exception, log_dir: Path) -> str:
    """Return one line naming an unexpected error; its traceback goes to ``log_dir``."""
    path = log_dir / ERROR_LOG
    try:
        log_dir.mkdir(parents=True, exist_ok=True)
        path.write_text(''.join(traceback.format_exception(error)))
        where = f' (traceback in {path})'
    except OSError:
        where = ''
    first_line = (str(error).splitlines() or [''])[0]
    if isinstance(error, LearnerError):
        return first_line + where
    return f'stopped by an error: {type(error).__name__}: {first_line}{where}'


def _signal_stop(signum: int) -> tuple:
    """Return the stop reason and exit code of a stop signal."""
    if signum == signal.SIGHUP:
        return 'stopped by SIGHUP (the terminal or session closed)', 128 + signum
    return f'stopped by {signal.Signals(signum).name}', 0


def _child_failure(child, code: int) -> str:
    """Return one line on a child that ended: how, why (its last line), where its log is."""
    why = child.last_line() if code > 0 else ''
    return (f"child process '{child.spec.name}' ended unexpectedly ({describe_exit(code)}"
            f"{': ' + why if why else ''}); its log: {child.log_path}")


def main(args=None) -> int:
    """Run a training job; return the process exit code."""
    argv = sys.argv if args is None else args
    options = _parse_arguments(rclpy.utilities.remove_ros_args(argv)[1:])
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    stop_signal = []

    def on_signal(signum, _frame):
        stop_signal.append(signum)
        if len(stop_signal) > 1:
            try:
                sys.stderr.write('\nstill saving the checkpoint, please wait...\n')
            except OSError:
                pass  # the terminal is gone (SIGHUP): saving goes on

    prepare_process()
    rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    for signum in SUPERVISED_SIGNALS:
        signal.signal(signum, on_signal)
    node = supervisor = session = None
    bar = ProgressBar(enabled=not options.no_progress)
    try:
        run_dir = _run_dir(options)
        resume = options.resume is not None
        node = DqnTrainNode(config_preset=options.preset)
        config = load_run_config(run_dir) if resume else node.config
        if resume and node.config.total_steps != preset(options.preset).total_steps:
            # A resumed run keeps its own settings; only an explicit total_steps extends it.
            config = DqnConfig.from_ros_parameters(
                {'total_steps': node.config.total_steps}, base=config)
        import torch

        torch.set_num_threads(config.torch_threads)
        session = TrainingSession(config, run_dir, resume=resume)
        node.session = session
        state = f'resumed at step {session.steps}' if resume else 'new run'
        bar.message(f'run directory: {run_dir} ({state}); '
                    f'ROS_DOMAIN_ID={os.environ.get("ROS_DOMAIN_ID", "0")}')
        for choice in session.agent.numerics.values():
            bar.message(f'numerics of the {choice.summary()}')
        if not options.attach:
            children = graph_children(config, run_dir, options.record, not options.no_monitor)
            supervisor = GraphSupervisor(children, run_dir / 'logs')
            supervisor.start(lambda child, code: node.stop(_child_failure(child, code), 1))
        executor = make_executor()
        executor.add_node(node)
        first_step = session.steps
        try:
            _wait_and_train(node, executor, bar, stop_signal)
        except Exception as error:  # noqa: B902 - whatever a callback raised, save the work
            node.stop(_failure(error, run_dir / 'logs'), 1)
        if stop_signal:
            node.stop(*_signal_stop(stop_signal[0]))
        if session.steps == first_step:
            # A new run that failed at its start leaves no step-0 checkpoint in the way of
            # running the same command again.
            bar.message(f'{node.stop_reason}; nothing trained, no checkpoint written')
            return node.exit_code
        if session.done and session.evaluating is not None:
            bar.message(f'waiting for the held-out evaluation of step {session.evaluating:,}')
            session.finish_evaluation()
            for notice in session.take_notices():
                bar.message(notice)
        path = session.save()
        reason, lost = node.stop_reason, session.agent.learner_lost
        if lost is not None and lost not in reason:
            reason, node.exit_code = f'{reason}; {lost}', node.exit_code or 1
        bar.message(f'{reason}; checkpoint saved: {path} (step {session.steps}, '
                    f'{session.episodes} episodes)')
        if node.exit_code == 0 and not stop_signal:
            bar.message(f'resume with: ros2 run dqn_agent train --resume {run_dir}')
        return node.exit_code
    except (ConfigError, CheckpointError, TrainingError, ChildError) as error:
        bar.message(f'error: {error}')
        return 1
    finally:
        if node is not None and rclpy.ok():
            node.publish_stop()
        if supervisor is not None:
            supervisor.stop()
        if session is not None:
            session.close()
        end_node(node)


if __name__ == '__main__':
    sys.exit(main())
