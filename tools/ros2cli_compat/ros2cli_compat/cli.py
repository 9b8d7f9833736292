"""
Entry point of the compatible ``ros2`` command: argument parsing and dispatch to the verbs.

As ros2cli: a verb's ``main(args)`` returns None or an exit status, or a message (or raises
RuntimeError with one) that goes to stderr with exit status 1; Ctrl-C ends a verb with exit
status 2 (``signal.SIGINT``) and no traceback; stdout is line buffered.
"""

import argparse
import importlib
import os
import signal
import sys
from types import ModuleType
from typing import Any, Dict, List, Optional, Sequence, Union

from ros2cli_compat.api.node import end_command
from ros2cli_compat.api.options import add_switches
from ros2cli_compat.real_ros2 import defer_to_other_ros2

# command -> (help, the verb module for a command without verbs, or {verb: verb module})
COMMANDS: Dict[str, tuple] = {
    'doctor': ('Check ROS setup and other potential issues', 'doctor'),
    'interface': ('Show information about ROS interfaces', {
        'list': 'interface_list', 'package': 'interface_package', 'show': 'interface_show'}),
    'node': ('Various node related sub-commands', {'info': 'node_info', 'list': 'node_list'}),
    'param': ('Various param related sub-commands', {
        'describe': 'param_describe', 'dump': 'param_dump', 'get': 'param_get',
        'list': 'param_list', 'load': 'param_load', 'set': 'param_set'}),
    'pkg': ('Various package related sub-commands', {
        'executables': 'pkg_executables', 'list': 'pkg_list', 'prefix': 'pkg_prefix'}),
    'run': ('Run a package specific executable', 'run'),
    'service': ('Various service related sub-commands', {
        'call': 'service_call', 'list': 'service_list'}),
    'topic': ('Various topic related sub-commands', {
        'bw': 'topic_bw', 'delay': 'topic_delay', 'echo': 'topic_echo', 'find': 'topic_find',
        'hz': 'topic_hz', 'info': 'topic_info', 'list': 'topic_list', 'pub': 'topic_pub',
        'type': 'topic_type'}),
    'wtf': ('Use `wtf` as alias to `doctor`', 'doctor'),
}

# The switches of a command itself, before its verb (ros2topic's and ros2service's).
COMMAND_OPTIONS: Dict[str, tuple] = {
    'service': (('--include-hidden-services', 'Consider hidden services as well'),),
    'topic': (('--include-hidden-topics', 'Consider hidden topics as well'),),
}


def _verb_module(module_name: str) -> ModuleType:
    return importlib.import_module(f'ros2cli_compat.verb.{module_name}')


def _summary(module: ModuleType) -> str:
    # ros2cli shows a verb's first docstring line without its final full stop.
    return module.__doc__.strip().splitlines()[0].removesuffix('.')


def _selected_command(argv: Sequence[str]) -> Optional[str]:
    return next((arg for arg in argv if not arg.startswith('-')), None)


def _add_verb(parser: argparse.ArgumentParser, module: ModuleType) -> None:
    module.add_arguments(parser)
    parser.set_defaults(_main=module.main)


def _add_subcommands(parser: argparse.ArgumentParser, dest: str, prefix: str,
                     summaries: Dict[str, str]) -> Any:
    # As ros2cli: the choices are listed in the group's description, one aligned line each,
    # and the choices themselves stay out of the help (no help= on their parsers).
    width = max(len(name) for name in summaries)
    listing = ''.join(f'{name.ljust(width)}  {summary}\n' for name, summary in summaries.items())
    return parser.add_subparsers(
        title='Commands', description=listing, dest=dest,
        metavar=f'Call `{prefix} <command> -h` for more detailed usage.')


def build_parser(argv: Sequence[str]) -> tuple:
    """
    Build the argument parser; only the command named in ``argv`` gets its verbs' arguments.

    Returns the parser and the parser of each command (for their help).
    """
    parser = argparse.ArgumentParser(
        prog='ros2', description='ros2 is an extensible command-line tool for ROS 2.',
        formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument(
        '--use-python-default-buffering', action='store_true',
        help='Do not force line buffering in stdout and instead use the python default '
             'buffering, which might be affected by PYTHONUNBUFFERED/-u and depends on '
             'whatever stdout is interactive or not')
    commands = _add_subcommands(parser, '_command', 'ros2', {
        command: help_text for command, (help_text, _) in COMMANDS.items()})
    selected = _selected_command(argv)
    command_parsers = {}
    for command, (help_text, verbs) in COMMANDS.items():
        command_parser = commands.add_parser(
            command, description=help_text,
            formatter_class=argparse.RawDescriptionHelpFormatter)
        command_parsers[command] = command_parser
        if command != selected:
            continue
        if isinstance(verbs, str):
            _add_verb(command_parser, _verb_module(verbs))
            continue
        add_switches(command_parser, *COMMAND_OPTIONS.get(command, ()))
        modules = {verb: _verb_module(module_name) for verb, module_name in verbs.items()}
        verb_parsers = _add_subcommands(command_parser, '_verb', f'ros2 {command}', {
            verb: _summary(module) for verb, module in modules.items()})
        for verb, module in modules.items():
            _add_verb(verb_parsers.add_parser(
                verb, description=_summary(module),
                formatter_class=argparse.RawDescriptionHelpFormatter), module)
    return parser, command_parsers


def _is_external_shutdown(error: Exception) -> bool:
    executors = sys.modules.get('rclpy.executors')
    return executors is not None and isinstance(error, executors.ExternalShutdownException)


def _silence_stdout() -> None:
    # The reader went away (e.g. `| head`): drop what is still buffered instead of failing.
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, sys.stdout.fileno())


def run_verb(verb_main, args: argparse.Namespace) -> int:
    """Call a verb's ``main`` and turn its outcome into an exit status, as ros2cli does."""
    try:
        outcome: Union[None, int, str] = verb_main(args)
    except KeyboardInterrupt:
        return signal.SIGINT
    except RuntimeError as error:
        outcome = str(error)
    except BrokenPipeError:
        _silence_stdout()
        return 1
    except Exception as error:
        if _is_external_shutdown(error):
            return signal.SIGINT
        raise
    if isinstance(outcome, str):
        sys.stdout.flush()
        print(outcome, file=sys.stderr)
        return 1
    return outcome or 0


def main(argv: Optional[List[str]] = None) -> int:
    """Run the ``ros2`` command (hands over to a real ``ros2`` on PATH if there is one)."""
    if argv is None:
        argv = sys.argv[1:]
        defer_to_other_ros2(argv)
    parser, command_parsers = build_parser(argv)
    args = parser.parse_args(argv)
    if not args.use_python_default_buffering:
        sys.stdout.reconfigure(line_buffering=True)
    verb_main = getattr(args, '_main', None)
    if verb_main is None:
        command_parsers.get(args._command, parser).print_help()
        return 0
    status = run_verb(verb_main, args)
    try:
        end_command(status)
    except KeyboardInterrupt:
        return signal.SIGINT
    return status
