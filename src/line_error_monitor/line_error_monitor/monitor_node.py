"""
Node ``line_error_monitor``: tracking statistics on ``/diagnostics``, CSV logs, MCAP recording.

Subscribes ``/line_error`` (and ``/ground_truth/track_error`` when a simulator publishes it,
paired by stamp), keeps :class:`~line_error_monitor.statistics.TrackingStatistics` and every
``publish_period`` s publishes one ``diagnostic_msgs/DiagnosticStatus`` named
``line_error_monitor: tracking`` with the summary as key/values (progress first).
"""

import csv
from dataclasses import dataclass
import io
import math
import os
import sys
from typing import Callable, Dict, List, Optional, Sequence

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PointStamped, Twist
from line_error_monitor.pairing import EpisodeWatcher, StampPairer
from line_error_monitor.recording import McapRecorder, RecordingError
from line_error_monitor.statistics import SUMMARY_KEYS, TrackingStatistics
from line_follow_contract.csv_cells import csv_cell
from line_follow_contract.message_codecs import decode_line_error, decode_track_error
from line_follow_contract.parameters import declare
from line_follow_contract.runtime import run_node
from line_follow_contract.settings import parameter_table, ParameterError, setting, Settings
from nav_msgs.msg import Odometry
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data, QoSProfile
from sensor_msgs.msg import Image

NODE_NAME = 'line_error_monitor'
STATUS_NAME = 'line_error_monitor: tracking'
HARDWARE_ID = 'sim'
LINE_ERROR_TOPIC = 'line_error'
GROUND_TRUTH_TOPIC = 'ground_truth/track_error'
IMAGE_TOPIC = 'camera/image_raw'
RECORDED_TOPICS = {
    IMAGE_TOPIC: Image,
    LINE_ERROR_TOPIC: PointStamped,
    'cmd_vel': Twist,
    'odom': Odometry,
    GROUND_TRUTH_TOPIC: PointStamped,
}
STEP_COLUMNS = ('stamp_s', 'episode', 'error_px', 'setpoint_px', 'seen', 'cross_track_m',
                'progress_m', 'laps')
SUMMARY_COLUMNS = ('stamp_s', 'episode', 'level') + SUMMARY_KEYS
# Reliable with room for a burst: per-frame topics must not silently drop steps.
STEP_QOS = QoSProfile(depth=100)
# CSV rows buffered before they are written even without a flush.
CSV_BUFFER_BYTES = 1 << 16


@dataclass(frozen=True)
class MonitorSettings(Settings):
    """Every setting of the monitor node."""

    publish_period: float = setting(
        1.0, 'seconds between two /diagnostics messages (node clock: sim time with '
        'use_sim_time)', 0.01, 3600.0)
    window: int = setting(
        0, 'statistics over the last N steps; 0 = all steps (since start, or since the episode '
        'start with reset_on_episode)', 0, 10_000_000)
    reset_on_episode: bool = setting(
        False, 'clear the statistics when an episode restart is seen in the ground truth '
        '(progress jump or lap count drop)')
    episode_jump: float = setting(
        0.5, 'progress change in m between two steps that marks an episode restart',
        0.01, 1000.0)
    moving_threshold: float = setting(
        0.005, 'progress in m per step above which a step counts as moving', 0.0, 1.0)
    warn_lost_share: float = setting(
        0.2, 'WARN when the share of lost-line steps reaches this (at most error_lost_share)',
        0.0, 1.0)
    error_lost_share: float = setting(
        0.5, 'ERROR when the share of lost-line steps reaches this', 0.0, 1.0)
    warn_moving_share: float = setting(
        0.1, 'WARN when the share of moving steps is below this (the robot parks); 0 disables',
        0.0, 1.0)
    csv_path: str = setting('', 'CSV file of one row per step; empty = off')
    summary_csv_path: str = setting(
        '', 'CSV file of one summary row per publish period; empty = off')
    record_path: str = setting(
        '', 'MCAP file recording ' + ', '.join(RECORDED_TOPICS) + '; empty = off')

    def check(self) -> None:
        """Refuse a WARN level above the ERROR level."""
        if self.warn_lost_share > self.error_lost_share:
            raise ParameterError('warn_lost_share must not exceed error_lost_share')


PARAMETERS = parameter_table(MonitorSettings)


class MonitorSetupError(ValueError):
    """The node cannot start with the given parameters (unwritable file, bad thresholds)."""


