"""
Test support shared by every package of the workspace; imported by tests, never auto-loaded.

A ``conftest.py`` beside the tests turns the isolation on by importing :func:`pytest_configure`
and the fixtures (a pytest run elsewhere in the environment is left as it is):

* each pytest process, and each test module in it, takes a ROS domain of its own (a free
  ``ROS_DOMAIN_ID``, held with a file lock) and discovers only on localhost, bound to loopback,
  so parallel test runs, a user's live training and CI never cross-talk;
* :class:`NodeProcess` starts an installed executable (:mod:`line_follow_contract.launcher`)
  with its output captured to a file;
* :class:`PeerGraph` spins a node under test with a peer node in this process (rclpy is up for
  the module with :func:`rclpy_per_module`);
* :func:`clean_stale_shm` removes the Fast DDS and torch shared-memory files that a killed
  process left in ``/dev/shm`` (``fastdds shm clean``'s rule, and no process has them open);
  each module's end runs it;
* :func:`flake8_report` lints a package as ament_flake8 does, in an interpreter of its own.
"""

import fcntl
import os
from pathlib import Path
import random
import re
import signal
import subprocess
import sys
import tempfile
import time
from typing import Callable, Optional, Sequence

from line_follow_contract.dds_environment import confine_to_loopback
from line_follow_contract.launcher import ChildProcess, ChildSpec
import pytest

LOCK_DIR = Path(tempfile.gettempdir()) / 'line_follow_dqn_ros_domains'
DOMAIN_IDS = range(1, 101)
SHM_DIR = Path('/dev/shm')
# A segment younger than this may belong to a process that has not locked it yet.
SHM_MIN_AGE_S = 2.0
# A segment (16 hex digits) or a port (its number), with its mutex and its lock files.
FASTDDS_SHM_FILE = re.compile(
    r'(?:sem\.)?(?P<base>fastrtps_(?:[0-9a-f]{16}|port\d{1,5}))(?:_el|_sl|_mutex)?')
SHM_LOCK_SUFFIXES = ('_el', '_sl')
# torch's shared tensors (a learner process's replay view): named after the creating process,
# normally unlinked at once, left behind when that process is killed first.
TORCH_SHM_FILE = re.compile(r'(?P<base>torch_(?P<pid>\d+)_\d+_\d+)')

# The lock of every domain this process has used stays held until it exits: a later test
# module never lands in a domain where an earlier one may have left a participant behind.
_domain_lock_fds: list = []
# The longest a package's flake8 lint may take.
FLAKE8_TIMEOUT_S = 300
# Set in every process a test starts, so what a module leaves running can be found.
OWNER_VARIABLE = 'LINE_FOLLOW_TEST_OWNER'
LEFTOVER_GRACE_S = 5.0
# multiprocessing's helpers serve this process until it exits (the first module to need one
# starts it): not a leftover of that module.
PROCESS_SERVICES = ('from multiprocessing.resource_tracker import',
                    'from multiprocessing.forkserver import')


def allocate_domain_id() -> int:
    """Take a ROS domain id no process of this machine holds or this one has used before."""
    LOCK_DIR.mkdir(parents=True, exist_ok=True)
    candidates = list(DOMAIN_IDS)
    random.Random(os.getpid()).shuffle(candidates)
    for domain_id in candidates:
        fd = os.open(LOCK_DIR / f'{domain_id}.lock', os.O_CREAT | os.O_RDWR, 0o666)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            continue
        _domain_lock_fds.append(fd)
        return domain_id
    raise RuntimeError(f'every ROS domain id in {DOMAIN_IDS} is taken (locks in {LOCK_DIR})')


def isolate_ros_graph() -> int:
    """Put this process (and the children it starts) in a private, localhost-only ROS graph."""
    domain_id = allocate_domain_id()
    os.environ['ROS_DOMAIN_ID'] = str(domain_id)
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    os.environ[OWNER_VARIABLE] = str(os.getpid())
    os.environ.pop('ROS_LOCALHOST_ONLY', None)
    os.environ.pop('ROS_STATIC_PEERS', None)
    confine_to_loopback()
    return domain_id


