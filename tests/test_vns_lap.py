"""
The classical baseline through the real graph: fwmr_sim (lockstep) + line_camera + vns_follower.

Three separate processes over real DDS complete a full lap of the default track within a bounded
time, every frame's line error is published with the frame's stamp, the line stays in view, and
``ros2 topic echo /line_error`` shows the error readably.
"""

import math
import shutil
import subprocess

from geometry_msgs.msg import PointStamped
from line_follow_contract.message_codecs import stamp_to_ns
from line_follow_contract.testing import NodeProcess, spin_until
from rclpy.qos import QoSProfile

# One lap of the default track (11.9 m) takes ~790 control periods of 0.1 s sim time; through
# the graph a period costs a few ms of wall time, so this leaves a wide margin on a busy machine.
LAP_TIMEOUT_S = 150.0
START_TIMEOUT_S = 30.0
STEP_QOS = QoSProfile(depth=100)


def stamp_ns(msg) -> int:
    """Return a message's stamp in nanoseconds."""
    return stamp_to_ns(msg.header.stamp)


def test_vns_follower_laps_the_default_track(ros_node, tmp_path):
    truth, errors = [], []
    ros_node.create_subscription(PointStamped, '/ground_truth/track_error', truth.append,
                                 STEP_QOS)
    ros_node.create_subscription(PointStamped, '/line_error', errors.append, STEP_QOS)
    processes = [NodeProcess('fwmr_sim', 'fwmr_sim', log_dir=tmp_path,
                             parameters={'mode': 'lockstep', 'track': 'default'})]
    try:
        # The simulator repeats its first step until answered, and the follower answers: once
        # the ros_node hears the first step's truth and error, it misses no step of the episode
        # (on a busy machine discovery between two processes can take seconds).
        spin_until(ros_node, lambda: truth, START_TIMEOUT_S, 'the first ground truth')
        processes.append(NodeProcess('line_camera', 'line_camera', log_dir=tmp_path,
                                     parameters={'use_sim_time': True}))
        spin_until(ros_node, lambda: errors, START_TIMEOUT_S, 'the first line error')
        processes.append(NodeProcess('line_camera', 'vns_follower', log_dir=tmp_path,
                                     parameters={'use_sim_time': True}))
        spin_until(ros_node, lambda: len(errors) > 10, START_TIMEOUT_S, 'the robot moving')
        spin_until(ros_node, lambda: truth and truth[-1].point.z >= 1.0, LAP_TIMEOUT_S,
                   'one full lap')
        echo = subprocess.run(
            [shutil.which('ros2') or 'ros2', 'topic', 'echo', '/line_error', '--once'],
            capture_output=True, text=True, timeout=30.0)
        running = [process.is_running() for process in processes]
    finally:
        codes = [process.stop(timeout=10.0) for process in reversed(processes)][::-1]
    logs = {process.name: process.log_path.read_text() for process in processes}
    assert running == [True, True, True], logs
    assert codes == [0, 0, 0], logs
    for name, text in logs.items():
        assert 'Traceback' not in text, f'{name}:\n{text}'

    lap_done = next(msg for msg in truth if msg.point.z >= 1.0)
    assert lap_done.point.y > 11.8  # progress along the 11.88 m loop, in metres
    lap_end = stamp_ns(lap_done)
    lap = [msg for msg in errors if stamp_ns(msg) <= lap_end]
    # Each /line_error carries the stamp of the frame it measured: one simulator step each.
    truth_stamps = {stamp_ns(msg) for msg in truth}
    assert {stamp_ns(msg) for msg in lap} <= truth_stamps
    assert len({stamp_ns(msg) for msg in lap}) > 500
    seen = [msg.point.x for msg in lap if msg.point.z == 1.0]
    assert len(seen) >= 0.99 * len(lap)
    assert all(math.isfinite(x) and abs(x) < 240.0 for x in seen)
    rmse = math.sqrt(sum(x * x for x in seen) / len(seen))
    assert rmse < 80.0, f'RMSE {rmse:.1f} px'
    assert max(abs(msg.point.x) for msg in truth if stamp_ns(msg) <= lap_end) < 0.12  # m

    assert echo.returncode == 0, echo.stderr
    for field in ('header:', 'stamp:', 'point:', 'x:', 'y:', 'z:'):
        assert field in echo.stdout, echo.stdout
