"""FwmrSimNode in-process over real DDS: lockstep, reset, bad commands, real time, parameters."""

import math
import os
from pathlib import Path
import signal
import subprocess
import sys
import time

from ament_index_python.packages import get_package_share_directory
from fwmr_sim import sim_node
from fwmr_sim.builtin_tracks import builtin_track
from fwmr_sim.sim_node import FwmrSimNode, PARAMETERS
from fwmr_sim.track_specs import resolve_track
from fwmr_sim.track_yaml import save_track_yaml
from geometry_msgs.msg import PointStamped, Twist, Vector3
from line_follow_contract.image_conversion import image_to_rgb
from line_follow_contract.settings import load_parameter_file, parameter_defaults
from line_follow_contract.testing import NodeProcess, parameter_overrides, PeerGraph, wait_for
from nav_msgs.msg import Odometry
import pytest
from rcl_interfaces.srv import SetParameters
import rclpy
from rclpy.parameter import Parameter
from rclpy.qos import qos_profile_sensor_data, QoSProfile
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import CameraInfo, Image
from std_srvs.srv import Trigger

STEP_QOS = QoSProfile(depth=10)

# rclpy's default context is up for the whole module (see conftest.py).
pytestmark = pytest.mark.usefixtures('rclpy_per_module')


def stamp_s(msg) -> float:
    stamp = msg.clock if isinstance(msg, Clock) else msg.header.stamp
    return stamp.sec + stamp.nanosec * 1e-9


class Graph(PeerGraph):
    """The simulator node under test plus a peer that drives it and records what it says."""

    def __init__(self, **parameters):
        self.sim = FwmrSimNode(parameter_overrides=parameter_overrides(parameters))
        super().__init__(self.sim, 'sim_test_peer')
        self.cmd_vel = self.peer.create_publisher(Twist, '/cmd_vel', STEP_QOS)
        self.received = {'image': [], 'info': [], 'clock': [], 'odom': [], 'truth': []}
        for key, msg_type, topic, qos in (
                ('image', Image, '/camera/image_raw', qos_profile_sensor_data),
                ('info', CameraInfo, '/camera/camera_info', qos_profile_sensor_data),
                ('clock', Clock, '/clock', STEP_QOS),
                ('odom', Odometry, '/odom', STEP_QOS),
                ('truth', PointStamped, '/ground_truth/track_error', STEP_QOS)):
            self.peer.create_subscription(msg_type, topic, self.received[key].append, qos)
        self.reset_client = self.peer.create_client(Trigger, '/fwmr_sim/reset')
        self.spin_until(lambda: (self.cmd_vel.get_subscription_count() > 0
                                 and all(self.received.values())),
                        'discovery and a first frame with all its messages')

    def images(self):
        return self.received['image']

    def step(self, linear_x, angular_z):
        """Send one command; return the new frame (the first with a new stamp)."""
        last = stamp_s(self.images()[-1])
        self.cmd_vel.publish(Twist(linear=Vector3(x=float(linear_x)),
                                   angular=Vector3(z=float(angular_z))))
        self.spin_until(lambda: stamp_s(self.images()[-1]) != last, 'a new frame')
        self.spin_until(lambda: all(stamp_s(self.received[key][-1]) == stamp_s(self.images()[-1])
                                    for key in ('clock', 'odom', 'truth', 'info')),
                        'the messages of the new frame')
        return self.images()[-1]

    def close(self):
        super().close()
        self.sim.destroy_node()


@pytest.fixture
def lockstep():
    graph = Graph(lockstep_republish_period=0.2)
    yield graph
    graph.close()


def test_lockstep_steps_once_per_command_and_stamps_everything(lockstep):
    first = lockstep.images()[-1]
    assert stamp_s(first) == 0.0
    assert (first.width, first.height, first.encoding) == (480, 360, 'rgb8')
    assert first.header.frame_id == 'camera_optical_frame'
    start_x = lockstep.received['odom'][-1].pose.pose.position.x
    for index in range(1, 6):
        frame = lockstep.step(0.2, 0.0)
        assert stamp_s(frame) == pytest.approx(0.1 * index, abs=1e-9)
    odom = lockstep.received['odom'][-1]
    assert (odom.header.frame_id, odom.child_frame_id) == ('odom', 'base_link')
    assert odom.pose.pose.position.x - start_x == pytest.approx(0.1, rel=0.1)
    assert odom.twist.twist.linear.x == pytest.approx(0.2, rel=0.05)
    truth = lockstep.received['truth'][-1]
    assert truth.header.frame_id == 'track'
    assert truth.point.y == pytest.approx(0.1, rel=0.1)
    assert abs(truth.point.x) < 0.01 and truth.point.z == 0.0
    info = lockstep.received['info'][-1]
    camera = lockstep.sim.sim.camera
    assert list(info.k) == pytest.approx(camera.intrinsics.flatten().tolist())
    assert info.p[0] == info.k[0] and info.p[2] == info.k[2] and info.p[6] == info.k[5]
    assert image_to_rgb(frame).shape == (360, 480, 3)


