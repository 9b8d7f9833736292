"""
Start installed ROS executables as child processes: the one launcher of the workspace.

No rclpy here. A child is found in the ament index the way ``ros2 run`` finds it and runs in a
session of its own, so a Ctrl-C in the terminal reaches only its parent, which decides when to
stop it; the kernel also stops it if the parent dies, so no orphan keeps a stale graph alive.
Its output goes, line by line, to a log file and (lines that matter) to an echo stream. The
training supervisor and the tests both start their nodes with :class:`ChildProcess`.
"""

import ctypes
from dataclasses import dataclass, field
import os
from pathlib import Path
import signal
import subprocess
import threading
from typing import Callable, IO, Optional, Sequence

from line_follow_contract.settings import parameter_text

PR_SET_PDEATHSIG = 1
# A child's last line quoted in a message is cut here: one line, however long it printed.
MAX_REASON_CHARS = 300
# Output lines copied to the echo stream: what a user must see of a child they do not watch.
ECHO_MARKERS = (' ERROR', ' WARN', 'Traceback')


class ChildError(RuntimeError):
    """A child process could not be started or ended unexpectedly."""


def find_executable(package: str, executable: str) -> Path:
    """Return the path of an installed ROS executable, as ``ros2 run`` finds it."""
    from ament_index_python.packages import get_package_prefix, PackageNotFoundError

    try:
        prefix = Path(get_package_prefix(package))
    except PackageNotFoundError:
        raise ChildError(f"package '{package}' not found: is the workspace sourced "
                         '(source install/setup.bash)?') from None
    path = prefix / 'lib' / package / executable
    if not os.access(path, os.X_OK):
        raise ChildError(f"no executable '{executable}' in package '{package}' ({path})")
    return path


def describe_exit(code: int) -> str:
    """Explain a process exit code in words (signals by name)."""
    if code < 0:
        try:
            return f'killed by {signal.Signals(-code).name}'
        except ValueError:
            return f'killed by signal {-code}'
    return f'exit code {code}'


def tail(path: Path, lines: int = 8) -> str:
    """Return the last lines of a log file, indented, for error messages."""
    try:
        text = Path(path).read_text(errors='replace').splitlines()
    except OSError:
        return ''
    return '\n'.join('    ' + line for line in text[-lines:])


@dataclass
class ChildSpec:
    """
    What to start: a package's executable with arguments and ROS parameters.

    ``name`` names the log file; with ``remap_node`` it is also the node's name
    (``-r __node:=name``), else the node keeps the name its executable gives it. A
    ``namespace`` (``/robot_0``) moves the node and all its relative names there (``-r
    __ns:=``); the log file is then ``robot_0.<name>.log``.
    """

    name: str
    package: str
    executable: str
    parameters: dict = field(default_factory=dict)
    arguments: Sequence[str] = ()
    remap_node: bool = True
    namespace: str = ''

    @property
    def label(self) -> str:
        """Return the child's name with its namespace (``/robot_0/fwmr_sim``, or ``name``)."""
        return f'{self.namespace}/{self.name}' if self.namespace else self.name

    def command(self) -> list:
        """Return the command line of the child."""
        command = [str(find_executable(self.package, self.executable)), *self.arguments]
        if self.remap_node or self.parameters or self.namespace:
            command.append('--ros-args')
        if self.remap_node:
            command += ['-r', f'__node:={self.name}']
        if self.namespace:
            command += ['-r', f'__ns:={self.namespace}']
        for key, value in self.parameters.items():
            command += ['-p', f'{key}:={parameter_text(value)}']
        return command


def _die_with_parent() -> None:
    libc = ctypes.CDLL(None, use_errno=True)
    libc.prctl(PR_SET_PDEATHSIG, signal.SIGTERM)


class ChildProcess:
    """
    One running child; its output goes to ``log_dir/<name>.log`` and, filtered, to ``echo``.

    ``env`` is added to this process's environment; ``preexec`` runs in the child before the
    executable (a resource limit, say).
    """

    def __init__(self, spec: ChildSpec, log_dir: Path, env: Optional[dict] = None,
                 echo: Optional[IO[str]] = None, preexec: Optional[Callable[[], None]] = None):
        self.spec = spec
        self.name = spec.name
        log_dir = Path(log_dir)
        log_dir.mkdir(parents=True, exist_ok=True)
        self.log_path = log_dir / f"{spec.label.strip('/').replace('/', '.')}.log"
        self._log = open(self.log_path, 'a', encoding='utf-8')
        self._echo = echo
        self.command = spec.command()

        def before_exec() -> None:
            _die_with_parent()
            if preexec is not None:
                preexec()

        self.process = subprocess.Popen(
            self.command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL, env={**os.environ, 'PYTHONUNBUFFERED': '1', **(env or {})},
            start_new_session=True, preexec_fn=before_exec, text=True, errors='replace',
            bufsize=1)
        self._reader = threading.Thread(target=self._copy_output, daemon=True,
                                        name=f'{spec.name}-output')
        self._reader.start()

    def _copy_output(self) -> None:
        # Keep draining the pipe even when the log cannot be written (full disk): a child
        # blocked on a full pipe would stall the whole lockstep graph.
        log_ok = True
        for line in self.process.stdout:
            if log_ok:
                try:
                    self._log.write(line)
                    self._log.flush()
                except OSError as error:
                    log_ok = False
                    line = f'cannot write {self.log_path} ({error}); its output is dropped\n'
            if self._echo is not None and (not log_ok
                                           or any(mark in line for mark in ECHO_MARKERS)):
                self._echo.write(f'[{self.spec.label}] {line}')
        try:
            self._log.close()
        except OSError:
            pass

    @property
    def pid(self) -> int:
        """Process id of the child."""
        return self.process.pid

    def exit_code(self) -> Optional[int]:
        """Return the exit code, or None while running."""
        return self.process.poll()

    def is_running(self) -> bool:
        """Tell whether the child is still alive."""
        return self.exit_code() is None

    def output(self) -> str:
        """Return everything the child printed so far (all of it once it has ended)."""
        if not self.is_running():
            self._reader.join(timeout=2.0)  # what it printed last may still be in the pipe
        return self.log_path.read_text(errors='replace')

    def last_line(self) -> str:
        """Return the last line the child printed (once it has ended: its error message)."""
        self.output()
        return tail(self.log_path, lines=1).strip()[:MAX_REASON_CHARS]

    def wait(self, timeout: Optional[float] = None) -> int:
        """Wait for the child to end and return its exit code."""
        return self.process.wait(timeout=timeout)

    def interrupt(self) -> None:
        """Send SIGINT, as a user's Ctrl-C would."""
        if self.is_running():
            self.process.send_signal(signal.SIGINT)

    def kill(self) -> None:
        """Kill the child with SIGKILL and wait for it."""
        if self.is_running():
            self.process.kill()
            self.process.wait()

    def stop(self, timeout: float = 10.0) -> Optional[int]:
        """Send SIGINT, then SIGKILL after ``timeout`` s; return the exit code."""
        self.interrupt()
        try:
            self.process.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.kill()
        self._reader.join(timeout=2.0)
        return self.process.returncode

    def __enter__(self) -> 'ChildProcess':
        return self

    def __exit__(self, *exc_info) -> None:
        self.stop()
