"""
The graph verbs against a live publisher in another process, compared with the real ros2cli.

Each test runs this package's ``ros2`` as a subprocess on the test's ROS domain while
``reference_graph.py`` publishes what the reference output was captured from.
"""

import os
import re
import time

import pytest
from ros2cli_compat.api.node import TEARDOWN_TIMEOUT_S
from ros2cli_support import (EXPECTED_DIR, finish, load_reference, normalize, read_line,
                             ros2_env, run_ros2, start_ros2, stop)

# ros2cli ends a verb interrupted by Ctrl-C with exit status signal.SIGINT.
INTERRUPTED = 2
MESSAGE_TIMEOUT_S = 15.0
ECHO_REFERENCES = ['echo_string', 'echo_float', 'echo_twist', 'echo_point', 'echo_field',
                   'echo_image_small', 'echo_image_big', 'echo_diagnostics']
LISTING_REFERENCES = ['topic_list', 'topic_list_t', 'topic_info', 'topic_info_v', 'node_list']


@pytest.fixture(scope='module')
def echo_runs(reference_graph):
    """Run the reference echo commands, all at once (most of their time is discovery)."""
    processes = {name: start_ros2(*load_reference(name).arguments) for name in ECHO_REFERENCES}
    return {name: finish(process) for name, process in processes.items()}


@pytest.mark.parametrize('name', ECHO_REFERENCES)
def test_echo_once_prints_messages_as_ros2cli(echo_runs, name):
    reference, result = load_reference(name), echo_runs[name]
    assert result.stderr == ''
    assert normalize(result.stdout) == normalize(reference.output)
    assert result.returncode == reference.exit_status


@pytest.mark.parametrize('name', LISTING_REFERENCES)
def test_listing_verbs_print_as_ros2cli(reference_graph, name):
    # One at a time: the graph must hold the reference publisher only.
    reference = load_reference(name)
    result = run_ros2(*reference.arguments)
    assert result.stderr == ''
    assert normalize(result.stdout) == normalize(reference.output)
    assert result.returncode == reference.exit_status


# Loaded by the ros2 process at start-up: its node's teardown then hangs as Fast DDS's
# participant deletion sometimes does, inside C code that keeps the GIL.
HANGING_TEARDOWN = """
import ctypes
import rclpy.node

rclpy.node.Node.destroy_node = lambda node: ctypes.PyDLL(None).sleep(60)
"""


def test_a_command_whose_teardown_hangs_ends_with_its_exit_status(reference_graph, tmp_path):
    (tmp_path / 'sitecustomize.py').write_text(HANGING_TEARDOWN)
    reference = load_reference('echo_float')
    started = time.monotonic()
    search_path = os.pathsep.join(filter(None, (str(tmp_path), os.environ.get('PYTHONPATH'))))
    result = run_ros2(*reference.arguments, env=ros2_env(PYTHONPATH=search_path))
    assert (result.stdout, result.stderr) == (reference.output, '')
    assert result.returncode == reference.exit_status
    assert time.monotonic() - started >= TEARDOWN_TIMEOUT_S, 'the teardown did not hang'


def test_echo_of_an_unknown_topic_without_type_fails_as_ros2cli(reference_graph):
    reference = load_reference('echo_nonexistent')
    warning, error = reference.output.splitlines(keepends=True)
    result = run_ros2(*reference.arguments)
    assert (result.stdout, result.stderr) == (warning, error)
    assert result.returncode == reference.exit_status == 1


def test_echo_with_a_type_waits_for_a_publisher_and_ends_cleanly_on_ctrl_c(reference_graph):
    process = start_ros2('topic', 'echo', '/nonexistent', 'std_msgs/msg/String', '--once')
    # Waiting, not still starting up: its subscription is in the graph (a Ctrl-C during its
    # imports would end it with a traceback).
    deadline = time.monotonic() + MESSAGE_TIMEOUT_S
    while 'Subscription count: 1' not in run_ros2('topic', 'info', '/nonexistent').stdout:
        assert time.monotonic() < deadline, 'the echo never subscribed'
    assert process.poll() is None, 'it should still be waiting for a message'
    result = stop(process)
    assert result.returncode == INTERRUPTED
    assert (result.stdout, result.stderr) == ('', '')


def _read_lines(process, count: int, timeout: float) -> list:
    lines = []
    deadline = time.monotonic() + timeout
    while len(lines) < count and time.monotonic() < deadline:
        line = read_line(process, deadline - time.monotonic())
        if line:
            lines.append(line)
    return lines