def test_idle_lockstep_republishes_the_same_stamp(lockstep):
    lockstep.step(0.1, 0.0)
    count = len(lockstep.images())
    lockstep.spin_until(lambda: len(lockstep.images()) >= count + 2, 'republished frames')
    assert {stamp_s(image) for image in lockstep.images()[count - 1:]} == {0.1}


def test_reset_answers_after_the_first_frame_of_the_new_episode(lockstep):
    for _ in range(3):
        lockstep.step(0.2, 0.3)
    future = lockstep.reset_client.call_async(Trigger.Request())
    lockstep.spin_until(future.done, 'the reset answer')
    assert future.result().success
    assert 'episode 2' in future.result().message and 'start' in future.result().message
    # Stamps go on increasing across episodes: the new first frame is one period later.
    lockstep.spin_until(lambda: stamp_s(lockstep.images()[-1]) == pytest.approx(0.4),
                        'the new first frame')
    start = lockstep.sim.sim.track.start
    lockstep.spin_until(lambda: stamp_s(lockstep.received['odom'][-1]) == pytest.approx(0.4),
                        'the new odom')
    position = lockstep.received['odom'][-1].pose.pose.position
    assert (position.x, position.y) == pytest.approx(start[:2], abs=1e-5)
    assert stamp_s(lockstep.step(0.0, 0.0)) == pytest.approx(0.5)


@pytest.mark.parametrize('command', [(math.nan, 0.0), (0.0, math.inf)])
def test_non_finite_commands_step_with_zero_velocity(lockstep, command):
    lockstep.step(0.2, 0.0)
    before = lockstep.received['odom'][-1].pose.pose.position.x
    frame = lockstep.step(*command)
    assert stamp_s(frame) == pytest.approx(0.2)
    after = lockstep.received['odom'][-1]
    # Stopping from 0.2 m/s takes a few millimetres; a NaN speed would have moved or crashed.
    assert after.pose.pose.position.x - before < 0.01
    assert abs(after.twist.twist.linear.x) < 0.02


def test_realtime_steps_on_the_wall_clock_and_stops_a_stale_command():
    graph = Graph(mode='realtime', control_period=0.05, cmd_timeout=0.3)
    try:
        graph.cmd_vel.publish(Twist(linear=Vector3(x=0.2)))
        graph.spin_until(lambda: graph.received['odom'][-1].twist.twist.linear.x > 0.15,
                         'the robot moving')
        moving_since = time.monotonic()
        graph.spin_until(lambda: abs(graph.received['odom'][-1].twist.twist.linear.x) < 0.01,
                         'the robot stopping')
        assert time.monotonic() - moving_since < 1.0
        stamps = [stamp_s(image) for image in graph.images()]
        assert len(stamps) >= 5
        assert all(b - a == pytest.approx(0.05, abs=1e-9) for a, b in zip(stamps, stamps[1:]))
    finally:
        graph.close()


def test_parameter_yaml_equals_the_declared_defaults():
    path = Path(get_package_share_directory('fwmr_sim')) / 'config' / 'fwmr_sim.yaml'
    assert load_parameter_file(path, 'fwmr_sim') == parameter_defaults(PARAMETERS)
    node = FwmrSimNode()
    try:
        for name, spec in PARAMETERS.items():
            assert node.get_parameter(name).value == spec.default
            descriptor = node.describe_parameters([name])[0]
            assert descriptor.description == spec.description
            assert descriptor.additional_constraints == spec.constraints
            if spec.bounds is not None:
                ranges = descriptor.floating_point_range or descriptor.integer_range
                assert (ranges[0].from_value, ranges[0].to_value) == pytest.approx(spec.bounds)
    finally:
        node.destroy_node()


