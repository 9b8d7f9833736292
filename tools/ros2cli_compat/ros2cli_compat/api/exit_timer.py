"""
End the process with a given status after a delay, even while a thread holds the GIL.

A Python thread or signal handler cannot do that: both need the GIL, and a call into rclpy's
C++ code (destroying a node) keeps it for as long as the call lasts. A POSIX timer with
``SIGEV_THREAD`` notification calls ``_exit(status)`` from a thread of the C library instead.
"""

import ctypes
import ctypes.util

SIGEV_THREAD = 2
CLOCK_MONOTONIC = 1


class _SigEvent(ctypes.Structure):
    # struct sigevent of Linux (64 bytes): the value passed to the function, the signal and
    # notification kind, then the notification function and its thread attributes.
    _fields_ = [('sigev_value', ctypes.c_void_p), ('sigev_signo', ctypes.c_int),
                ('sigev_notify', ctypes.c_int), ('sigev_notify_function', ctypes.c_void_p),
                ('sigev_notify_attributes', ctypes.c_void_p),
                ('_pad', ctypes.c_int * 8)]


class _TimeSpec(ctypes.Structure):
    _fields_ = [('tv_sec', ctypes.c_long), ('tv_nsec', ctypes.c_long)]


class _ITimerSpec(ctypes.Structure):
    _fields_ = [('it_interval', _TimeSpec), ('it_value', _TimeSpec)]


def _c_library():
    library = ctypes.CDLL(ctypes.util.find_library('c') or None, use_errno=True)
    if not hasattr(library, 'timer_create'):
        # glibc before 2.34 keeps the POSIX timers in librt.
        library = ctypes.CDLL(ctypes.util.find_library('rt'), use_errno=True)
    return library


def exit_after(seconds: float, status: int) -> bool:
    """
    Arm a one-shot timer that ends the process with ``status`` after ``seconds``.

    Nothing is flushed or cleaned up when it fires (``_exit``): flush what must be written
    first. Returns False where the C library offers no POSIX timers (nothing is armed then).
    """
    try:
        library = _c_library()
        exit_function = ctypes.cast(library._exit, ctypes.c_void_p)
    except (OSError, AttributeError):
        return False
    event = _SigEvent(sigev_value=status & 0xff, sigev_notify=SIGEV_THREAD,
                      sigev_notify_function=exit_function)
    timer = ctypes.c_void_p()
    if library.timer_create(CLOCK_MONOTONIC, ctypes.byref(event), ctypes.byref(timer)) != 0:
        return False
    whole = int(seconds)
    delay = _ITimerSpec(it_value=_TimeSpec(whole, int((seconds - whole) * 1e9)))
    return library.timer_settime(timer, 0, ctypes.byref(delay), None) == 0
