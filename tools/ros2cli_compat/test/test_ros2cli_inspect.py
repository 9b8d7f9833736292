"""
The inspection verbs against this project's own graph, through real DDS.

``param``, ``node info`` and ``topic type|find`` run as subprocesses against fwmr_sim (real
time), line_camera, vns_follower and line_error_monitor, each in a process of its own: the
graph the real ros2cli's ``node_info``, ``param_get`` and ``param_list`` captures were taken
from. ``interface`` needs no graph.
"""

import importlib
import time

import pytest
from ros2cli_support import (EXPECTED_DIR, finish, load_reference, PROJECT_NODES, run_ros2,
                             start_ros2)
import yaml

testing = pytest.importorskip('line_follow_contract.testing')

GRAPH_PARAMETERS = {'fwmr_sim': {'mode': 'realtime'}}
GRAPH_NODES = {f'/{name}' for name in PROJECT_NODES}
START_TIMEOUT_S = 40.0
STOP_TIMEOUT_S = 10.0
# Listings of the whole graph wait for one full round of Fast DDS's periodic participant
# announcements (3 s): on 2 busy cores a new participant often hears of the others only then
# (see the README's "Inspect a running graph").
WHOLE_GRAPH = ('--spin-time', '3.5')
# node info too: a participant's endpoints can arrive in several batches.
# A dozen commands starting at once on 2 busy cores can take longer than the default wait to
# discover their node: --timeout (ros2param's own option) gives them that time; it ends as soon
# as the node is found.
NODE_WAIT = ('--timeout', '15')
CAPTURED = {'node_info': WHOLE_GRAPH, 'param_get': NODE_WAIT, 'param_list': WHOLE_GRAPH}
EXPECTED = {'param_describe': NODE_WAIT, 'param_list_types': (), 'param_dump': NODE_WAIT,
            'param_set': NODE_WAIT, 'param_set_refused': NODE_WAIT,
            'param_get_unknown_node': (), 'node_info_unknown': (), 'topic_type': (),
            'topic_find': WHOLE_GRAPH}
INTERFACE_EXPECTED = ['interface_show', 'interface_show_srv', 'interface_show_no_comments',
                      'interface_package']
PROBE = '/param_probe'


def _stop_all(nodes) -> None:
    for node in nodes:
        node.interrupt()
    for node in nodes:
        try:
            node.wait(STOP_TIMEOUT_S)
        except Exception:
            node.kill()


def _wait_for_nodes(names: set) -> None:
    deadline = time.monotonic() + START_TIMEOUT_S
    listed = set()
    while time.monotonic() < deadline:
        listed = set(run_ros2('node', 'list').stdout.split())
        if names <= listed:
            return
    raise AssertionError(f'the graph did not come up: {sorted(listed)}')


def _start(package: str, executable: str, log_dir, arguments=(), parameters=None):
    return testing.NodeProcess(package, executable, arguments=arguments,
                               parameters=parameters, log_dir=log_dir)


@pytest.fixture(scope='module')
def project_graph(tmp_path_factory):
    """Run this project's graph (simulator in real time) for the module."""
    log_dir = tmp_path_factory.mktemp('graph_logs')
    nodes = [_start(package, executable, log_dir, parameters=GRAPH_PARAMETERS.get(name))
             for name, (package, executable, _) in PROJECT_NODES.items()]
    try:
        _wait_for_nodes(GRAPH_NODES)
        yield nodes
    finally:
        _stop_all(nodes)


def _load(name: str):
    return load_reference(name) if name in CAPTURED else load_reference(name, EXPECTED_DIR)


@pytest.fixture(scope='module')
def graph_runs(project_graph):
    """Run every golden command against the graph at once (most of their time is discovery)."""
    options = {**CAPTURED, **EXPECTED}
    processes = {name: start_ros2(*_load(name).arguments, *extra)
                 for name, extra in options.items()}
    return {name: finish(process) for name, process in processes.items()}


@pytest.mark.parametrize('name', ['node_info', 'param_get'])
def test_graph_verbs_print_as_the_real_ros2cli(graph_runs, name):
    reference, result = _load(name), graph_runs[name]
    assert (result.stdout, result.stderr) == (reference.output, '')
    assert result.returncode == reference.exit_status


def _parameter_listing(names_by_node: dict) -> str:
    return ''.join(f'{node}:\n' + ''.join(f'  {name}\n' for name in sorted(names))
                   for node, names in sorted(names_by_node.items()))


def _parsed_listing(text: str) -> dict:
    names_by_node, node = {}, None
    for line in text.splitlines():
        if line.startswith('  '):
            names_by_node[node].append(line.strip())
        else:
            node = line.rstrip(':')
            names_by_node[node] = []
    return names_by_node


def test_param_list_prints_as_the_real_ros2cli(graph_runs):
    # The nodes gain parameters after the capture: the expected listing is the capture's
    # layout filled with the names each node declares now (its table, plus rclpy's own two).
    reference, result = _load('param_list'), graph_runs['param_list']
    captured = _parsed_listing(reference.output)
    assert _parameter_listing(captured) == reference.output, "the layout is the capture's"
    declared = {f'/{name}': {*importlib.import_module(module).PARAMETERS,
                             'start_type_description_service', 'use_sim_time'}
                for name, (_, _, module) in PROJECT_NODES.items()}
    assert set().union(*captured.values()) - set().union(*declared.values()) == set()
    assert (result.stdout, result.stderr) == (_parameter_listing(declared), '')
    assert result.returncode == reference.exit_status