def diagnostic_level(summary: Dict[str, float], warn_lost_share: float,
                     error_lost_share: float, warn_moving_share: float) -> tuple:
    """Return ``(level, message)`` for a summary: OK, WARN (many lost, parked) or ERROR."""
    if summary['steps'] == 0:
        return DiagnosticStatus.WARN, f'no {LINE_ERROR_TOPIC} received yet'
    lost = summary['lost_share']
    text = (f"progress {summary['progress_m']:.2f} m, {summary['laps']:g} laps, "
            f"RMSE {summary['rmse_px']:.1f} px, lost {lost:.0%} of {summary['steps']} steps")
    if lost >= error_lost_share:
        return DiagnosticStatus.ERROR, 'line lost too often: ' + text
    if lost >= warn_lost_share:
        return DiagnosticStatus.WARN, 'line lost often: ' + text
    moving = summary['moving_share']
    if warn_moving_share > 0.0 and not math.isnan(moving) and moving < warn_moving_share:
        return DiagnosticStatus.WARN, f'robot hardly advances (moving {moving:.0%}): ' + text
    return DiagnosticStatus.OK, text


class _CsvLog:
    """
    A CSV file with a header row, written in whole rows on ``flush``.

    A write that fails (a full disk, a file size limit) is logged once; the file is cut back
    to its last complete row and written no more, and the node goes on without it.
    """

    def __init__(self, path: str, columns: Sequence[str], log: Callable[[str], None]):
        try:
            self._fd: Optional[int] = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC,
                                              0o666)
        except OSError as error:
            raise MonitorSetupError(f'cannot write CSV {path}: {error.strerror}') from None
        self._path = path
        self._log = log
        self._complete_bytes = 0
        self._rows = io.StringIO()
        self._writer = csv.writer(self._rows)
        self._writer.writerow(columns)

    def write(self, row: Sequence) -> None:
        if self._fd is None:
            return
        self._writer.writerow([csv_cell(value) for value in row])
        if self._rows.tell() >= CSV_BUFFER_BYTES:
            self.flush()

    def flush(self) -> None:
        if self._fd is None or self._rows.tell() == 0:
            return
        data = self._rows.getvalue().encode()
        self._rows.seek(0)
        self._rows.truncate()
        written = 0
        try:
            while written < len(data):
                written += os.write(self._fd, memoryview(data)[written:])
        except OSError as error:
            self._log(f'cannot write CSV {self._path} ({error.strerror}): it ends at its last '
                      'complete row and gets no more rows; the statistics go on')
            # The rows that made it whole stay: cut after the last line end written.
            self._complete_bytes += data.rfind(b'\n', 0, written) + 1
            try:
                os.ftruncate(self._fd, self._complete_bytes)
            except OSError:
                pass
            self._close_file()
            return
        self._complete_bytes += written

    def _close_file(self) -> None:
        try:
            os.close(self._fd)
        except OSError:
            pass
        self._fd = None

    def close(self) -> None:
        self.flush()
        if self._fd is not None:
            self._close_file()