def test_bad_settings_exit_with_one_error_line():
    cases = {'track:=no_such_track': 'no_such_track', 'track:=/nonexistent/track.yaml':
             'not found', 'mode:=fast': 'mode', 'control_period:=5.0': 'control_period',
             'camera_tilt:=0.3': 'horizon'}
    processes = {argument: subprocess.Popen(
        [sys.executable, '-m', 'fwmr_sim.sim_node', '--ros-args', '-p', argument],
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True) for argument in cases}
    for argument, process in processes.items():
        _, stderr = process.communicate(timeout=30)
        assert process.returncode == 1, (argument, stderr)
        lines = stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith('fwmr_sim: error:'), stderr
        assert cases[argument] in lines[0]


# --- run-time track changes: off the executor thread, bounded, confined -----------------

def busy_for(seconds):
    """Hold the CPU (and mostly the GIL) in Python for ``seconds``, as a slow trace does."""
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        sum(range(1000))


def slow_resolve_track(seconds):
    """Return resolve_track made ``seconds`` slower for the file oval.yaml."""
    def resolve(spec, **options):
        if spec.endswith('oval.yaml'):
            busy_for(seconds)
        return resolve_track(spec, **options)
    return resolve


def set_track(graph, client, spec):
    """Ask the simulator over DDS to take ``spec``; return (result, frames meanwhile, delay s)."""
    request = SetParameters.Request(parameters=[Parameter('track', value=spec).to_parameter_msg()])
    frames = len(graph.images())
    began = time.monotonic()
    future = client.call_async(request)
    graph.spin_until(future.done, 'the SetParameters answer', timeout=20.0)
    return future.result().results[0], len(graph.images()) - frames, time.monotonic() - began