@pytest.mark.parametrize('name', sorted(EXPECTED))
def test_graph_verbs_print_in_ros2cli_format(graph_runs, name):
    expected, result = _load(name), graph_runs[name]
    assert result.stdout + result.stderr == expected.output
    assert result.returncode == expected.exit_status


def test_param_set_is_refused_by_the_node_on_stderr(graph_runs):
    # The node's own range check answered: the reason is rclpy's, shown as ros2cli does.
    result = graph_runs['param_set_refused']
    assert result.stdout == ''
    assert result.stderr.startswith('Setting parameter failed: Parameter downscale out of range')


def test_param_set_goes_through_the_node_callbacks(project_graph):
    # Independent commands run side by side; the value read back is checked after.
    runs = {name: start_ros2('param', *arguments, *NODE_WAIT) for name, arguments in {
        'applied': ('set', '/fwmr_sim', 'track', 'seed:7'),
        'refused': ('set', '/fwmr_sim', 'image_width', '100'),
        'unchanged': ('get', '/fwmr_sim', 'image_width', '--hide-type')}.items()}
    applied, refused, unchanged = (finish(process) for process in runs.values())
    assert (applied.returncode, applied.stdout, applied.stderr) == (
        0, 'Set parameter successful\n', '')
    assert (refused.stdout, refused.stderr) == (
        '', 'Setting parameter failed: image_width can only be set at start-up\n')
    assert unchanged.stdout == '480\n'
    assert run_ros2('param', 'get', '/fwmr_sim', 'track').stdout == 'String value is: seed:7\n'


def test_param_dump_loads_back_with_params_file_and_param_load(tmp_path):
    log_dir = tmp_path / 'logs'
    rename = ('--ros-args', '-r', f'__node:={PROBE[1:]}')
    probe = _start('line_camera', 'line_camera', log_dir, rename,
                   {'threshold': 'fixed', 'min_contrast': 0.45})
    try:
        _wait_for_nodes({PROBE})
        dump = run_ros2('param', 'dump', PROBE)
    finally:
        _stop_all([probe])
    assert dump.returncode == 0, dump.stderr
    saved = yaml.safe_load(dump.stdout)[PROBE]['ros__parameters']
    assert (saved['threshold'], saved['min_contrast']) == ('fixed', 0.45)
    dump_file = tmp_path / 'probe.yaml'
    dump_file.write_text(dump.stdout)
    restarted = _start('line_camera', 'line_camera', log_dir,
                       (*rename, '--params-file', str(dump_file)))
    try:
        _wait_for_nodes({PROBE})
        assert run_ros2('param', 'set', PROBE, 'threshold', 'otsu').returncode == 0
        loaded = run_ros2('param', 'load', PROBE, str(dump_file))
        reloaded = run_ros2('param', 'dump', PROBE)
    finally:
        _stop_all([restarted])
    assert 'Set parameter threshold successful\n' in loaded.stdout
    # The dump holds the read-only parameters too: the node refuses those, as it should.
    assert loaded.stderr == (
        'Set parameter start_type_description_service failed: Trying to set a read-only '
        'parameter: start_type_description_service.\n')
    # --params-file gave the restarted node the dumped values; param load set them again.
    assert yaml.safe_load(reloaded.stdout)[PROBE]['ros__parameters'] == saved


@pytest.mark.parametrize('name', INTERFACE_EXPECTED)
def test_interface_verbs_print_in_ros2cli_format(name):
    expected = load_reference(name, EXPECTED_DIR)
    result = run_ros2(*expected.arguments)
    assert (result.stdout, result.stderr) == (expected.output, '')
    assert result.returncode == expected.exit_status


def test_interface_list_sorts_each_kind_under_its_heading():
    result = run_ros2('interface', 'list')
    assert result.returncode == 0
    lines = result.stdout.splitlines()
    headings = [index for index, line in enumerate(lines) if not line.startswith('    ')]
    assert [lines[index] for index in headings] == ['Messages:', 'Services:', 'Actions:']
    services = lines[headings[1] + 1:headings[2]]
    assert '    std_srvs/srv/Trigger' in services and services == sorted(services)
    assert '    geometry_msgs/msg/PointStamped' in lines[:headings[1]]
    only_services = run_ros2('interface', 'list', '-s').stdout.splitlines()
    assert only_services == ['Services:', *services]


def test_interface_show_reads_the_type_from_stdin_and_reports_unknown_types():
    piped = run_ros2('interface', 'show', '-', stdin_text='std_srvs/srv/Trigger\n')
    assert piped.stdout == load_reference('interface_show_srv', EXPECTED_DIR).output
    unknown = run_ros2('interface', 'show', 'std_msgs/msg/NoSuch')
    assert unknown.returncode == 1 and 'Could not find the interface' in unknown.stderr
    malformed = run_ros2('interface', 'show', 'String')
    assert (malformed.returncode, malformed.stderr) == (
        1, "Invalid name 'String'. Expected three parts separated by '/'\n")
    package = run_ros2('interface', 'package', 'nosuch_msgs')
    assert (package.returncode, package.stderr) == (1, "Unknown package 'nosuch_msgs'\n")