def test_streaming_echo_separates_messages_and_stops_on_ctrl_c(reference_graph):
    reference = load_reference('echo_stream')
    process = start_ros2('topic', 'echo', '/chatter')
    lines = _read_lines(process, 4, MESSAGE_TIMEOUT_S)
    result = stop(process)
    assert normalize(''.join(lines)) == normalize(reference.output) * 2
    numbers = [int(line.split()[-1]) for line in lines[::2]]
    assert numbers[1] == numbers[0] + 1
    assert result.returncode == INTERRUPTED
    assert result.stderr == ''


def _number_pattern(match: re.Match) -> str:
    decimals = len(match.group(1) or '')
    return r'\d+' + (r'\.\d{%d}' % (decimals - 1) if decimals else '')


def line_pattern(reference_line: str) -> re.Pattern:
    """Return a regex matching lines formatted as ``reference_line`` (same number precision)."""
    parts = re.split(r'(\d+(?:\.\d+)?)', reference_line)
    pattern = ''
    for index, part in enumerate(parts):
        if index % 2:
            pattern += _number_pattern(re.match(r'\d+(\.\d+)?', part))
        else:
            pattern += re.escape(part)
    return re.compile(pattern)


def test_hz_reports_the_rate_once_a_second_as_ros2cli(reference_graph):
    reference = load_reference('topic_hz')
    report_lines = [line for line in reference.output.splitlines(keepends=True)
                    if not line.startswith('WARNING')]
    process = start_ros2('topic', 'hz', '/chatter', '--window', '15')
    lines = _read_lines(process, len(report_lines), MESSAGE_TIMEOUT_S)
    result = stop(process)
    assert len(lines) == len(report_lines), result.stderr
    for line, reference_line in zip(lines, report_lines):
        assert line_pattern(reference_line).fullmatch(line), (line, reference_line)
    rates = [float(line.split()[-1]) for line in lines[::2]]
    assert all(8.0 < rate < 12.0 for rate in rates), rates
    assert int(lines[-1].split()[-1]) <= 15, 'the window holds at most --window intervals'
    assert result.returncode == INTERRUPTED
    assert result.stderr == ''


def test_echo_takes_the_best_effort_of_sensor_data_publishers_unless_told_otherwise(
        reference_graph):
    adapted = run_ros2('topic', 'echo', '/image_small', '--once', '--field', 'width')
    assert adapted.stdout == '3\n---\n'
    reliable = run_ros2('topic', 'echo', '/image_small', '--once', '--field', 'width',
                        '--qos-reliability', 'reliable', '--timeout', '2')
    assert (reliable.returncode, reliable.stdout) == (0, ''), \
        'a reliable subscription cannot receive from a best-effort publisher'


def test_echo_reports_an_invalid_field(reference_graph):
    result = run_ros2('topic', 'echo', '/point', '--once', '--field', 'point.w')
    assert result.returncode == 1
    assert result.stderr.startswith("Invalid field 'point.w'")
    assert 'Traceback' not in result.stderr


def test_echo_options_shape_the_yaml(reference_graph):
    result = run_ros2('topic', 'echo', '/image_big', '--once', '--no-arr', '--no-str')
    assert "data: '<sequence type: uint8, length: 7056>'\n" in result.stdout
    assert "encoding: '<string length: <5>>'\n" in result.stdout
    flow = run_ros2('topic', 'echo', '/image_small', '--once', '-l', '4', '--flow-style')
    assert flow.stdout.startswith('header:\n  stamp:\n    sec: '), 'mappings stay in block style'
    assert "\ndata: [0, 1, 2, 3, '...']\n---\n" in flow.stdout


def test_pub_once_reaches_a_subscriber_in_another_process(reference_graph):
    listener = start_ros2('topic', 'echo', '/greeting', 'std_msgs/msg/String', '--once')
    try:
        # Matched on the talker's side is not yet on the listener's: a reliable writer that
        # stays a while longer resends to a listener that hears of it late.
        talker = run_ros2('topic', 'pub', '--once', '--keep-alive', '3', '/greeting',
                          'std_msgs/msg/String', '--stdin', stdin_text='{data: hi there}\n')
        received = listener.communicate(timeout=MESSAGE_TIMEOUT_S)
    finally:
        if listener.poll() is None:
            stop(listener)
    assert talker.returncode == 0, talker.stderr
    # As ros2cli: the waiting (if any, repeated each second) is reported before the loop.
    waiting, loop = talker.stdout.split('publisher: beginning loop\n')
    assert set(waiting.splitlines()) <= {'Waiting for at least 1 matching subscription(s)...'}
    assert loop == "publishing #1: std_msgs.msg.String(data='hi there')\n\n"
    assert (listener.returncode, received) == (0, ('data: hi there\n---\n', ''))


