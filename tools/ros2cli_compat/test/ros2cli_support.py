"""
Test helpers of ros2cli_compat.

The reference output of the real ros2cli, running this package's ``ros2`` as a subprocess,
stopping processes as Ctrl-C does, and throwaway ament prefixes.
"""

from dataclasses import dataclass
import os
from pathlib import Path
import re
import select
import shlex
import signal
import subprocess
import sys
from typing import Dict, List, Optional

from ros2cli_compat.real_ros2 import find_other_ros2

TEST_DIR = Path(__file__).resolve().parent
REFERENCE_DIR = TEST_DIR / 'reference'
# This package's output where no capture of the real tool exists (see expected/README.md).
EXPECTED_DIR = TEST_DIR / 'expected'
COMMAND_TIMEOUT_S = 30.0
# This workspace's nodes: node name -> (package, executable, module holding its PARAMETERS).
PROJECT_NODES = {
    'fwmr_sim': ('fwmr_sim', 'fwmr_sim', 'fwmr_sim.sim_node'),
    'line_camera': ('line_camera', 'line_camera', 'line_camera.line_camera_node'),
    'line_error_monitor': ('line_error_monitor', 'monitor', 'line_error_monitor.monitor_node'),
    'vns_follower': ('line_camera', 'vns_follower', 'line_camera.vns_follower_node'),
}

# Parts of the output that differ from run to run: time stamps, counters, endpoint ids.
VOLATILE_PATTERNS = (
    (re.compile(r'^(\s*(?:sec|nanosec)): \d+$', re.MULTILINE), r'\1: <n>'),
    (re.compile(r'hello \d+'), 'hello <n>'),
    (re.compile(r'^GID: [0-9a-f.]+$', re.MULTILINE), 'GID: <gid>'),
)


@dataclass(frozen=True)
class Reference:
    """One captured command of the real ros2cli: its arguments, output and exit status."""

    command_line: str
    output: str
    exit_status: int

    @property
    def arguments(self) -> List[str]:
        """Return the arguments after ``ros2``."""
        # A note on the capture may follow the command: `ros2 param list   (graph: ...)`.
        words = shlex.split(re.sub(r'\s+\(.*\)$', '', self.command_line))
        assert words[0] == 'ros2'
        return words[1:]


def load_reference(name: str, directory: Path = REFERENCE_DIR) -> Reference:
    """Read ``reference/<name>.txt``: ``$ <command>``, the output, ``[exit status: N]``."""
    lines = (directory / f'{name}.txt').read_text().splitlines(keepends=True)
    assert lines[0].startswith('$ ')
    status = re.fullmatch(r'\[exit status: (\d+)\]\n?', lines[-1])
    assert status, lines[-1]
    return Reference(lines[0][2:].strip(), ''.join(lines[1:-1]), int(status.group(1)))


def normalize(text: str) -> str:
    """Replace the run-specific parts of command output by placeholders."""
    for pattern, replacement in VOLATILE_PATTERNS:
        text = pattern.sub(replacement, text)
    return text


def _search_path_without_other_ros2() -> str:
    """PATH without directories holding a real ``ros2``, so that this package's one runs."""
    directories = os.environ.get('PATH', '').split(os.pathsep)
    return os.pathsep.join(
        directory for directory in directories
        if find_other_ros2(own_path=os.devnull, search_path=directory) is None)


def ros2_command(*arguments: str) -> List[str]:
    """Return the command line that runs this package's ``ros2`` with ``arguments``."""
    return [sys.executable, '-m', 'ros2cli_compat', *arguments]


def ros2_env(**overrides: str) -> Dict[str, str]:
    """Return the environment for a ``ros2`` run: this one, with no real ``ros2`` on PATH."""
    return {**os.environ, 'PATH': _search_path_without_other_ros2(), **overrides}


def run_ros2(*arguments: str, env: Optional[Dict[str, str]] = None,
             timeout: float = COMMAND_TIMEOUT_S, stdin_text: Optional[str] = None
             ) -> subprocess.CompletedProcess:
    """Run ``ros2 <arguments>`` to the end (``stdin_text`` piped in); return status and output."""
    stdin = {'stdin': subprocess.DEVNULL} if stdin_text is None else {'input': stdin_text}
    return subprocess.run(
        ros2_command(*arguments), capture_output=True, text=True, timeout=timeout,
        env=env or ros2_env(), **stdin)


def start_ros2(*arguments: str, env: Optional[Dict[str, str]] = None) -> subprocess.Popen:
    """Start ``ros2 <arguments>`` in the background, output captured as text."""
    return subprocess.Popen(
        ros2_command(*arguments), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        env=env or ros2_env(), stdin=subprocess.DEVNULL)


def read_line(process: subprocess.Popen, timeout: float) -> str:
    """Read one line of a process's stdout, or '' when none comes within ``timeout``."""
    ready, _, _ = select.select([process.stdout], [], [], timeout)
    return process.stdout.readline() if ready else ''


def finish(process: subprocess.Popen, timeout: float = COMMAND_TIMEOUT_S
           ) -> subprocess.CompletedProcess:
    """Wait for a process to end (interrupt it after ``timeout``); return status and output."""
    try:
        stdout, stderr = process.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        return stop(process)
    return subprocess.CompletedProcess(process.args, process.returncode, stdout, stderr)


def stop(process: subprocess.Popen, timeout: float = 10.0) -> subprocess.CompletedProcess:
    """Interrupt a process as Ctrl-C does (SIGKILL if it hangs); return its status and output."""
    if process.poll() is None:
        process.send_signal(signal.SIGINT)
    try:
        stdout, stderr = process.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        process.kill()
        stdout, stderr = process.communicate()
    return subprocess.CompletedProcess(process.args, process.returncode, stdout, stderr)


def make_package(prefix: Path, package_name: str, executables: Dict[str, str]) -> Path:
    """
    Install a package into an ament prefix: the index marker and ``lib/<pkg>/`` scripts.

    :param executables: executable name -> shell script body.
    """
    marker = prefix / 'share' / 'ament_index' / 'resource_index' / 'packages' / package_name
    marker.parent.mkdir(parents=True, exist_ok=True)
    marker.touch()
    library = prefix / 'lib' / package_name
    library.mkdir(parents=True, exist_ok=True)
    for name, body in executables.items():
        write_script(library / name, body)
    return prefix


def write_script(path: Path, body: str) -> Path:
    """Write an executable shell script."""
    path.write_text('#!/bin/sh\n' + body + '\n')
    path.chmod(0o755)
    return path
