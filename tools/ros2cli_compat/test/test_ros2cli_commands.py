"""
``ros2 run``, ``ros2 pkg``, help and argument errors, and handing over to a real ``ros2``.

Packages come from throwaway ament prefixes in ``tmp_path`` (``AMENT_PREFIX_PATH`` names only
them), so the results compare one to one with the reference captured in a demo workspace.
"""

import importlib
from importlib.metadata import entry_points
import os
from pathlib import Path
import signal

import pytest
from ros2cli_compat.real_ros2 import find_other_ros2
from ros2cli_support import (load_reference, make_package, PROJECT_NODES, read_line, ros2_env,
                             run_ros2, start_ros2, stop, write_script)

# The commands of ``ros2 --help``, in its order.
ROS2_COMMANDS = ('doctor', 'interface', 'node', 'param', 'pkg', 'run', 'service', 'topic', 'wtf')
# An executable that shows what it was given: its arguments, one a line, then exits with $1.
ECHO_ARGUMENTS = 'for argument in "$@"; do echo "$argument"; done; exit "$1"'
# An executable that says when it got Ctrl-C, and exits with status 5 then.
WAIT_FOR_SIGINT = "trap 'echo interrupted; exit 5' INT; echo ready; while :; do sleep 0.1; done"


def ament_env(*prefixes: Path) -> dict:
    """Return the environment with ``AMENT_PREFIX_PATH`` naming only ``prefixes``."""
    return ros2_env(AMENT_PREFIX_PATH=os.pathsep.join(str(prefix) for prefix in prefixes))


def test_pkg_executables_lists_every_executable_as_ros2cli(demo_prefix):
    for name in ('pkg_executables_all', 'pkg_executables_one'):
        reference = load_reference(name)
        result = run_ros2(*reference.arguments, env=ament_env(demo_prefix))
        assert (result.stdout, result.returncode) == (reference.output, reference.exit_status)


def test_pkg_executables_sorts_packages_and_executables(tmp_path):
    prefix = make_package(tmp_path, 'b_pkg', {'zeta': 'true', 'alpha': 'true'})
    make_package(prefix, 'a_pkg', {'tool': 'true'})
    (prefix / 'lib' / 'a_pkg' / 'not_executable.txt').write_text('data')
    result = run_ros2('pkg', 'executables', env=ament_env(prefix))
    assert result.stdout == 'a_pkg tool\nb_pkg alpha\nb_pkg zeta\n'
    full = run_ros2('pkg', 'executables', 'a_pkg', '--full-path', env=ament_env(prefix))
    assert full.stdout == f"{prefix / 'lib' / 'a_pkg' / 'tool'}\n"


def test_pkg_list_and_prefix(tmp_path, demo_prefix):
    other = make_package(tmp_path / 'other', 'another_pkg', {})
    env = ament_env(demo_prefix, other)
    assert run_ros2('pkg', 'list', env=env).stdout == 'another_pkg\ndemo_pkg\n'
    assert run_ros2('pkg', 'prefix', 'demo_pkg', env=env).stdout == f'{demo_prefix}\n'
    share = run_ros2('pkg', 'prefix', '--share', 'another_pkg', env=env).stdout
    assert share == f"{other / 'share' / 'another_pkg'}\n"


def test_pkg_verbs_report_an_unknown_package(demo_prefix):
    for verb in ('executables', 'prefix'):
        result = run_ros2('pkg', verb, 'nosuchpkg', env=ament_env(demo_prefix))
        assert (result.returncode, result.stdout, result.stderr) == (1, '', 'Package not found\n')


def test_run_starts_the_executable_as_ros2cli(demo_prefix):
    reference = load_reference('run_ok')
    result = run_ros2(*reference.arguments, env=ament_env(demo_prefix))
    assert (result.stdout, result.returncode) == (reference.output, reference.exit_status)


def test_run_passes_every_argument_and_returns_the_exit_status(tmp_path):
    prefix = make_package(tmp_path, 'probe_pkg', {'show_args': ECHO_ARGUMENTS})
    arguments = ['3', '--ros-args', '-p', 'rate:=2.0', '--help', 'two words']
    result = run_ros2('run', 'probe_pkg', 'show_args', *arguments, env=ament_env(prefix))
    assert result.stdout.splitlines() == arguments
    assert result.returncode == 3


def test_run_with_prefix_puts_the_prefix_command_first(tmp_path):
    prefix = make_package(tmp_path, 'probe_pkg', {'show_args': ECHO_ARGUMENTS})
    result = run_ros2('run', '--prefix', 'env PREFIXED=yes', 'probe_pkg', 'show_args', '0',
                      env=ament_env(prefix))
    assert (result.returncode, result.stdout) == (0, '0\n')
    shown = run_ros2('run', '--prefix', 'echo', 'probe_pkg', 'show_args', 'x',
                     env=ament_env(prefix))
    assert shown.stdout == f"{prefix / 'lib' / 'probe_pkg' / 'show_args'} x\n"


def test_run_hands_ctrl_c_to_the_executable(tmp_path):
    prefix = make_package(tmp_path, 'probe_pkg', {'wait': WAIT_FOR_SIGINT})
    process = start_ros2('run', 'probe_pkg', 'wait', env=ament_env(prefix))
    assert read_line(process, 10.0) == 'ready\n'
    process.send_signal(signal.SIGINT)
    result = stop(process)
    assert (result.returncode, result.stdout) == (5, 'interrupted\n')