def _processes() -> list:
    """Return the ``/proc/<pid>`` folders of the processes running now."""
    return [entry for entry in Path('/proc').iterdir() if entry.name.isdigit()]


def leftover_processes(domain_id: int) -> dict:
    """Return ``{pid: command line}`` of live processes this one started in ``domain_id``."""
    marks = {f'{OWNER_VARIABLE}={os.getpid()}'.encode(), f'ROS_DOMAIN_ID={domain_id}'.encode()}
    found = {}
    for entry in _processes():
        if int(entry.name) == os.getpid():
            continue
        try:
            if not marks <= set((entry / 'environ').read_bytes().split(b'\0')):
                continue
            status = (entry / 'stat').read_text().rsplit(')', 1)[1].split()[0]
            command = (entry / 'cmdline').read_bytes().replace(b'\0', b' ').decode().strip()
        except OSError:
            continue  # it ended meanwhile, or is not ours to read
        if status != 'Z' and not any(service in command for service in PROCESS_SERVICES):
            found[int(entry.name)] = command
    return found


def reap_leftovers(domain_id: int) -> dict:
    """Kill what this process started in ``domain_id`` and is still running after a grace."""
    deadline = time.monotonic() + LEFTOVER_GRACE_S
    while (leftovers := leftover_processes(domain_id)) and time.monotonic() < deadline:
        time.sleep(0.1)
    for pid in leftovers:
        try:
            os.kill(pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
    return leftovers


def pytest_configure(config) -> None:
    """Isolate the ROS graph of this pytest process before any test imports rclpy."""
    isolate_ros_graph()


@pytest.fixture(scope='module', autouse=True)
def ros_domain_per_module():
    """
    Give each test module a fresh ROS domain; fail it if it leaves a process running there.

    Module-scoped so a module's own long-lived fixtures (a publisher process, say) share the
    domain of its tests. A process the module started and did not stop (an orphaned
    simulator, say) is killed and named in an error, so the leak is found where it is made
    instead of as a stray node in some later module's graph; the Fast DDS files that the
    module's killed processes left are removed.
    """
    domain_id = isolate_ros_graph()
    yield
    leftovers = reap_leftovers(domain_id)
    clean_stale_shm()
    assert not leftovers, (f'the module left {len(leftovers)} process(es) running in ROS domain '
                           f'{domain_id}; killed: ' + '; '.join(
                               f'{pid}: {command}' for pid, command in leftovers.items()))


def pytest_report_header(config) -> str:
    """Show the domain in the pytest header, to find a run's traffic when debugging."""
    return f"ROS_DOMAIN_ID={os.environ.get('ROS_DOMAIN_ID')} (localhost only)"


@pytest.fixture
def ros_node():
    """Yield an rclpy node in the default context; destroy it and shut rclpy down after."""
    import rclpy
    from line_follow_contract.runtime import end_node

    rclpy.init()
    node = rclpy.create_node('test_peer')
    yield node
    end_node(node)


@pytest.fixture(scope='module')
def rclpy_per_module():
    """Initialise rclpy's default context for a whole test module; shut it down after it."""
    import rclpy

    rclpy.init()
    yield
    rclpy.try_shutdown()


@pytest.fixture
def context():
    """Yield an initialised rclpy context of the test's own (for in-process node tests)."""
    import rclpy

    ros_context = rclpy.Context()
    rclpy.init(context=ros_context)
    yield ros_context
    rclpy.try_shutdown(context=ros_context)


def child_process_list(pid: int) -> list:
    """Return ``[(executable name, pid)]`` of the direct children of process ``pid``."""
    children = []
    for task in Path(f'/proc/{pid}/task').iterdir():
        for child in (task / 'children').read_text().split():
            try:
                cmdline = Path(f'/proc/{child}/cmdline').read_bytes().split(b'\0')
            except OSError:
                continue  # it ended meanwhile
            if len(cmdline) > 1:
                children.append((Path(cmdline[1].decode()).name, int(child)))
    return children


def child_processes(pid: int) -> dict:
    """Return ``{executable name: pid}`` of the direct children of process ``pid``."""
    return dict(child_process_list(pid))


def _shm_group(name: str) -> Optional[str]:
    """Return the Fast DDS segment or port, or torch segment, a shm file belongs to, or None."""
    match = FASTDDS_SHM_FILE.fullmatch(name) or TORCH_SHM_FILE.fullmatch(name)
    return match.group('base') if match else None


def _owner_is_gone(base: str) -> bool:
    """Return whether a torch segment's creator has ended (a Fast DDS file names none)."""
    match = TORCH_SHM_FILE.fullmatch(base)
    return match is None or not Path(f'/proc/{match.group("pid")}').exists()


def _shm_files_in_use(shm_dir: Path) -> set:
    """Return the names in ``shm_dir`` that some process we can see has open or mapped."""
    prefix = f'{shm_dir.resolve()}/'
    used = set()
    for entry in _processes():
        try:
            for line in (entry / 'maps').read_text().splitlines():
                fields = line.split(maxsplit=5)
                path = fields[5] if len(fields) == 6 else ''
                if path.startswith(prefix):
                    used.add(path[len(prefix):].removesuffix(' (deleted)'))
            for fd in (entry / 'fd').iterdir():
                target = os.readlink(fd)
                if target.startswith(prefix):
                    used.add(target[len(prefix):])
        except OSError:
            continue  # it ended meanwhile, or is not ours to read
    return used


def _lock_is_free(path: Path) -> bool:
    try:
        fd = os.open(path, os.O_RDWR)
    except OSError:
        return True
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        return True
    except OSError:
        return False
    finally:
        os.close(fd)


def clean_stale_shm(shm_dir: Path = SHM_DIR) -> list:
    """
    Remove the shared-memory files of Fast DDS and torch whose owners are gone; return them.

    A Fast DDS segment or port (its data file, ``sem.*_mutex`` and ``_el``/``_sl`` lock
    files) is stale when none of its locks is held and no process has one of its files open
    or mapped: ``fastdds shm clean``'s rule, extended to the files a killed process leaves
    without a lock file. A torch segment is stale when, besides, the process that made it has
    ended. Files younger than ``SHM_MIN_AGE_S`` may belong to a process still opening them.
    """
    groups: dict = {}
    for path in shm_dir.iterdir() if shm_dir.is_dir() else ():
        base = _shm_group(path.name)
        if base is not None:
            groups.setdefault(base, []).append(path)
    if not groups:
        return []
    in_use = _shm_files_in_use(shm_dir)
    now = time.time()
    removed = []
    for base, files in groups.items():
        if not _owner_is_gone(base):
            continue
        try:
            newest = max(path.stat().st_mtime for path in files)
        except OSError:
            continue  # its owner is removing it
        if (now - newest < SHM_MIN_AGE_S or any(path.name in in_use for path in files)
                or not all(_lock_is_free(path) for path in files
                           if path.name.endswith(SHM_LOCK_SUFFIXES))):
            continue
        for path in files:
            try:
                path.unlink()
                removed.append(path.name)
            except FileNotFoundError:
                pass
    return removed


class NodeProcess(ChildProcess):
    """
    An installed ROS executable started by a test, its output in ``log_dir``.

    ``log_dir`` is the test's own (``tmp_path``): pytest keeps it for a failed test and
    removes old ones, where a directory made here would stay behind.
    """

    def __init__(self, package: str, executable: str, arguments: Sequence[str] = (), *,
                 log_dir: Path, parameters: Optional[dict] = None, env: Optional[dict] = None,
                 preexec: Optional[Callable[[], None]] = None):
        spec = ChildSpec(f'{package}_{executable}', package, executable, dict(parameters or {}),
                         arguments, remap_node=False)
        super().__init__(spec, log_dir, env, preexec=preexec)
        self.name = f'{package}/{executable}'

    def kill(self) -> None:
        """Kill the process with SIGKILL and clean the shared memory it leaves behind."""
        super().kill()
        clean_stale_shm()


def run_beside_a_simulator(start: Callable[[], NodeProcess], log_dir: Path,
                           timeout: float = 60.0) -> tuple:
    """
    Run ``start()`` to its end beside a lockstep ``fwmr_sim`` already in the test's domain.

    Returns its exit code and output. The other simulator must outlive it.
    """
    with NodeProcess('fwmr_sim', 'fwmr_sim', parameters={'mode': 'lockstep'},
                     log_dir=log_dir) as simulator:
        wait_for(lambda: 'lockstep on track' in simulator.output()
                 or not simulator.is_running(), 60, what='the other simulator')
        with start() as process:
            code = process.wait(timeout=timeout)
        assert simulator.is_running(), simulator.output()
    return code, process.output()


def wait_for(condition: Callable[[], bool], timeout: float, period: float = 0.05,
             what: str = 'condition') -> None:
    """Poll ``condition`` until it holds; raise ``TimeoutError`` naming ``what`` otherwise."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if condition():
            return
        time.sleep(period)
    raise TimeoutError(f'{what} not met within {timeout:.1f} s')


def spin_until(node, condition: Callable[[], bool], timeout: float,
               what: str = 'condition') -> None:
    """Spin an rclpy node until ``condition`` holds; raise ``TimeoutError`` otherwise."""
    import rclpy

    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if condition():
            return
        rclpy.spin_once(node, timeout_sec=0.05)
    if not condition():
        raise TimeoutError(f'{what} not met within {timeout:.1f} s')


def parameter_overrides(parameters: dict) -> list:
    """Return ``{name: value}`` as the rclpy Parameters of a node's ``parameter_overrides``."""
    from rclpy.parameter import Parameter

    return [Parameter(name, value=value) for name, value in parameters.items()]


class PeerGraph:
    """
    A node under test and a peer node that talks to it, spun by one executor in this process.

    A subclass creates its node under test, passes it here, then gives the peer its publishers
    and subscriptions. rclpy must be initialised (:func:`rclpy_per_module`).
    """

    def __init__(self, node, peer_name: str):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor

        self.peer = rclpy.create_node(peer_name)
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(node)
        self.executor.add_node(self.peer)

    def spin_until(self, condition: Callable[[], bool], what: str,
                   timeout: float = 10.0) -> None:
        """Spin both nodes until ``condition`` holds; fail the test naming ``what`` otherwise."""
        deadline = time.monotonic() + timeout
        while not condition():
            assert time.monotonic() < deadline, f'{what} not reached within {timeout} s'
            self.executor.spin_once(timeout_sec=0.01)

    def close(self) -> None:
        """Stop the executor and destroy the peer; a subclass destroys its node under test."""
        self.executor.shutdown()
        self.peer.destroy_node()


if __name__ == '__main__':
    removed = clean_stale_shm()
    print(f'removed {len(removed)} stale Fast DDS and torch shared-memory files', file=sys.stderr)


def flake8_report() -> tuple[int, str]:
    """
    Lint the working directory as ``ament_flake8`` does; return its exit code and report.

    flake8 lints in a pool of forked processes. Forked from a pytest process whose earlier tests
    started Fast DDS (its threads outlive ``rclpy.shutdown``), a child can wait forever on a lock
    one of those threads held at the fork, so the lint runs in an interpreter of its own.
    """
    result = subprocess.run([sys.executable, '-m', 'ament_flake8.main'], capture_output=True,
                            text=True, timeout=FLAKE8_TIMEOUT_S)
    return result.returncode, result.stdout + result.stderr