@pytest.fixture
def track_files(tmp_path, monkeypatch):
    """Work in a folder with tracks/oval.yaml, tracks/bomb.yaml and an outside copy."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / 'tracks').mkdir()
    save_track_yaml(builtin_track('oval'), tmp_path / 'tracks' / 'oval.yaml', resolution=0.01)
    save_track_yaml(builtin_track('oval'), tmp_path / 'outside.yaml', resolution=0.01)
    document = (tmp_path / 'tracks' / 'oval.yaml').read_text()
    (tmp_path / 'tracks' / 'bomb.yaml').write_text(
        'a: &a [1, 1, 1, 1, 1, 1, 1, 1, 1]\nb: &b [*a, *a, *a, *a, *a, *a, *a, *a, *a]\n'
        + document.replace('resolution: 0.01', 'resolution: *b'))
    return tmp_path


def test_runtime_track_loads_off_the_executor_thread(lockstep, track_files, monkeypatch):
    monkeypatch.setattr(sim_node, 'resolve_track', slow_resolve_track(1.5))
    client = lockstep.peer.create_client(SetParameters, '/fwmr_sim/set_parameters')
    lockstep.spin_until(client.service_is_ready, 'the parameter service')
    result, frames, seconds = set_track(lockstep, client, 'tracks/oval.yaml')
    assert result.successful and seconds > 1.4
    # Republished every 0.2 s while the track loaded: before, none until the load ended.
    assert frames >= 4
    future = lockstep.reset_client.call_async(Trigger.Request())
    lockstep.spin_until(future.done, 'the reset answer')
    assert lockstep.sim.sim.track.name == 'oval'
    # A bad file is refused with the reason; the alias bomb at once (before: minutes, 3 GB).
    result, _, seconds = set_track(lockstep, client, 'tracks/bomb.yaml')
    assert not result.successful and 'aliases' in result.reason and seconds < 5.0
    # Files outside the working directory are refused alike whether they exist or not.
    reasons = set()
    for spec in (str(track_files / 'outside.yaml'), str(track_files / 'absent.yaml'),
                 '../outside.yaml', '/etc/passwd'):
        result, _, _ = set_track(lockstep, client, spec)
        assert not result.successful and 'refused' in result.reason
        reasons.add(result.reason.replace(spec, 'SPEC'))
    assert len(reasons) == 1
    assert lockstep.sim.get_parameter('track').value == 'tracks/oval.yaml'
    assert stamp_s(lockstep.step(0.2, 0.0)) > 0.0


def test_any_track_path_needs_the_start_up_option(track_files):
    node = FwmrSimNode(parameter_overrides=[Parameter('allow_any_track_path', value=True)])
    try:
        outside = Parameter('track', value=str(track_files / 'outside.yaml'))
        assert node.set_parameters([outside])[0].successful
    finally:
        node.destroy_node()


def test_a_track_that_breaks_the_loader_is_refused(monkeypatch):
    def broken(spec, **options):
        raise MemoryError('out of memory')
    node = FwmrSimNode()
    try:
        monkeypatch.setattr(sim_node, 'resolve_track', broken)
        result = node.set_parameters([Parameter('track', value='seed:3')])[0]
        assert not result.successful and 'MemoryError' in result.reason
        assert node.get_parameter('track').value == 'default'
    finally:
        node.destroy_node()


def test_simulation_cache_is_bounded(monkeypatch):
    monkeypatch.setattr(sim_node, 'SIMULATION_CACHE_SIZE', 2)
    node = FwmrSimNode()
    try:
        started = node.sim
        built = []
        for seed in range(5):
            assert node.set_parameters([Parameter('track', value=f'seed:{seed}')])[0].successful
            built.append(node._next_simulation)
        # The running simulation and the next one are never closed; the rest are, oldest first.
        assert list(node._simulations) == ['default', 'seed:4']
        assert node.sim is started and node._simulations['seed:4'] is built[-1]
        assert all(simulation._client is None for simulation in built[:-1])
        node.start_episode()
        assert node.sim is built[-1]
    finally:
        node.destroy_node()


def test_sigint_ends_the_simulator_while_a_track_loads(tmp_path):
    save_track_yaml(builtin_track('oval'), tmp_path / 'oval.yaml', resolution=0.01)
    # The node's main with a load that keeps the CPU 30 s: Ctrl-C must not wait for it.
    code = ('import sys\nfrom fwmr_sim import sim_node\nimport test_sim_node\n'
            'sim_node.resolve_track = test_sim_node.slow_resolve_track(30.0)\n'
            'sys.exit(sim_node.main())\n')
    process = subprocess.Popen(
        [sys.executable, '-c', code], cwd=tmp_path, stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT, text=True,
        env={**os.environ,
             'PYTHONPATH': os.pathsep.join([str(Path(__file__).parent),
                                            os.environ.get('PYTHONPATH', '')])})
    node = rclpy.create_node('sigint_test_peer')
    try:
        client = node.create_client(SetParameters, '/fwmr_sim/set_parameters')
        images = []
        node.create_subscription(Image, '/camera/image_raw', images.append,
                                 qos_profile_sensor_data)
        assert client.wait_for_service(timeout_sec=20.0)
        client.call_async(SetParameters.Request(
            parameters=[Parameter('track', value='oval.yaml').to_parameter_msg()]))
        deadline = time.monotonic() + 1.0
        while time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.05)
        count = len(images)
        # Up to 10 s: on two cores shared with another package's tests (colcon runs two at
        # once) and the load, no frame came for 5 s once. The load still has 19 s or more
        # left at the Ctrl-C, more than the 10 s the shutdown may take.
        deadline = time.monotonic() + 10.0
        while time.monotonic() < deadline and len(images) <= count:
            rclpy.spin_once(node, timeout_sec=0.05)
        assert len(images) > count, 'no frames while the track loads'
        interrupted = time.monotonic()
        process.send_signal(signal.SIGINT)
        output, _ = process.communicate(timeout=15)
        # Before: the executor was inside the load and the signal waited for the rest of it
        # (a busy machine takes a few seconds to shut the node down in any case).
        assert time.monotonic() - interrupted < 10.0, output
        assert process.returncode == 0, output
    finally:
        if process.poll() is None:
            process.kill()
        node.destroy_node()


def test_ctrl_c_ends_an_idle_simulator_cleanly_every_time(tmp_path):
    # The parameter services' thread, still waiting as the interpreter ended, aborted the
    # process (exit code 134) on about half of the Ctrl-Cs: four in a row catch that.
    for attempt in range(4):
        with NodeProcess('fwmr_sim', 'fwmr_sim', parameters={'mode': 'lockstep'},
                         log_dir=tmp_path / str(attempt)) as sim:
            wait_for(lambda: 'lockstep on track' in sim.output() or not sim.is_running(), 60,
                     what='the simulator started')
            sim.process.send_signal(signal.SIGINT)
            code = sim.wait(timeout=20)
        assert code == 0, f'attempt {attempt}: {sim.output()}'
