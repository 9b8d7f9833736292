"""
PyBullet, imported without the banner its C module prints on stderr.

``import pybullet`` writes "pybullet build time: ..." straight to file descriptor 2, so a node
that fails on a bad setting would show that line above its one error line. Every module of
this package imports ``pybullet`` from here.
"""

import os
import sys


def _import_pybullet():
    """Import pybullet with file descriptor 2 pointed at /dev/null for the duration."""
    sys.stderr.flush()
    saved = os.dup(2)
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 2)
        import pybullet
    finally:
        os.dup2(saved, 2)
        os.close(saved)
        os.close(devnull)
    return pybullet


pybullet = _import_pybullet()
