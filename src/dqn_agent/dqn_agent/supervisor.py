"""
Start and watch the nodes a training run needs, each as a child process.

No rclpy here: children are installed executables found in the ament index the way ``ros2 run``
finds them. Each child runs in a session of its own, so a Ctrl-C in the terminal reaches only the
supervisor, which saves its work first and then stops the children in order; each child is also
told by the kernel to exit if the supervisor dies, so no orphan keeps a stale graph alive.
"""

import ctypes
from dataclasses import dataclass, field
import os
from pathlib import Path
import signal
import subprocess
import sys
import threading
import time
from typing import Callable, IO, Optional, Sequence

from line_camera.parameters import parameter_text

PR_SET_PDEATHSIG = 1
# A child's last line quoted in a message is cut here: one line, however long it printed.
MAX_REASON_CHARS = 300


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


def _die_with_parent() -> None:
    libc = ctypes.CDLL(None, use_errno=True)
    libc.prctl(PR_SET_PDEATHSIG, signal.SIGTERM)


@dataclass
class ChildSpec:
    """What to start: a package's executable with arguments and ROS parameters."""

    name: str
    package: str
    executable: str
    parameters: dict = field(default_factory=dict)
    arguments: Sequence[str] = ()

    def command(self) -> list:
        """Return the command line of the child."""
        command = [str(find_executable(self.package, self.executable)), *self.arguments]
        command += ['--ros-args', '-r', f'__node:={self.name}']
        for key, value in self.parameters.items():
            command += ['-p', f'{key}:={parameter_text(value)}']
        return command


class ChildProcess:
    """One running child; its output goes to a log file and, prefixed, to a stream."""

    def __init__(self, spec: ChildSpec, log_dir: Path, env: dict,
                 echo: Optional[IO[str]] = None):
        self.spec = spec
        log_dir.mkdir(parents=True, exist_ok=True)
        self.log_path = log_dir / f'{spec.name}.log'
        self._log = open(self.log_path, 'a', encoding='utf-8')
        self._echo = echo
        self.process = subprocess.Popen(
            spec.command(), stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL, env=env, start_new_session=True,
            preexec_fn=_die_with_parent, text=True, bufsize=1)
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
            if self._echo is not None and (' ERROR' in line or ' WARN' in line
                                           or 'Traceback' in line or not log_ok):
                self._echo.write(f'[{self.spec.name}] {line}')
        try:
            self._log.close()
        except OSError:
            pass

    def exit_code(self) -> Optional[int]:
        """Return the exit code, or None while running."""
        return self.process.poll()

    def last_line(self) -> str:
        """Return the last line the child printed (once it has ended: its error message)."""
        self._reader.join(timeout=2.0)  # the output it printed last may still be in the pipe
        return tail(self.log_path, lines=1).strip()[:MAX_REASON_CHARS]

    def stop(self, timeout: float) -> Optional[int]:
        """Send SIGINT, then SIGKILL after ``timeout`` s; return the exit code."""
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGINT)
            try:
                self.process.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()
        self._reader.join(timeout=2.0)
        return self.process.returncode


class GraphSupervisor:
    """
    Start a set of children and report the first one that ends on its own.

    ``on_child_exit(child, code)`` is called once, from the watcher thread, for the first child
    that exits while the supervisor is running; the caller decides what to do (save, stop).
    """

    def __init__(self, specs: Sequence[ChildSpec], log_dir: Path,
                 env: Optional[dict] = None, echo: Optional[IO[str]] = sys.stderr):
        self._specs = list(specs)
        self._log_dir = Path(log_dir)
        self._env = {**os.environ, 'PYTHONUNBUFFERED': '1', **(env or {})}
        self._echo = echo
        self.children: list = []
        self._stopping = threading.Event()
        self._watcher: Optional[threading.Thread] = None
        self.failed: Optional[tuple] = None

    def start(self, on_child_exit: Callable[[ChildProcess, int], None]) -> None:
        """Start every child (in order) and the watcher thread."""
        for spec in self._specs:
            self.children.append(ChildProcess(spec, self._log_dir, self._env, self._echo))
        self._watcher = threading.Thread(target=self._watch, args=(on_child_exit,),
                                         daemon=True, name='child-watcher')
        self._watcher.start()

    def _watch(self, on_child_exit: Callable[[ChildProcess, int], None]) -> None:
        while not self._stopping.wait(0.2):
            for child in self.children:
                code = child.exit_code()
                if code is not None and not self._stopping.is_set():
                    self.failed = (child, code)
                    on_child_exit(child, code)
                    return

    def stop(self, timeout: float = 10.0) -> None:
        """Stop every child, last started first."""
        self._stopping.set()
        for child in reversed(self.children):
            child.stop(timeout)
        if self._watcher is not None and self._watcher is not threading.current_thread():
            self._watcher.join(timeout=1.0)

    def wait_started(self, timeout: float) -> None:
        """Fail early when a child dies during start-up (bad track file, missing package...)."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            for child in self.children:
                code = child.exit_code()
                if code is not None:
                    raise ChildError(f"child '{child.spec.name}' ended during start-up "
                                     f'({describe_exit(code)}); its log: {child.log_path}\n'
                                     + tail(child.log_path))
            time.sleep(0.1)


def tail(path: Path, lines: int = 8) -> str:
    """Return the last lines of a log file, for error messages."""
    try:
        text = Path(path).read_text(errors='replace').splitlines()
    except OSError:
        return ''
    return '\n'.join('    ' + line for line in text[-lines:])