def test_pub_rejects_values_that_do_not_fit_the_message(reference_graph):
    result = run_ros2('topic', 'pub', '--once', '/cmd', 'geometry_msgs/msg/Twist',
                      '{linear: {x: fast}}')
    assert result.returncode == 1
    assert result.stderr.startswith("Failed to populate field: 'linear.x'")


def test_service_list_and_call_reach_a_trigger_service(reference_graph):
    listing = run_ros2('service', 'list', '-t')
    assert '/reset [std_srvs/srv/Trigger]\n' in listing.stdout
    call = run_ros2('service', 'call', '/reset', 'std_srvs/srv/Trigger', '--stdin',
                    stdin_text='{}')
    assert call.returncode == 0, call.stderr
    assert call.stdout.endswith(
        'requester: making request: std_srvs.srv.Trigger_Request()\n\n'
        "response:\nstd_srvs.srv.Trigger_Response(success=True, message='reset')\n\n")


def test_pub_gives_up_waiting_for_subscriptions_after_max_wait_time(reference_graph):
    started = time.monotonic()
    result = run_ros2('topic', 'pub', '--once', '--max-wait-time-secs', '1.5', '/nobody',
                      'std_msgs/msg/String')
    assert result.returncode == 1
    assert result.stdout.startswith('Waiting for at least 1 matching subscription(s)...\n')
    assert 'publisher: beginning loop' not in result.stdout
    assert result.stderr == 'Timed out waiting for 1 matching subscription(s)\n'
    assert time.monotonic() - started < 10.0


@pytest.fixture(scope='module')
def meter_runs(reference_graph):
    """Run ``topic bw`` and ``topic delay`` side by side for a few seconds, then Ctrl-C."""
    names = ('topic_bw', 'topic_delay')
    processes = {name: start_ros2(*load_reference(name, EXPECTED_DIR).arguments)
                 for name in names}
    lines = {name: _read_lines(process, len(load_reference(name, EXPECTED_DIR)
                                            .output.splitlines()), MESSAGE_TIMEOUT_S)
             for name, process in processes.items()}
    return {name: (lines[name], stop(process)) for name, process in processes.items()}


@pytest.mark.parametrize('name', ['topic_bw', 'topic_delay'])
def test_bw_and_delay_report_once_a_second_in_ros2cli_format(meter_runs, name):
    expected = load_reference(name, EXPECTED_DIR)
    lines, result = meter_runs[name]
    expected_lines = expected.output.splitlines(keepends=True)
    assert len(lines) == len(expected_lines), result.stderr
    for line, expected_line in zip(lines, expected_lines):
        assert line_pattern(expected_line).fullmatch(line), (line, expected_line)
    assert result.returncode == INTERRUPTED
    assert result.stderr == ''


def test_bw_measures_the_serialized_size_and_delay_the_header_stamps(meter_runs):
    bw_lines, _ = meter_runs['topic_bw']
    # 84 x 84 mono8 (7056 bytes) plus header and CDR framing.
    assert bw_lines[2] == '\tMessage size mean: 7.10 KB min: 7.10 KB max: 7.10 KB\n'
    rate_kb_s = float(bw_lines[1].split()[0])
    assert 50.0 < rate_kb_s < 100.0, 'about 10 messages a second'
    delay_lines, _ = meter_runs['topic_delay']
    delay_s = float(delay_lines[0].split()[-1])
    assert 0.0 <= delay_s < 0.5, 'stamped when published, received on the same machine'


def test_doctor_report_lists_the_sections_and_the_graph_topics(reference_graph):
    result = run_ros2('doctor', '--report')
    assert result.returncode == 0, result.stderr
    titles = [line.strip() for line in result.stdout.splitlines() if line.startswith('   ')]
    assert titles == ['NETWORK CONFIGURATION', 'PLATFORM INFORMATION', 'RMW MIDDLEWARE',
                      'ROS ENVIRONMENT', 'TOPIC LIST']
    assert '\nflags        : UP,LOOPBACK,RUNNING\n' in result.stdout
    assert '\nmiddleware name    : rmw_fastrtps_cpp\n' in result.stdout
    assert f"ROS_DOMAIN_ID={os.environ['ROS_DOMAIN_ID']}" in result.stdout
    assert ('\ntopic               : /chatter\npublisher count     : 1\n'
            'subscriber count    : 0\n') in result.stdout
