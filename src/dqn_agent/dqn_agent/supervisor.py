"""
Start and watch the nodes a training run needs, each as a child process.

No rclpy here: children are started by :mod:`line_follow_contract.launcher` (installed
executables found the way ``ros2 run`` finds them, each in a session of its own), so a Ctrl-C in
the terminal reaches only the supervisor, which saves its work first and then stops the
children in order; each child is also told by the kernel to exit if the supervisor dies.
"""

from pathlib import Path
import sys
import threading
import time
from typing import Callable, IO, Optional, Sequence

from line_follow_contract.launcher import ChildProcess, ChildSpec

# How long a new node looks for the nodes a graph would start: with localhost discovery a new
# participant can hear of the others only at their next periodic announcement, every 3 s in
# Fast DDS (measured: 2.0 s for train, 3.05 s for drive, both after the node was made).
GRAPH_CHECK_S = 4.5


def nodes_already_running(node, names: set, since: float) -> set:
    """
    Return which of the fully qualified node ``names`` already run on ``node``'s domain.

    Looks until ``GRAPH_CHECK_S`` after ``since`` (``time.monotonic()`` when ``node`` was made),
    or until one is seen. A second simulator on the same /cmd_vel steps on the other graph's
    commands, and both sides take frames that are not their own, without an error anywhere.
    """
    deadline = since + GRAPH_CHECK_S
    while True:
        running = {f"{namespace.rstrip('/')}/{name}"
                   for name, namespace in node.get_node_names_and_namespaces()}
        if names & running or time.monotonic() >= deadline:
            return names & running
        time.sleep(0.1)


class GraphSupervisor:
    """
    Start a set of children and report each one that ends on its own.

    ``on_child_exit(child, code)`` is called once per child, from the watcher thread, for each
    child that exits while the supervisor is running (``failed``: the first); the caller
    decides what to do (save, stop, or go on without it: a robot leaving its fleet).
    """

    def __init__(self, specs: Sequence[ChildSpec], log_dir: Path,
                 env: Optional[dict] = None, echo: Optional[IO[str]] = sys.stderr):
        self._specs = list(specs)
        self._log_dir = Path(log_dir)
        self._env = dict(env or {})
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
        running = list(self.children)
        while running and not self._stopping.wait(0.2):
            for child in list(running):
                code = child.exit_code()
                if code is not None and not self._stopping.is_set():
                    running.remove(child)
                    self.failed = self.failed or (child, code)
                    on_child_exit(child, code)

    def stop(self, timeout: float = 10.0) -> None:
        """Stop every child, last started first."""
        self._stopping.set()
        for child in reversed(self.children):
            child.stop(timeout)
        if self._watcher is not None and self._watcher is not threading.current_thread():
            self._watcher.join(timeout=1.0)
