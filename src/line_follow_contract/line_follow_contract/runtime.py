"""
The ``main`` of a node: init, build, spin until a stop signal, a last action, shut down.

rclpy's own signal handlers shut the context down inside the signal, so nothing can be
published afterwards: a motion node could not send its final zero Twist. :func:`run_node`
therefore installs its own: SIGINT, SIGTERM and SIGHUP (a closed terminal: killed by it, a node
would leave its Fast DDS files in /dev/shm) only set a flag, and the executor spins in short
slices so the request is seen within 0.1 s even when no message arrives. Then
``on_stop(node)`` runs while the context is still valid, the node is destroyed and the
context shut down (:func:`end_node`).

Also the process set-up every node shares (:func:`prepare_process`, :func:`make_executor`), the
``--help`` text of its parameters and :class:`ThrottledErrorLog` for bad input that repeats.
"""

import ctypes
import ctypes.util
import faulthandler
import os
import signal
import sys
import time
from typing import Callable, Dict, Optional, Sequence

import cv2
from line_follow_contract.dds_environment import confine_to_loopback
from line_follow_contract.settings import parameter_help, ParameterTable
import rclpy
from rclpy.exceptions import ParameterException
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from rclpy.utilities import remove_ros_args

SPIN_SLICE_S = 0.1
# glibc mallopt parameters and the values prepare_process sets.
_M_TRIM_THRESHOLD, _M_TOP_PAD, _M_MMAP_THRESHOLD = -1, -2, -3
_HEAP_SETTINGS = ((_M_MMAP_THRESHOLD, 16 << 20), (_M_TRIM_THRESHOLD, 64 << 20),
                  (_M_TOP_PAD, 16 << 20))
# 'events' (default) or 'single': see make_executor.
EXECUTOR_VARIABLE = 'LINE_FOLLOW_EXECUTOR'
# Deleting a participant can spin without end in Fast DDS 2.14 (rmw_destroy_node waits in
# DomainParticipant::set_listener for a discovery callback whose thread waits for the lock the
# loop keeps taking; seen when several processes leave the graph at once), holding the GIL.
TEARDOWN_TIMEOUT_S = 5.0


def make_executor() -> Executor:
    """
    Return the executor every node of the workspace spins in.

    rclpy's EventsExecutor dispatches from C++ instead of rebuilding a wait set in Python for
    every message; in the lockstep training graph that cut the simulator's, perception's and
    the monitor's CPU per step enough to matter on 2 cores (see benchmarks/). Set
    ``LINE_FOLLOW_EXECUTOR=single`` to fall back to the SingleThreadedExecutor.
    """
    if os.environ.get(EXECUTOR_VARIABLE, 'events') == 'single':
        return SingleThreadedExecutor()
    return EventsExecutor()


def prepare_process() -> None:
    """
    Set this process up as one of a graph's processes that share a few cores; call it first.

    * glibc keeps freed heap memory for reuse. Every camera frame (518 KB at 480 x 360 rgb8)
      passes through several buffers of that size per process and step (CDR, C message,
      Python array). By default glibc serves each from fresh pages (mmap, or growing and
      trimming the heap) that the kernel must fault in and zero every time; measured in the
      lockstep graph that cost line_camera about a quarter of its CPU per step.
    * OpenCV computes in the calling thread. Its worker pool (one thread per core) splits
      each 480 x 360 warp or conversion across threads that another process is already
      using: in the lockstep graph on 2 cores the workers cost fwmr_sim and line_camera
      0.5 ms of CPU per step each, while the in-process task step takes 1.3 ms either way.
    * Localhost-only discovery binds loopback only (:func:`confine_to_loopback`).
    """
    confine_to_loopback()
    cv2.setNumThreads(1)
    name = ctypes.util.find_library('c')
    if name is None:
        return
    libc = ctypes.CDLL(name)
    if hasattr(libc, 'mallopt'):
        for option, value in _HEAP_SETTINGS:
            libc.mallopt(option, value)