class LineErrorMonitorNode(Node):
    """Tracking statistics of ``/line_error`` (+ ground truth) on ``/diagnostics``, CSV, MCAP."""

    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        self._outputs: List = []
        try:
            self._setup()
        except Exception:
            # A refused setting must not leave open files or a half-built node in the graph.
            self._close_outputs()
            Node.destroy_node(self)
            raise

    def _setup(self) -> None:
        config = self.config = declare(self, MonitorSettings)
        self.statistics = TrackingStatistics(config.window, config.moving_threshold)
        self._pairer = StampPairer()
        self._episodes = EpisodeWatcher(config.episode_jump)
        self.episode = 1
        self._warned_malformed = False
        self._step_log = self._open_csv('csv_path', STEP_COLUMNS)
        self._summary_log = self._open_csv('summary_csv_path', SUMMARY_COLUMNS)
        self.recorder = self._open_recorder()
        # Ground truth first: when both are ready the executor takes them in creation order,
        # and the simulator publishes a frame's ground truth before the frame.
        self.create_subscription(PointStamped, GROUND_TRUTH_TOPIC, self._on_ground_truth,
                                 STEP_QOS)
        self.create_subscription(PointStamped, LINE_ERROR_TOPIC, self._on_line_error, STEP_QOS)
        self._diagnostics = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self.create_timer(config.publish_period, self.publish_diagnostics)

    def _open_csv(self, parameter: str, columns: Sequence[str]) -> Optional[_CsvLog]:
        path = getattr(self.config, parameter)
        if not path:
            return None
        log = _CsvLog(path, columns, self.get_logger().error)
        self._outputs.append(log)
        return log

    def _open_recorder(self) -> Optional[McapRecorder]:
        path = self.config.record_path
        if not path:
            return None
        topics = {self.resolve_topic_name(topic):
                  f'{msg_type.__module__.split(".")[0]}/msg/{msg_type.__name__}'
                  for topic, msg_type in RECORDED_TOPICS.items()}
        try:
            recorder = McapRecorder(path, topics)
        except RecordingError as error:
            raise MonitorSetupError(str(error)) from None
        self._outputs.append(recorder)
        for topic, msg_type in RECORDED_TOPICS.items():
            qos = qos_profile_sensor_data if topic == IMAGE_TOPIC else STEP_QOS
            self.create_subscription(msg_type, topic, self._recording_callback(topic), qos,
                                     raw=True)
        return recorder

    def _recording_callback(self, topic: str):
        resolved = self.resolve_topic_name(topic)

        def record(data: bytes) -> None:
            if self.recorder is None:
                return
            try:
                self.recorder.write(resolved, data, self.get_clock().now().nanoseconds)
            except OSError as error:
                self.get_logger().error(f'cannot write recording {self.recorder.path} '
                                        f'({error.strerror}): it ends here; the statistics go '
                                        'on')
                self.recorder.abandon()
                self.recorder = None
        return record

    def _on_line_error(self, msg: PointStamped) -> None:
        line = decode_line_error(msg)
        self._process(self._pairer.add_sample(line.stamp_ns, line))

    def _on_ground_truth(self, msg: PointStamped) -> None:
        truth = decode_track_error(msg)
        self._process(self._pairer.add_ground_truth(truth.stamp_ns, truth))

    def _process(self, pairs) -> None:
        for stamp_ns, line, truth in pairs:
            if line.malformed and not self._warned_malformed:
                self._warned_malformed = True
                self.get_logger().warning(
                    f'{LINE_ERROR_TOPIC} says the line is seen but its error is not a finite '
                    'number; such steps count as lost')
            cross_track = progress = laps = None
            if truth is not None:
                cross_track, progress, laps = truth.cross_track_m, truth.progress_m, truth.laps
                if (math.isfinite(progress) and math.isfinite(laps)
                        and self._episodes.is_restart(progress, laps)):
                    self._start_episode()
            self.statistics.add(line.error_px, line.seen, cross_track, progress, laps)
            if self._step_log is not None:
                self._step_log.write((stamp_ns / 1e9, self.episode, line.error_px,
                                      line.position_px, line.seen,
                                      math.nan if cross_track is None else cross_track,
                                      math.nan if progress is None else progress,
                                      math.nan if laps is None else laps))

    def _start_episode(self) -> None:
        self.episode += 1
        if self.config.reset_on_episode:
            self.statistics.reset()
        else:
            self.statistics.start_episode()

    def publish_diagnostics(self) -> DiagnosticArray:
        """Publish (and return) the current summary as a DiagnosticArray."""
        self._process(self._pairer.release_stale())
        summary = self.statistics.summary()
        level, message = diagnostic_level(
            summary, self.config.warn_lost_share, self.config.error_lost_share,
            self.config.warn_moving_share)
        values = [KeyValue(key=key, value=csv_cell(summary[key])) for key in SUMMARY_KEYS]
        values.append(KeyValue(key='episode', value=str(self.episode)))
        values.append(KeyValue(key='window_steps', value=str(self.config.window)))
        now = self.get_clock().now()
        array = DiagnosticArray()
        array.header.stamp = now.to_msg()
        array.status = [DiagnosticStatus(level=level, name=STATUS_NAME, message=message,
                                         hardware_id=HARDWARE_ID, values=values)]
        self._diagnostics.publish(array)
        if self._summary_log is not None:
            self._summary_log.write((now.nanoseconds / 1e9, self.episode, ord(level))
                                    + tuple(summary[key] for key in SUMMARY_KEYS))
        for output in (self._step_log, self._summary_log):
            if output is not None:
                output.flush()
        return array

    def _close_outputs(self) -> None:
        for output in self._outputs:
            output.close()
        self._outputs = []

    def destroy_node(self) -> None:
        """Count the samples still waiting for ground truth, then close the files."""
        self._process(self._pairer.flush())
        self._close_outputs()
        super().destroy_node()


def main(args=None) -> int:
    """Run the monitor until Ctrl-C or SIGTERM; a bad setting exits 1 with one error line."""
    return run_node(NODE_NAME, LineErrorMonitorNode, args,
                    summary=LineErrorMonitorNode.__doc__, parameters=PARAMETERS)


if __name__ == '__main__':
    sys.exit(main())
