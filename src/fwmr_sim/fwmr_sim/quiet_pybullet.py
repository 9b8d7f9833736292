"""
PyBullet, imported and connected without the lines its C module prints.

``import pybullet`` writes "pybullet build time: ..." straight to file descriptor 2, and every
DIRECT connection writes "argv[0]=" to file descriptor 1, so a node that fails on a bad
setting would show those above its one error line, and a report would be littered with them.
Every module of this package imports ``pybullet`` and makes its client from here.
"""

from contextlib import contextmanager
import os
import sys


@contextmanager
def _silenced(fd: int):
    """Point file descriptor ``fd`` at /dev/null for the duration."""
    (sys.stdout if fd == 1 else sys.stderr).flush()
    saved = os.dup(fd)
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, fd)
        yield
    finally:
        os.dup2(saved, fd)
        os.close(saved)
        os.close(devnull)


with _silenced(2):
    import pybullet
    from pybullet_utils.bullet_client import BulletClient


def direct_client() -> BulletClient:
    """Return a new BulletClient of its own in DIRECT mode (never the module-global one)."""
    with _silenced(1):
        return BulletClient(connection_mode=pybullet.DIRECT)