def test_run_of_an_unknown_package_fails_as_ros2cli(demo_prefix):
    reference = load_reference('run_unknown_pkg')
    result = run_ros2(*reference.arguments, env=ament_env(demo_prefix))
    assert (result.stdout, result.stderr) == ('', reference.output)
    assert result.returncode == reference.exit_status == 1


def test_run_of_an_unknown_executable_fails_as_ros2cli(demo_prefix):
    reference = load_reference('run_unknown_exe')
    result = run_ros2(*reference.arguments, env=ament_env(demo_prefix))
    assert (result.stdout, result.stderr) == ('', reference.output)
    assert result.returncode == reference.exit_status == 1


def test_commands_without_a_workspace_say_what_is_missing():
    env = ros2_env()
    env.pop('AMENT_PREFIX_PATH', None)
    result = run_ros2('pkg', 'list', env=env)
    assert result.returncode == 1
    assert 'AMENT_PREFIX_PATH' in result.stderr and 'Traceback' not in result.stderr


def test_help_lists_the_commands_and_their_verbs_as_ros2cli():
    top = run_ros2('--help')
    assert top.returncode == 0
    assert top.stdout.startswith(
        'usage: ros2 [-h] [--use-python-default-buffering]\n'
        '            Call `ros2 <command> -h` for more detailed usage. ...\n\n'
        'ros2 is an extensible command-line tool for ROS 2.\n')
    assert top.stdout.endswith(
        'Commands:\n'
        '  doctor     Check ROS setup and other potential issues\n'
        '  interface  Show information about ROS interfaces\n'
        '  node       Various node related sub-commands\n'
        '  param      Various param related sub-commands\n'
        '  pkg        Various package related sub-commands\n'
        '  run        Run a package specific executable\n'
        '  service    Various service related sub-commands\n'
        '  topic      Various topic related sub-commands\n'
        '  wtf        Use `wtf` as alias to `doctor`\n\n'
        '  Call `ros2 <command> -h` for more detailed usage.\n')
    topic = run_ros2('topic')
    assert topic.returncode == 0
    assert topic.stdout.startswith('usage: ros2 topic [-h] [--include-hidden-topics]\n')
    for verb, summary in (('bw', 'Display bandwidth used by topic'),
                          ('type', "Print a topic's type")):
        assert f'\n  {verb.ljust(5)}  {summary}\n' in topic.stdout
    echo = run_ros2('topic', 'echo', '--help')
    assert echo.returncode == 0 and '--qos-reliability' in echo.stdout


def test_an_unknown_command_offers_the_commands_as_ros2cli():
    result = run_ros2('nosuchverb')
    assert result.returncode == 2
    assert result.stderr.endswith(
        'ros2: error: argument Call `ros2 <command> -h` for more detailed usage.: invalid '
        f"choice: 'nosuchverb' (choose from {', '.join(map(repr, ROS2_COMMANDS))})\n")


@pytest.mark.parametrize('arguments', [
    ['topic', 'hz', '/x', '--no-daemon'], ['topic', 'pub', '/x', 'std_msgs/msg/Empty',
                                           '--no-daemon'],
    ['service', 'call', '/x', 'std_srvs/srv/Trigger', '--spin-time', '1']])
def test_options_the_real_tool_rejects_are_rejected(arguments):
    result = run_ros2(*arguments)
    assert result.returncode == 2
    assert 'unrecognized arguments' in result.stderr


@pytest.mark.parametrize('package, executable, module', PROJECT_NODES.values())
def test_every_node_help_lists_its_parameters(package, executable, module):
    result = run_ros2('run', package, executable, '--help', env=ros2_env())
    assert result.returncode == 0, result.stderr
    for name in importlib.import_module(module).PARAMETERS:
        assert f'\n  {name} = ' in result.stdout, name


def test_a_real_ros2_on_path_gets_the_command(tmp_path):
    write_script(tmp_path / 'ros2', 'echo "real ros2 $*"')
    env = {**ros2_env(), 'PATH': f"{tmp_path}{os.pathsep}{ros2_env()['PATH']}"}
    result = run_ros2('topic', 'echo', '/chatter', '--once', env=env)
    assert (result.returncode, result.stdout) == (0, 'real ros2 topic echo /chatter --once\n')


def test_another_copy_of_this_tool_on_path_is_not_taken_for_a_real_ros2(tmp_path):
    copy = write_script(tmp_path / 'ros2', 'exec python -m ros2cli_compat "$@"')
    assert find_other_ros2(own_path=os.devnull, search_path=str(tmp_path)) is None
    (tmp_path / 'real').mkdir()
    real = write_script(tmp_path / 'real' / 'ros2', 'true')
    search_path = os.pathsep.join([str(copy.parent), str(real.parent)])
    assert find_other_ros2(own_path=os.devnull, search_path=search_path) == str(real)
    assert find_other_ros2(own_path=str(real), search_path=str(real.parent)) is None


def test_the_ros2_console_script_is_this_command():
    (script,) = entry_points(group='console_scripts', name='ros2')
    assert script.value == 'ros2cli_compat.cli:main'