class _StopRequest:
    """Set by SIGINT / SIGTERM / SIGHUP; the spin loop checks it between two slices."""

    def __init__(self):
        self.signal = None

    def __call__(self, signum, frame) -> None:
        self.signal = signum


def usage(name: str, summary: str, parameters: ParameterTable) -> str:
    """Return the ``--help`` text of an executable: what it does and its parameters."""
    return '\n'.join([f'usage: {name} [--ros-args -p NAME:=VALUE ... | --params-file FILE]',
                      '', summary, '', parameter_help(parameters)])


def run_node(name: str, node_factory: Callable[[], Node], args: Optional[Sequence[str]] = None,
             on_stop: Optional[Callable[[Node], None]] = None, summary: str = '',
             parameters: Optional[ParameterTable] = None) -> int:
    """
    Run the node ``node_factory()`` builds until interrupted; return the exit code.

    ``-h`` / ``--help`` (outside ``--ros-args``) prints :func:`usage` and returns 0. A
    ``ValueError`` or ``ParameterException`` while building the node is a user's bad setting:
    it is printed as one line ``name: error: ...`` and the exit code is 1.
    """
    user_args = remove_ros_args(args=list(sys.argv if args is None else args))[1:]
    if '-h' in user_args or '--help' in user_args:
        print(usage(name, summary, parameters or {}))
        return 0
    prepare_process()
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    # A flag, not an exception: raised inside a callback, KeyboardInterrupt would be logged
    # by the executor as a callback failure with a traceback.
    stop_request = _StopRequest()
    previous = {signum: signal.signal(signum, stop_request)
                for signum in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)}
    node = None
    try:
        try:
            node = node_factory()
        except (ValueError, ParameterException) as error:
            print(f'{name}: error: {error}', file=sys.stderr)
            return 1
        executor = make_executor()
        executor.add_node(node)
        while rclpy.ok() and stop_request.signal is None:
            executor.spin_once(timeout_sec=SPIN_SLICE_S)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None and on_stop is not None and rclpy.ok():
            on_stop(node)
        end_node(node)
        for signum, handler in previous.items():
            signal.signal(signum, handler)
    return 0


def end_node(node: Optional[Node]) -> None:
    """
    Destroy ``node`` (if any) and shut rclpy down, never for longer than TEARDOWN_TIMEOUT_S.

    Past that limit faulthandler's watchdog thread, which needs no GIL, prints where each
    thread is and ends the process with exit code 1.
    """
    faulthandler.dump_traceback_later(TEARDOWN_TIMEOUT_S, exit=True)
    try:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    finally:
        faulthandler.cancel_dump_traceback_later()


class ThrottledErrorLog:
    """
    Count errors by kind and log each kind at most once per interval.

    The first error of a kind is logged at once; later ones are counted and the count is
    logged with the latest message once ``interval`` seconds have passed since the last line.
    """

    def __init__(self, log: Callable[[str], None], interval: float,
                 clock: Callable[[], float] = time.monotonic):
        self._log = log
        self._interval = interval
        self._clock = clock
        self._last_logged: Dict[str, float] = {}
        self._unlogged: Dict[str, int] = {}

    def report(self, kind: str, message: str) -> None:
        """Count one error of ``kind``; log it if this kind has been quiet long enough."""
        count = self._unlogged.get(kind, 0) + 1
        now = self._clock()
        last = self._last_logged.get(kind)
        if last is not None and now - last < self._interval:
            self._unlogged[kind] = count
            return
        if last is None:
            self._log(f'skipping bad frame ({kind}): {message}')
        else:
            self._log(f'skipped {count} bad frame(s) ({kind}) in the last {now - last:.1f} s; '
                      f'latest: {message}')
        self._last_logged[kind] = now
        self._unlogged[kind] = 0
